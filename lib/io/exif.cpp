#include "io/exif.h"

#include <libexif/exif-data.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace mshape::io {

namespace {

// A finite positive number, or 0.
double positive_or_zero(double v) { return std::isfinite(v) && v > 0 ? v : 0.0; }

}  // namespace

ExifCamera read_exif_camera(const uint8_t* data, size_t size) {
  ExifCamera cam;
  // JPEG's SOI marker: libexif would otherwise also take a bare EXIF block,
  // and PNG's eXIf chunk is not read by it.
  if (data == nullptr || size < 4 || data[0] != 0xFF || data[1] != 0xD8) return cam;
  // exif_data_new_from_data scans the JPEG's markers for APP1 "Exif"; on a
  // block it cannot parse it returns data with empty IFDs (or null).
  std::unique_ptr<ExifData, decltype(&exif_data_unref)> ed(
      exif_data_new_from_data(data, static_cast<unsigned int>(std::min<size_t>(size, 0xFFFFFFFFu))),
      &exif_data_unref);
  if (!ed) return cam;
  const ExifByteOrder order = exif_data_get_byte_order(ed.get());
  // The tags live in the EXIF sub-IFD; some writers put them in IFD0.
  auto find = [&](ExifTag tag) -> ExifEntry* {
    for (ExifIfd ifd : {EXIF_IFD_EXIF, EXIF_IFD_0}) {
      if (ExifEntry* e = exif_content_get_entry(ed->ifd[ifd], tag)) return e;
    }
    return nullptr;
  };
  if (ExifEntry* e = find(EXIF_TAG_FOCAL_LENGTH_IN_35MM_FILM);
      e != nullptr && e->components >= 1 && e->data != nullptr) {
    if (e->format == EXIF_FORMAT_SHORT && e->size >= 2)
      cam.focal_35mm = positive_or_zero(exif_get_short(e->data, order));
    else if (e->format == EXIF_FORMAT_LONG && e->size >= 4)
      cam.focal_35mm = positive_or_zero(exif_get_long(e->data, order));
  }
  if (ExifEntry* e = find(EXIF_TAG_FOCAL_LENGTH);
      e != nullptr && e->components >= 1 && e->data != nullptr &&
      e->format == EXIF_FORMAT_RATIONAL && e->size >= 8) {
    const ExifRational r = exif_get_rational(e->data, order);
    if (r.denominator != 0) cam.focal_mm = positive_or_zero(double(r.numerator) / r.denominator);
  }
  return cam;
}

}  // namespace mshape::io

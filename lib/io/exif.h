#pragma once
// The camera facts a photo's EXIF block states, for the demo's pinhole
// (demo::DemoOptions::focal_from_exif). Torch-free; parsed by libexif.
//
//   const auto cam = mshape::io::read_exif_camera(bytes.data(), bytes.size());
//   if (cam.focal_35mm > 0) ...   // FocalLengthIn35mmFilm, mm
//
// Only JPEG carries EXIF here (an APP1 "Exif" segment); other data, a JPEG
// without EXIF, or an EXIF block libexif cannot read all give the zero
// ExifCamera: the image itself decodes either way, and a photo's EXIF is a
// hint, never a reason to skip it. Never throws.

#include <cstddef>
#include <cstdint>

namespace mshape::io {

struct ExifCamera {
  // FocalLengthIn35mmFilm (tag 0xA405), mm: the focal length of a lens with
  // the same field of view on a 36 x 24 mm frame. 0: absent (or 0, which
  // EXIF defines as "unknown").
  double focal_35mm = 0;
  // FocalLength (tag 0x920A), mm, the lens's own. 0: absent. Without the
  // sensor's size it does not give the field of view, so it is only reported.
  double focal_mm = 0;
};

// `data`, `size`: the file's bytes (JPEG or not).
ExifCamera read_exif_camera(const uint8_t* data, size_t size);

}  // namespace mshape::io

// Integrity checks of encoded JPEG and PNG data, before OpenCV decodes it.
//
// Why: OpenCV's imdecode only *warns* on a truncated JPEG ("Premature end of
// JPEG file") and returns the decoded part with the rest filled grey; a
// detector can then "find a person" in the smear and the image enters the
// group's fused shape. libjpeg reports every such problem as a warning
// (emit_message with msg_level -1) and counts them in err->num_warnings, so a
// full decode with our own error manager tells a damaged file from a good one.
// The decode runs at 1/8 scale (DCT scaling): every entropy-coded byte is still
// read, which is where truncation and corruption show, at a fraction of the
// cost of a full-size decode.
//
// PNG: the file is walked chunk by chunk and every chunk's CRC-32 checked; the
// stream must start with IHDR and reach IEND. That rejects truncation and
// corruption at the byte level. libpng's warnings are not made errors: the
// common ones (an iCCP profile libpng calls "known incorrect", text-chunk
// oddities) concern ancillary chunks of otherwise valid photos, and libpng's
// errors on critical data already make OpenCV's decode fail.

#include "io/image.h"

#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <jpeglib.h>
#include <zlib.h>

#include "core/error.h"

namespace mshape::io {

namespace {

struct JpegErrorManager {
  jpeg_error_mgr pub;  // first member: libjpeg casts j_common_ptr->err to this
  std::jmp_buf jump;
  char first_warning[JMSG_LENGTH_MAX] = {0};
  char error[JMSG_LENGTH_MAX] = {0};
};

void jpeg_on_error(j_common_ptr cinfo) {
  auto* m = reinterpret_cast<JpegErrorManager*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, m->error);
  std::longjmp(m->jump, 1);
}

void jpeg_on_message(j_common_ptr cinfo, int msg_level) {
  // msg_level -1: a warning (corrupt data, premature end); >= 0: trace output.
  if (msg_level >= 0) return;
  auto* m = reinterpret_cast<JpegErrorManager*>(cinfo->err);
  if (cinfo->err->num_warnings == 0) (*cinfo->err->format_message)(cinfo, m->first_warning);
  cinfo->err->num_warnings++;
}

// Decodes the whole stream at 1/8 scale into *row, one scanline at a time.
// Returns false after a libjpeg error (message in err->error). Everything the
// decode changes lives behind the pointers, in the caller's frame: locals of
// this function changed after setjmp would be indeterminate after longjmp.
bool jpeg_decode_scaled(jpeg_decompress_struct* cinfo, JpegErrorManager* err,
                        std::vector<JSAMPLE>* row, const uint8_t* data, size_t size) {
  if (setjmp(err->jump)) return false;
  jpeg_mem_src(cinfo, const_cast<unsigned char*>(data), static_cast<unsigned long>(size));
  jpeg_read_header(cinfo, TRUE);
  cinfo->scale_num = 1;
  cinfo->scale_denom = 8;
  cinfo->dct_method = JDCT_IFAST;
  cinfo->do_fancy_upsampling = FALSE;
  jpeg_start_decompress(cinfo);
  row->resize(size_t(cinfo->output_width) * size_t(cinfo->output_components));
  JSAMPROW rows[1] = {row->data()};
  while (cinfo->output_scanline < cinfo->output_height) jpeg_read_scanlines(cinfo, rows, 1);
  jpeg_finish_decompress(cinfo);
  return true;
}

// Returns "" for a clean JPEG stream, else libjpeg's error or first warning.
std::string jpeg_problem(const uint8_t* data, size_t size) {
  jpeg_decompress_struct cinfo;
  JpegErrorManager err;
  std::vector<JSAMPLE> row;
  cinfo.err = jpeg_std_error(&err.pub);
  err.pub.error_exit = jpeg_on_error;
  err.pub.emit_message = jpeg_on_message;
  jpeg_create_decompress(&cinfo);
  const bool decoded = jpeg_decode_scaled(&cinfo, &err, &row, data, size);
  const long warnings = err.pub.num_warnings;
  jpeg_destroy_decompress(&cinfo);
  if (!decoded) return err.error;
  return warnings > 0 ? std::string(err.first_warning) : std::string();
}

uint32_t be32(const uint8_t* p) {
  return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | uint32_t(p[3]);
}

// Returns "" for a PNG whose chunks are all whole with correct CRCs, from IHDR
// to IEND; else what is wrong.
std::string png_problem(const uint8_t* data, size_t size) {
  size_t pos = 8;  // after the signature
  bool first = true;
  while (true) {
    if (pos + 12 > size) return str_cat("truncated at byte ", size, " (no IEND chunk)");
    const uint32_t len = be32(data + pos);
    if (len > 0x7fffffffu || size_t(len) > size - pos - 12)
      return str_cat("truncated or corrupt chunk at byte ", pos, " (length ", len, ", file has ",
                     size, " bytes)");
    const uint8_t* type = data + pos + 4;
    const uint32_t crc = be32(data + pos + 8 + len);
    const uint32_t want = uint32_t(crc32(crc32(0L, Z_NULL, 0), type, 4 + len));
    const std::string name(reinterpret_cast<const char*>(type), 4);
    if (crc != want) return str_cat("chunk ", name, " at byte ", pos, " fails its CRC check");
    if (first && name != "IHDR") return str_cat("first chunk is ", name, ", not IHDR");
    first = false;
    if (name == "IEND") return "";
    pos += 12 + size_t(len);
  }
}

}  // namespace

void check_image_integrity(const uint8_t* data, size_t size, const std::string& name) {
  static const uint8_t kPng[8] = {0x89, 'P', 'N', 'G', 0x0d, 0x0a, 0x1a, 0x0a};
  if (size >= 3 && data[0] == 0xff && data[1] == 0xd8 && data[2] == 0xff) {
    const std::string p = jpeg_problem(data, size);
    MSHAPE_CHECK(p.empty(), name, ": corrupt or truncated JPEG (libjpeg: ", p, ")");
  } else if (size >= 8 && std::memcmp(data, kPng, 8) == 0) {
    const std::string p = png_problem(data, size);
    MSHAPE_CHECK(p.empty(), name, ": corrupt or truncated PNG (", p, ")");
  }
}

}  // namespace mshape::io

// NumPy .npy / .npz parsing and serialisation on raw bytes.
//
// Torch-free and filesystem-free on purpose: the libFuzzer target
// (tests/fuzz/fuzz_npy.cpp) compiles this file alone with zlib. Every read is
// bounds-checked against the input; sizes taken from headers are validated
// against the bytes actually present before anything is allocated.

#include <zlib.h>

#include <algorithm>
#include <cassert>
#include <cstring>
#include <limits>
#include <set>

#include "core/error.h"
#include "io/npy.h"
#include "io/utf8.h"

namespace mshape::io {
namespace {

constexpr int kMaxDims = 64;  // numpy 2 allows 64 dims; anything above is malformed
constexpr int64_t kMaxDim = int64_t{1} << 62;
constexpr uint64_t kU32Max = 0xFFFFFFFFull;
// zlib chunks: avail_in / avail_out are 32-bit.
constexpr size_t kZChunk = size_t{1} << 30;

// ---------------------------------------------------------------- little-endian reads/writes

uint16_t rd16(const uint8_t* p) { return uint16_t(p[0] | (p[1] << 8)); }
uint32_t rd32(const uint8_t* p) {
  return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24);
}
uint64_t rd64(const uint8_t* p) { return uint64_t(rd32(p)) | (uint64_t(rd32(p + 4)) << 32); }

void put16(std::vector<uint8_t>& o, uint32_t v) {
  o.push_back(uint8_t(v));
  o.push_back(uint8_t(v >> 8));
}
void put32(std::vector<uint8_t>& o, uint32_t v) {
  put16(o, v & 0xFFFF);
  put16(o, v >> 16);
}
void put64(std::vector<uint8_t>& o, uint64_t v) {
  put32(o, uint32_t(v));
  put32(o, uint32_t(v >> 32));
}

// ---------------------------------------------------------------- dtype helpers

struct DescrInfo {
  DType dtype;
  int64_t itemsize;
  bool swap;          // big-endian data
  int64_t swap_unit;  // bytes per swapped unit (element size, or 4 for unicode)
};

// Expected itemsize of a fixed-size dtype, 0 for strings.
int64_t fixed_itemsize(DType d) {
  switch (d) {
    case DType::kFloat32:
      return 4;
    case DType::kFloat64:
      return 8;
    case DType::kInt32:
      return 4;
    case DType::kInt64:
      return 8;
    case DType::kUInt8:
      return 1;
    case DType::kUInt32:
      return 4;
    case DType::kBool:
      return 1;
    case DType::kUnicode:
    case DType::kBytes:
      return 0;
  }
  return 0;
}

bool parse_decimal(const std::string& s, size_t pos, int64_t* out) {
  if (pos >= s.size() || s.size() - pos > 12) return false;
  int64_t v = 0;
  for (size_t i = pos; i < s.size(); ++i) {
    if (s[i] < '0' || s[i] > '9') return false;
    v = v * 10 + (s[i] - '0');
  }
  *out = v;
  return true;
}

DescrInfo parse_descr(const std::string& descr, const std::string& name) {
  auto bad = [&]() -> DescrInfo {
    fail(name, ": unsupported dtype '", descr,
         "' (supported: <f4 <f8 <i4 <i8 |u1 <u4 |b1 <U{n} |S{n}, either byte order)");
  };
  if (descr.size() < 2) return bad();
  char order = descr[0];
  if (order != '<' && order != '>' && order != '|' && order != '=') return bad();
  bool big = order == '>';
  char kind = descr[1];
  int64_t n = 0;
  if (!parse_decimal(descr, 2, &n)) return bad();
  DescrInfo info{DType::kFloat32, n, false, n};
  if (kind == 'f' && n == 4) {
    info.dtype = DType::kFloat32;
  } else if (kind == 'f' && n == 8) {
    info.dtype = DType::kFloat64;
  } else if (kind == 'i' && n == 4) {
    info.dtype = DType::kInt32;
  } else if (kind == 'i' && n == 8) {
    info.dtype = DType::kInt64;
  } else if (kind == 'u' && n == 1) {
    info.dtype = DType::kUInt8;
  } else if (kind == 'u' && n == 4) {
    info.dtype = DType::kUInt32;
  } else if (kind == 'b' && n == 1) {
    info.dtype = DType::kBool;
  } else if (kind == 'U' && n >= 1 && n <= (int64_t{1} << 30)) {
    info.dtype = DType::kUnicode;
    info.itemsize = 4 * n;
    info.swap_unit = 4;
  } else if ((kind == 'S' || kind == 'a') && n >= 1 && n <= (int64_t{1} << 32)) {
    info.dtype = DType::kBytes;
    info.swap_unit = 1;
  } else {
    return bad();
  }
  info.swap = big && info.swap_unit > 1;
  return info;
}

std::string descr_of(const NpyArray& a) {
  switch (a.dtype) {
    case DType::kFloat32:
      return "<f4";
    case DType::kFloat64:
      return "<f8";
    case DType::kInt32:
      return "<i4";
    case DType::kInt64:
      return "<i8";
    case DType::kUInt8:
      return "|u1";
    case DType::kUInt32:
      return "<u4";
    case DType::kBool:
      return "|b1";
    case DType::kUnicode:
      return str_cat("<U", a.itemsize / 4);
    case DType::kBytes:
      return str_cat("|S", a.itemsize);
  }
  return "?";
}

// Product of dims, or -1 if a dim is negative/absurd or the product overflows.
int64_t checked_numel(const std::vector<int64_t>& shape) {
  int64_t n = 1;
  bool overflow = false;
  for (int64_t d : shape) {
    if (d < 0 || d > kMaxDim) return -1;
    if (d == 0) return 0;  // a zero dim makes any other valid dims harmless
    int64_t next = 0;
    if (__builtin_mul_overflow(n, d, &next) || next > kMaxDim) overflow = true;
    n = next;
  }
  return overflow ? -1 : n;
}

// Validates an NpyArray built by a caller before it is serialised.
void check_consistent(const NpyArray& a, const std::string& what) {
  MSHAPE_CHECK(a.shape.size() <= size_t(kMaxDims), what, ": ", a.shape.size(), " dims (at most ",
               kMaxDims, ")");
  int64_t n = checked_numel(a.shape);
  MSHAPE_CHECK(n >= 0, what, ": invalid shape ", shape_str(a.shape));
  int64_t fixed = fixed_itemsize(a.dtype);
  if (fixed) {
    MSHAPE_CHECK(a.itemsize == fixed, what, ": itemsize ", a.itemsize, " for ", dtype_name(a.dtype),
                 " (expected ", fixed, ")");
  } else if (a.dtype == DType::kUnicode) {
    MSHAPE_CHECK(a.itemsize >= 4 && a.itemsize % 4 == 0, what, ": unicode itemsize ", a.itemsize,
                 " is not a positive multiple of 4");
  } else {
    MSHAPE_CHECK(a.itemsize >= 1, what, ": bytes itemsize ", a.itemsize, " < 1");
  }
  int64_t bytes = 0;
  MSHAPE_CHECK(!__builtin_mul_overflow(n, a.itemsize, &bytes) && uint64_t(bytes) == a.data.size(),
               what, ": data has ", a.data.size(), " bytes, shape ", shape_str(a.shape), " ",
               dtype_name(a.dtype), " needs ", n, " x ", a.itemsize);
}

// ---------------------------------------------------------------- npy header (a Python dict
// literal)

// Parses e.g. "{'descr': '<f8', 'fortran_order': False, 'shape': (3, 4), }".
class HeaderParser {
 public:
  HeaderParser(const std::string& s, const std::string& name) : s_(s), name_(name) {}

  void parse(std::string* descr, bool* fortran, std::vector<int64_t>* shape) {
    ws();
    expect('{');
    std::set<std::string> seen;
    for (;;) {
      ws();
      if (peek() == '}') break;
      std::string key = string_lit();
      ws();
      expect(':');
      ws();
      if (!seen.insert(key).second) err(str_cat("duplicate key '", key, "'"));
      if (key == "descr") {
        if (peek() == '[') err("structured dtypes (list descr) are not supported");
        *descr = string_lit();
      } else if (key == "fortran_order") {
        *fortran = bool_lit();
      } else if (key == "shape") {
        *shape = tuple_lit();
      } else {
        err(str_cat("unexpected key '", key, "'"));
      }
      ws();
      if (peek() == ',') {
        ++pos_;
        continue;
      }
      if (peek() == '}') break;
      err("expected ',' or '}'");
    }
    expect('}');
    ws();
    if (pos_ != s_.size()) err("trailing characters after the dict");
    for (const char* k : {"descr", "fortran_order", "shape"})
      if (!seen.count(k)) err(str_cat("missing key '", k, "'"));
  }

 private:
  [[noreturn]] void err(const std::string& what) const {
    fail(name_, ": malformed npy header (", what, " at offset ", pos_, ")");
  }
  char peek() const { return pos_ < s_.size() ? s_[pos_] : '\0'; }
  void ws() {
    while (pos_ < s_.size() &&
           (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r'))
      ++pos_;
  }
  void expect(char c) {
    if (peek() != c) err(str_cat("expected '", c, "'"));
    ++pos_;
  }
  std::string string_lit() {
    char q = peek();
    if (q != '\'' && q != '"') err("expected a string");
    ++pos_;
    size_t start = pos_;
    while (pos_ < s_.size() && s_[pos_] != q) {
      if (s_[pos_] == '\\') err("escape sequences are not supported");
      ++pos_;
    }
    if (pos_ >= s_.size()) err("unterminated string");
    std::string out = s_.substr(start, pos_ - start);
    ++pos_;
    return out;
  }
  bool bool_lit() {
    if (s_.compare(pos_, 4, "True") == 0) {
      pos_ += 4;
      return true;
    }
    if (s_.compare(pos_, 5, "False") == 0) {
      pos_ += 5;
      return false;
    }
    err("expected True or False");
  }
  int64_t int_lit() {
    if (peek() < '0' || peek() > '9') err("expected a non-negative integer");
    int64_t v = 0;
    while (peek() >= '0' && peek() <= '9') {
      const int digit = peek() - '0';
      if (v > (kMaxDim - digit) / 10) err("dimension too large");  // checked before it can overflow
      v = v * 10 + digit;
      ++pos_;
    }
    if (peek() == 'L') ++pos_;  // Python 2 long suffix written by old numpy
    return v;
  }
  std::vector<int64_t> tuple_lit() {
    expect('(');
    std::vector<int64_t> dims;
    ws();
    if (peek() == ')') {
      ++pos_;
      return dims;
    }
    for (;;) {
      ws();
      dims.push_back(int_lit());
      if (dims.size() > size_t(kMaxDims)) err(str_cat("more than ", kMaxDims, " dims"));
      ws();
      if (peek() == ',') {
        ++pos_;
        ws();
        if (peek() == ')') break;
        continue;
      }
      if (peek() == ')') break;
      err("expected ',' or ')' in shape");
    }
    expect(')');
    return dims;
  }

  const std::string& s_;
  const std::string& name_;
  size_t pos_ = 0;
};

// ---------------------------------------------------------------- layout conversions

void byteswap_units(std::vector<uint8_t>& data, int64_t unit) {
  assert(unit > 1 && data.size() % size_t(unit) == 0);
  for (size_t i = 0; i + size_t(unit) <= data.size(); i += size_t(unit))
    std::reverse(data.begin() + i, data.begin() + i + unit);
}

// Fortran-order bytes -> C-order bytes for any rank. Walks the C-order
// multi-index with an odometer and keeps the matching Fortran offset
// (stride_k = prod(shape[0..k-1])) incrementally.
std::vector<uint8_t> fortran_to_c(const std::vector<uint8_t>& src,
                                  const std::vector<int64_t>& shape, int64_t itemsize) {
  const size_t nd = shape.size();
  std::vector<uint8_t> dst(src.size());
  if (nd < 2 || src.empty()) {
    dst = src;
    return dst;
  }
  std::vector<int64_t> fstride(nd);
  int64_t s = 1;
  for (size_t k = 0; k < nd; ++k) {
    fstride[k] = s;
    s *= shape[k];
  }
  std::vector<int64_t> idx(nd, 0);
  int64_t foff = 0;
  const int64_t n = int64_t(src.size()) / itemsize;
  const size_t isz = size_t(itemsize);
  for (int64_t c = 0; c < n; ++c) {
    std::memcpy(dst.data() + size_t(c) * isz, src.data() + size_t(foff) * isz, isz);
    for (size_t k = nd; k-- > 0;) {  // increment the last C index first
      if (++idx[k] < shape[k]) {
        foff += fstride[k];
        break;
      }
      foff -= fstride[k] * (shape[k] - 1);
      idx[k] = 0;
    }
  }
  return dst;
}

// ---------------------------------------------------------------- UTF-8 / UTF-32

// Strict UTF-8 decoding; throws on invalid input (index i names the string).
std::vector<uint32_t> decode_utf8(const std::string& s, size_t i) {
  std::vector<uint32_t> out;
  size_t p = 0;
  auto bad = [&]() { fail("from_strings: string ", i, " is not valid UTF-8 (byte ", p, ")"); };
  while (p < s.size()) {
    uint8_t b = uint8_t(s[p]);
    int len = b < 0x80 ? 1 : (b >> 5) == 0x6 ? 2 : (b >> 4) == 0xE ? 3 : (b >> 3) == 0x1E ? 4 : 0;
    if (len == 0 || p + size_t(len) > s.size()) bad();
    uint32_t cp = len == 1 ? b : len == 2 ? (b & 0x1F) : len == 3 ? (b & 0x0F) : (b & 0x07);
    for (int k = 1; k < len; ++k) {
      uint8_t c = uint8_t(s[p + size_t(k)]);
      if ((c & 0xC0) != 0x80) bad();
      cp = (cp << 6) | (c & 0x3F);
    }
    static const uint32_t kMin[5] = {0, 0, 0x80, 0x800, 0x10000};
    if (cp < kMin[len] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) bad();
    out.push_back(cp);
    p += size_t(len);
  }
  return out;
}

// ---------------------------------------------------------------- zlib wrappers

uint32_t crc32_of(const uint8_t* p, size_t n) {
  uLong crc = crc32(0L, Z_NULL, 0);
  while (n > 0) {
    size_t chunk = std::min(n, kZChunk);
    crc = crc32(crc, p, uInt(chunk));
    p += chunk;
    n -= chunk;
  }
  return uint32_t(crc);
}

// Raw inflate of exactly `out_size` bytes; anything else is an error.
std::vector<uint8_t> inflate_raw(const uint8_t* in, size_t in_size, uint64_t out_size,
                                 const std::string& name) {
  // Deflate cannot expand data by more than ~1032x; a larger claim is corrupt
  // and must not drive a huge allocation.
  MSHAPE_CHECK(out_size <= uint64_t(in_size) * 1032 + 1024, name,
               ": corrupt zip member: uncompressed size ", out_size, " impossible for ", in_size,
               " compressed bytes");
  std::vector<uint8_t> out(size_t(out_size) + 1);  // +1: detect data beyond the declared size
  z_stream zs;
  std::memset(&zs, 0, sizeof zs);
  MSHAPE_CHECK(inflateInit2(&zs, -15) == Z_OK, name, ": inflateInit2 failed");
  size_t in_pos = 0, out_pos = 0;
  int rc = Z_OK;
  while (rc == Z_OK) {
    if (zs.avail_in == 0 && in_pos < in_size) {
      size_t c = std::min(in_size - in_pos, kZChunk);
      zs.next_in = const_cast<Bytef*>(in + in_pos);
      zs.avail_in = uInt(c);
      in_pos += c;
    }
    if (zs.avail_out == 0) {
      size_t c = std::min(out.size() - out_pos, kZChunk);
      if (c == 0) break;
      zs.next_out = out.data() + out_pos;
      zs.avail_out = uInt(c);
      out_pos += c;
    }
    rc = inflate(&zs, Z_NO_FLUSH);
    if (rc == Z_BUF_ERROR && zs.avail_in == 0 && in_pos >= in_size) break;  // input exhausted
    if (rc == Z_BUF_ERROR && zs.avail_out == 0) rc = Z_OK;                  // need more output room
  }
  uint64_t produced = zs.total_out;
  inflateEnd(&zs);
  MSHAPE_CHECK(rc == Z_STREAM_END, name, ": corrupt deflate data (",
               rc == Z_DATA_ERROR    ? "invalid stream"
               : produced > out_size ? "more data than the declared size"
                                     : "truncated stream",
               ")");
  MSHAPE_CHECK(produced == out_size, name, ": deflate data is ", produced,
               " bytes, zip directory says ", out_size);
  out.resize(size_t(out_size));
  return out;
}

std::vector<uint8_t> deflate_raw(const std::vector<uint8_t>& in) {
  z_stream zs;
  std::memset(&zs, 0, sizeof zs);
  MSHAPE_CHECK(deflateInit2(&zs, 6, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) == Z_OK,
               "deflateInit2 failed");
  std::vector<uint8_t> out;
  std::vector<uint8_t> buf(1 << 16);
  size_t in_pos = 0;
  int rc = Z_OK;
  while (rc != Z_STREAM_END) {
    if (zs.avail_in == 0 && in_pos < in.size()) {
      size_t c = std::min(in.size() - in_pos, kZChunk);
      zs.next_in = const_cast<Bytef*>(in.data() + in_pos);
      zs.avail_in = uInt(c);
      in_pos += c;
    }
    zs.next_out = buf.data();
    zs.avail_out = uInt(buf.size());
    rc = deflate(&zs, in_pos >= in.size() ? Z_FINISH : Z_NO_FLUSH);
    if (rc != Z_OK && rc != Z_STREAM_END && rc != Z_BUF_ERROR) {
      deflateEnd(&zs);
      fail("deflate failed (", rc, ")");
    }
    out.insert(out.end(), buf.data(), buf.data() + (buf.size() - zs.avail_out));
  }
  deflateEnd(&zs);
  return out;
}

// ---------------------------------------------------------------- zip reading

constexpr uint32_t kSigLocal = 0x04034b50;
constexpr uint32_t kSigCentral = 0x02014b50;
constexpr uint32_t kSigEnd = 0x06054b50;
constexpr uint32_t kSigEnd64 = 0x06064b50;
constexpr uint32_t kSigLoc64 = 0x07064b50;

struct ZipEnd {
  uint64_t entries = 0;
  uint64_t cd_size = 0;
  uint64_t cd_offset = 0;
};

ZipEnd find_end(const uint8_t* d, size_t n, const std::string& name) {
  MSHAPE_CHECK(n >= 22, name, ": not a zip/npz file (", n, " bytes, too short)");
  // The end record is 22 bytes plus a comment of up to 65535 bytes; take the
  // last signature whose comment length reaches exactly the end of the file.
  size_t lo = n > 22 + 65535 ? n - 22 - 65535 : 0;
  size_t eocd = SIZE_MAX;
  for (size_t p = n - 22 + 1; p-- > lo;) {
    if (rd32(d + p) == kSigEnd && p + 22 + rd16(d + p + 20) == n) {
      eocd = p;
      break;
    }
  }
  MSHAPE_CHECK(eocd != SIZE_MAX, name,
               ": not a zip/npz file (no end-of-central-directory record; truncated?)");
  const uint8_t* e = d + eocd;
  MSHAPE_CHECK(rd16(e + 4) == 0 && rd16(e + 6) == 0, name,
               ": multi-disk zip archives are not supported");
  ZipEnd z{rd16(e + 10), rd32(e + 12), rd32(e + 16)};
  bool want64 = rd16(e + 10) == 0xFFFF || rd32(e + 12) == kU32Max || rd32(e + 16) == kU32Max;
  if (eocd >= 20 && rd32(d + eocd - 20) == kSigLoc64) {
    const uint8_t* l = d + eocd - 20;
    uint64_t off = rd64(l + 8);
    MSHAPE_CHECK(off <= eocd - 20 && eocd - 20 - off >= 56, name,
                 ": corrupt zip64 end record locator (offset ", off, ")");
    const uint8_t* r = d + off;
    MSHAPE_CHECK(rd32(r) == kSigEnd64, name, ": corrupt zip64 end record (bad signature)");
    z.entries = rd64(r + 32);
    z.cd_size = rd64(r + 40);
    z.cd_offset = rd64(r + 48);
    eocd = size_t(off);  // the central directory ends before the zip64 record
  } else {
    MSHAPE_CHECK(!want64, name, ": zip64 archive without a zip64 end record locator");
  }
  MSHAPE_CHECK(z.cd_offset <= eocd && z.cd_size <= eocd - z.cd_offset, name,
               ": corrupt zip central directory (offset ", z.cd_offset, ", size ", z.cd_size,
               ", archive ", n, " bytes; truncated?)");
  MSHAPE_CHECK(z.entries <= z.cd_size / 46, name, ": corrupt zip central directory (", z.entries,
               " entries in ", z.cd_size, " bytes)");
  return z;
}

struct Member {
  std::string fname;
  uint16_t flags = 0, method = 0;
  uint32_t crc = 0;
  uint64_t csize = 0, usize = 0, offset = 0;
};

// Reads the zip64 extended-information extra field: the 64-bit values follow in
// the fixed order usize, csize, offset — each present only if its 32-bit field
// is 0xFFFFFFFF.
void apply_zip64_extra(const uint8_t* x, size_t len, Member* m, const std::string& what) {
  size_t p = 0;
  while (p + 4 <= len) {
    uint16_t id = rd16(x + p), sz = rd16(x + p + 2);
    MSHAPE_CHECK(p + 4 + sz <= len, what, ": corrupt zip extra field (length ", sz, ")");
    if (id == 0x0001) {
      const uint8_t* f = x + p + 4;
      size_t q = 0;
      for (uint64_t* v : {&m->usize, &m->csize, &m->offset}) {
        if (*v != kU32Max) continue;
        MSHAPE_CHECK(q + 8 <= sz, what, ": corrupt zip64 extra field (too short)");
        *v = rd64(f + q);
        q += 8;
      }
      return;
    }
    p += 4 + size_t(sz);
  }
}

std::string key_of(const std::string& fname) {
  const std::string suffix = ".npy";
  if (fname.size() >= suffix.size() &&
      fname.compare(fname.size() - suffix.size(), suffix.size(), suffix) == 0)
    return fname.substr(0, fname.size() - suffix.size());
  return fname;
}

std::string printable(const std::string& s) {
  std::string out;
  for (char c : s.substr(0, 200)) out += (c >= 0x20 && c < 0x7F) ? c : '?';
  return out;
}

// ---------------------------------------------------------------- zip writing

void write_npz_member(std::vector<uint8_t>& zip, std::vector<uint8_t>& cd, const std::string& fname,
                      const std::vector<uint8_t>& raw, bool compress, bool force64) {
  MSHAPE_CHECK(!fname.empty() && fname.size() <= 0xFFFF - 4, "save_npz: invalid key '",
               printable(fname), "'");
  std::vector<uint8_t> packed;
  if (compress) packed = deflate_raw(raw);
  const std::vector<uint8_t>& body = compress ? packed : raw;
  const uint32_t crc = crc32_of(raw.data(), raw.size());
  const uint64_t usize = raw.size(), csize = body.size(), offset = zip.size();
  const bool sizes64 = force64 || usize >= kU32Max || csize >= kU32Max;
  const bool off64 = force64 || offset >= kU32Max;
  const uint16_t method = compress ? 8 : 0;
  const uint16_t version = (sizes64 || off64) ? 45 : 20;
  bool utf8 = std::any_of(fname.begin(), fname.end(), [](char c) { return uint8_t(c) >= 0x80; });
  const uint16_t flags = utf8 ? 0x0800 : 0;

  // Local header: zip64 extra must hold both sizes when either is present.
  put32(zip, kSigLocal);
  put16(zip, version);
  put16(zip, flags);
  put16(zip, method);
  put16(zip, 0);       // time 00:00
  put16(zip, 0x0021);  // date 1980-01-01
  put32(zip, crc);
  put32(zip, sizes64 ? uint32_t(kU32Max) : uint32_t(csize));
  put32(zip, sizes64 ? uint32_t(kU32Max) : uint32_t(usize));
  put16(zip, uint32_t(fname.size()));
  put16(zip, sizes64 ? 20 : 0);
  zip.insert(zip.end(), fname.begin(), fname.end());
  if (sizes64) {
    put16(zip, 0x0001);
    put16(zip, 16);
    put64(zip, usize);
    put64(zip, csize);
  }
  zip.insert(zip.end(), body.begin(), body.end());

  std::vector<uint8_t> extra;
  if (sizes64 || off64) {
    put16(extra, 0x0001);
    put16(extra, uint32_t((sizes64 ? 16 : 0) + (off64 ? 8 : 0)));
    if (sizes64) {
      put64(extra, usize);
      put64(extra, csize);
    }
    if (off64) put64(extra, offset);
  }
  put32(cd, kSigCentral);
  put16(cd, 0x0300 | version);  // made by: Unix
  put16(cd, version);
  put16(cd, flags);
  put16(cd, method);
  put16(cd, 0);
  put16(cd, 0x0021);
  put32(cd, crc);
  put32(cd, sizes64 ? uint32_t(kU32Max) : uint32_t(csize));
  put32(cd, sizes64 ? uint32_t(kU32Max) : uint32_t(usize));
  put16(cd, uint32_t(fname.size()));
  put16(cd, uint32_t(extra.size()));
  put16(cd, 0);            // comment
  put16(cd, 0);            // disk
  put16(cd, 0);            // internal attributes
  put32(cd, 0644u << 16);  // external attributes: -rw-r--r--
  put32(cd, off64 ? uint32_t(kU32Max) : uint32_t(offset));
  cd.insert(cd.end(), fname.begin(), fname.end());
  cd.insert(cd.end(), extra.begin(), extra.end());
}

}  // namespace

// ================================================================ public API

std::string dtype_name(DType d) {
  switch (d) {
    case DType::kFloat32:
      return "float32";
    case DType::kFloat64:
      return "float64";
    case DType::kInt32:
      return "int32";
    case DType::kInt64:
      return "int64";
    case DType::kUInt8:
      return "uint8";
    case DType::kUInt32:
      return "uint32";
    case DType::kBool:
      return "bool";
    case DType::kUnicode:
      return "unicode";
    case DType::kBytes:
      return "bytes";
  }
  return "?";
}

std::string shape_str(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) s += (i ? "," : "") + std::to_string(shape[i]);
  return s + "]";
}

int64_t NpyArray::numel() const {
  int64_t n = checked_numel(shape);
  MSHAPE_CHECK(n >= 0, "NpyArray: invalid shape ", shape_str(shape));
  return n;
}

std::vector<std::string> NpyArray::strings() const {
  MSHAPE_CHECK(is_string(), "NpyArray::strings: array is ", dtype_name(dtype),
               ", not a string array");
  check_consistent(*this, "NpyArray::strings");
  const size_t isz = size_t(itemsize);
  const size_t n = isz ? data.size() / isz : 0;
  std::vector<std::string> out(n);
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* e = data.data() + i * isz;
    if (dtype == DType::kBytes) {
      size_t len = isz;
      while (len > 0 && e[len - 1] == 0) --len;
      out[i].assign(reinterpret_cast<const char*>(e), len);
    } else {
      size_t len = isz / 4;
      while (len > 0 && rd32(e + 4 * (len - 1)) == 0) --len;
      for (size_t k = 0; k < len; ++k) append_utf8(out[i], rd32(e + 4 * k));
    }
  }
  return out;
}

NpyArray NpyArray::from_strings(const std::vector<std::string>& s, std::vector<int64_t> shape,
                                bool unicode) {
  if (shape.empty()) shape = {int64_t(s.size())};
  int64_t n = checked_numel(shape);
  MSHAPE_CHECK(n >= 0 && uint64_t(n) == s.size(), "from_strings: shape ", shape_str(shape),
               " does not match ", s.size(), " strings");
  NpyArray a;
  a.dtype = unicode ? DType::kUnicode : DType::kBytes;
  a.shape = shape;
  if (unicode) {
    std::vector<std::vector<uint32_t>> cps;
    size_t maxlen = 1;
    for (size_t i = 0; i < s.size(); ++i) {
      cps.push_back(decode_utf8(s[i], i));
      maxlen = std::max(maxlen, cps.back().size());
    }
    a.itemsize = int64_t(4 * maxlen);
    a.data.assign(s.size() * 4 * maxlen, 0);
    for (size_t i = 0; i < s.size(); ++i)
      for (size_t k = 0; k < cps[i].size(); ++k) {
        uint8_t* p = a.data.data() + (i * maxlen + k) * 4;
        uint32_t c = cps[i][k];
        p[0] = uint8_t(c), p[1] = uint8_t(c >> 8), p[2] = uint8_t(c >> 16), p[3] = uint8_t(c >> 24);
      }
  } else {
    size_t maxlen = 1;
    for (const auto& x : s) maxlen = std::max(maxlen, x.size());
    a.itemsize = int64_t(maxlen);
    a.data.assign(s.size() * maxlen, 0);
    for (size_t i = 0; i < s.size(); ++i)
      std::memcpy(a.data.data() + i * maxlen, s[i].data(), s[i].size());
  }
  return a;
}

NpyArray parse_npy(const uint8_t* data, size_t size, const std::string& name) {
  static const uint8_t kMagic[6] = {0x93, 'N', 'U', 'M', 'P', 'Y'};
  MSHAPE_CHECK(size >= 10 && std::memcmp(data, kMagic, 6) == 0, name,
               size < 10 ? ": truncated npy (shorter than the 10-byte preamble)"
                         : ": not an npy file (bad magic)");
  const uint8_t major = data[6], minor = data[7];
  MSHAPE_CHECK((major == 1 || major == 2 || major == 3) && minor == 0, name,
               ": unsupported npy format version ", int(major), ".", int(minor));
  size_t pre = major == 1 ? 10 : 12;
  MSHAPE_CHECK(size >= pre, name, ": truncated npy preamble");
  uint64_t hlen = major == 1 ? rd16(data + 8) : rd32(data + 8);
  MSHAPE_CHECK(hlen <= size - pre, name, ": truncated npy header: header says ", hlen,
               " bytes, file has ", size - pre);
  std::string header(reinterpret_cast<const char*>(data + pre), size_t(hlen));
  std::string descr;
  bool fortran = false;
  NpyArray a;
  HeaderParser(header, name).parse(&descr, &fortran, &a.shape);
  DescrInfo info = parse_descr(descr, name);
  a.dtype = info.dtype;
  a.itemsize = info.itemsize;

  const int64_t n = checked_numel(a.shape);
  int64_t nbytes = 0;
  MSHAPE_CHECK(n >= 0 && !__builtin_mul_overflow(n, a.itemsize, &nbytes), name, ": absurd shape ",
               shape_str(a.shape), " for ", descr);
  const size_t off = pre + size_t(hlen);
  const uint64_t avail = size - off;
  const std::string type = a.is_string() ? descr : dtype_name(a.dtype);
  MSHAPE_CHECK(uint64_t(nbytes) <= avail, name, ": truncated data: header says ",
               shape_str(a.shape), " ", type, " (", nbytes, " bytes), ", avail, " present");
  MSHAPE_CHECK(uint64_t(nbytes) == avail, name, ": ", avail - uint64_t(nbytes),
               " unexpected bytes after the array data (", shape_str(a.shape), " ", type, ")");
  a.data.assign(data + off, data + off + size_t(nbytes));
  if (info.swap) byteswap_units(a.data, info.swap_unit);
  if (fortran) a.data = fortran_to_c(a.data, a.shape, a.itemsize);
  if (a.dtype == DType::kBool)  // torch bools must be 0/1
    for (auto& b : a.data) b = b ? 1 : 0;
  return a;
}

std::vector<uint8_t> serialize_npy(const NpyArray& a) {
  check_consistent(a, "serialize_npy");
  std::string h = "{'descr': '" + descr_of(a) + "', 'fortran_order': False, 'shape': (";
  for (size_t i = 0; i < a.shape.size(); ++i) h += (i ? ", " : "") + std::to_string(a.shape[i]);
  if (a.shape.size() == 1) h += ",";
  h += "), }";
  // Pad with spaces so the data starts on a 64-byte boundary, as numpy does.
  size_t pre = 10;
  size_t total = pre + h.size() + 1;
  if ((total + 63) / 64 * 64 - pre > 0xFFFF) {
    pre = 12;
    total = pre + h.size() + 1;
  }
  h.append((64 - total % 64) % 64, ' ');
  h += '\n';
  std::vector<uint8_t> out = {0x93, 'N', 'U', 'M', 'P', 'Y', uint8_t(pre == 10 ? 1 : 2), 0};
  if (pre == 10)
    put16(out, uint32_t(h.size()));
  else
    put32(out, uint32_t(h.size()));
  out.insert(out.end(), h.begin(), h.end());
  out.insert(out.end(), a.data.begin(), a.data.end());
  return out;
}

Npz detail::parse_npz(const uint8_t* d, size_t n, const std::string& name, bool check_crc) {
  ZipEnd end = find_end(d, n, name);
  Npz out;
  size_t p = size_t(end.cd_offset);
  const size_t cd_end = size_t(end.cd_offset + end.cd_size);
  for (uint64_t i = 0; i < end.entries; ++i) {
    MSHAPE_CHECK(p + 46 <= cd_end && rd32(d + p) == kSigCentral, name,
                 ": corrupt zip central directory (entry ", i, ")");
    const uint8_t* c = d + p;
    Member m;
    m.flags = rd16(c + 8);
    m.method = rd16(c + 10);
    m.crc = rd32(c + 16);
    m.csize = rd32(c + 20);
    m.usize = rd32(c + 24);
    const size_t name_len = rd16(c + 28), extra_len = rd16(c + 30), comment_len = rd16(c + 32);
    m.offset = rd32(c + 42);
    MSHAPE_CHECK(p + 46 + name_len + extra_len + comment_len <= cd_end, name,
                 ": corrupt zip central directory (entry ", i, " overruns it)");
    m.fname.assign(reinterpret_cast<const char*>(c + 46), name_len);
    const std::string key = key_of(m.fname);
    const std::string what = str_cat(name, ": key '", printable(key), "'");
    apply_zip64_extra(c + 46 + name_len, extra_len, &m, what);
    p += 46 + name_len + extra_len + comment_len;

    if (!m.fname.empty() && m.fname.back() == '/') continue;  // directory entry
    MSHAPE_CHECK(!(m.flags & 0x0001), what, ": encrypted zip members are not supported");
    MSHAPE_CHECK(m.method == 0 || m.method == 8, what, ": unsupported zip compression method ",
                 m.method, " (only stored and deflated)");
    MSHAPE_CHECK(!out.count(key), what, ": duplicate key");

    // Local header: its sizes may be zero (data descriptor, flag bit 3); the
    // central directory is authoritative, the local header only locates the data.
    MSHAPE_CHECK(m.offset <= n && n - m.offset >= 30 && rd32(d + m.offset) == kSigLocal, what,
                 ": corrupt zip local header at offset ", m.offset);
    const uint8_t* l = d + m.offset;
    const uint64_t data_off = m.offset + 30 + rd16(l + 26) + rd16(l + 28);
    MSHAPE_CHECK(data_off <= n && m.csize <= n - data_off, what,
                 ": truncated zip member: directory says ", m.csize, " bytes at offset ", data_off,
                 ", archive has ", n);
    const uint8_t* body = d + data_off;
    std::vector<uint8_t> inflated;
    const uint8_t* raw = body;
    if (m.method == 8) {
      inflated = inflate_raw(body, size_t(m.csize), m.usize, what);
      raw = inflated.data();
    } else {
      MSHAPE_CHECK(m.csize == m.usize, what, ": stored zip member with compressed size ", m.csize,
                   " != uncompressed size ", m.usize);
    }
    if (check_crc) {
      const uint32_t crc = crc32_of(raw, size_t(m.usize));
      MSHAPE_CHECK(crc == m.crc, what, ": CRC-32 mismatch (corrupt member)");
    }
    out.emplace(key, parse_npy(raw, size_t(m.usize), what));
  }
  return out;
}

Npz parse_npz(const uint8_t* data, size_t size, const std::string& name) {
  return detail::parse_npz(data, size, name, true);
}

std::vector<uint8_t> detail::serialize_npz(const Npz& arrays, bool compress, bool force64) {
  std::vector<uint8_t> zip, cd;
  for (const auto& [key, arr] : arrays) {
    std::vector<uint8_t> raw;
    try {
      raw = serialize_npy(arr);
    } catch (const Error& e) {
      fail("save_npz: key '", printable(key), "': ", e.what());
    }
    write_npz_member(zip, cd, key + ".npy", raw, compress, force64);
  }
  const uint64_t cd_offset = zip.size(), cd_size = cd.size(), entries = arrays.size();
  zip.insert(zip.end(), cd.begin(), cd.end());
  const bool end64 = force64 || entries >= 0xFFFF || cd_offset >= kU32Max || cd_size >= kU32Max;
  if (end64) {
    const uint64_t rec = zip.size();
    put32(zip, kSigEnd64);
    put64(zip, 44);  // size of the remaining record
    put16(zip, 0x032D);
    put16(zip, 45);
    put32(zip, 0);
    put32(zip, 0);
    put64(zip, entries);
    put64(zip, entries);
    put64(zip, cd_size);
    put64(zip, cd_offset);
    put32(zip, kSigLoc64);
    put32(zip, 0);
    put64(zip, rec);
    put32(zip, 1);
  }
  put32(zip, kSigEnd);
  put16(zip, 0);
  put16(zip, 0);
  put16(zip, end64 ? 0xFFFF : uint32_t(entries));
  put16(zip, end64 ? 0xFFFF : uint32_t(entries));
  put32(zip, end64 ? uint32_t(kU32Max) : uint32_t(cd_size));
  put32(zip, end64 ? uint32_t(kU32Max) : uint32_t(cd_offset));
  put16(zip, 0);
  return zip;
}

std::vector<uint8_t> serialize_npz(const Npz& arrays, bool compress) {
  return detail::serialize_npz(arrays, compress, false);
}

const NpyArray& npz_get(const Npz& npz, const std::string& key, const std::string& file) {
  auto it = npz.find(key);
  if (it == npz.end()) {
    std::string keys;
    for (const auto& kv : npz) keys += (keys.empty() ? "" : ", ") + kv.first;
    fail(file, ": missing key '", key, "' (has: ", keys.empty() ? "nothing" : keys, ")");
  }
  return it->second;
}

}  // namespace mshape::io

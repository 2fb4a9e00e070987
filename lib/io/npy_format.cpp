// NumPy .npy / .npz parsing and serialisation on raw bytes.
//
// Torch-free and filesystem-free on purpose: the libFuzzer target
// (tests/fuzz/fuzz_npy.cpp) compiles this file alone with libzip. The zip
// container is libzip's; the npy header parser is ours (no library parses
// numpy's header, a Python dict literal). Every read is
// bounds-checked against the input; sizes taken from headers are validated
// against the bytes actually present before anything is allocated.

#include <zip.h>

#include <algorithm>
#include <cassert>
#include <cstring>
#include <limits>
#include <memory>
#include <set>

#include "core/error.h"
#include "io/npy.h"
#include "io/utf8.h"

namespace mshape::io {
namespace {

constexpr int kMaxDims = 64;  // numpy 2 allows 64 dims; anything above is malformed
constexpr int64_t kMaxDim = int64_t{1} << 62;

// ---------------------------------------------------------------- little-endian reads/writes

uint16_t rd16(const uint8_t* p) { return uint16_t(p[0] | (p[1] << 8)); }
uint32_t rd32(const uint8_t* p) {
  return uint32_t(p[0]) | (uint32_t(p[1]) << 8) | (uint32_t(p[2]) << 16) | (uint32_t(p[3]) << 24);
}

void put16(std::vector<uint8_t>& o, uint32_t v) {
  o.push_back(uint8_t(v));
  o.push_back(uint8_t(v >> 8));
}
void put32(std::vector<uint8_t>& o, uint32_t v) {
  put16(o, v & 0xFFFF);
  put16(o, v >> 16);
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

// ---------------------------------------------------------------- zip (libzip)
// The zip container is libzip's (zip64, data descriptors, deflate, CRC-32);
// what stays ours is the npz convention on top: "<key>.npy" members, one npy
// each, keys unique, every error one line naming the file and the key.

std::string zip_error_text(zip_error_t* e) {
  const char* s = zip_error_strerror(e);
  return s != nullptr ? s : "unknown zip error";
}

struct ZipDiscard {
  void operator()(zip_t* z) const { zip_discard(z); }
};
struct ZipFileClose {
  void operator()(zip_file_t* f) const { zip_fclose(f); }
};

// Deflate cannot expand data by more than ~1032:1; a directory claiming more
// is corrupt, and is rejected before anything that size is allocated.
constexpr uint64_t kMaxDeflateRatio = 1032;

std::vector<uint8_t> read_member(zip_t* za, zip_uint64_t index, const zip_stat_t& st,
                                 size_t archive_size, const std::string& what) {
  const bool have = (st.valid & ZIP_STAT_SIZE) && (st.valid & ZIP_STAT_COMP_SIZE);
  MSHAPE_CHECK(have, what, ": corrupt zip directory entry (no sizes)");
  MSHAPE_CHECK(st.comp_size <= archive_size, what, ": truncated zip member: directory says ",
               st.comp_size, " bytes, archive has ", archive_size);
  MSHAPE_CHECK(st.size <= st.comp_size * kMaxDeflateRatio + 1024, what,
               ": corrupt zip member: ", st.size, " bytes claimed from ", st.comp_size);
  std::unique_ptr<zip_file_t, ZipFileClose> f(zip_fopen_index(za, index, 0));
  if (!f) fail(what, ": cannot open zip member: ", zip_error_text(zip_get_error(za)));
  std::vector<uint8_t> out(size_t(st.size));
  size_t got = 0;
  while (got < out.size()) {
    zip_int64_t r = zip_fread(f.get(), out.data() + got, out.size() - got);
    if (r < 0) fail(what, ": corrupt zip member: ", zip_error_text(zip_file_get_error(f.get())));
    if (r == 0) break;
    got += size_t(r);
  }
  MSHAPE_CHECK(got == out.size(), what, ": truncated zip member: ", got, " of ", out.size(),
               " bytes");
  // One more read reaches the end, where libzip checks the CRC-32.
  uint8_t extra = 0;
  zip_int64_t r = zip_fread(f.get(), &extra, 1);
  if (r < 0) fail(what, ": corrupt zip member: ", zip_error_text(zip_file_get_error(f.get())));
  MSHAPE_CHECK(r == 0, what, ": zip member longer than its directory entry");
  return out;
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

Npz parse_npz(const uint8_t* d, size_t n, const std::string& name) {
  // libzip opens an empty buffer as an empty archive; a file is never that.
  MSHAPE_CHECK(n > 0, name, ": empty file, not a zip archive");
  zip_error_t err;
  zip_error_init(&err);
  zip_source_t* src = zip_source_buffer_create(d, n, 0, &err);
  if (src == nullptr) {
    std::string msg = zip_error_text(&err);
    zip_error_fini(&err);
    fail(name, ": ", msg);
  }
  std::unique_ptr<zip_t, ZipDiscard> za(zip_open_from_source(src, ZIP_RDONLY | ZIP_CHECKCONS, &err));
  if (!za) {
    zip_source_free(src);
    const bool nozip = zip_error_code_zip(&err) == ZIP_ER_NOZIP;
    std::string msg = zip_error_text(&err);
    zip_error_fini(&err);
    if (nozip) fail(name, ": not a zip archive (truncated, or not an npz)");
    fail(name, ": corrupt zip archive (", msg, ")");
  }
  zip_error_fini(&err);
  Npz out;
  const zip_int64_t entries = zip_get_num_entries(za.get(), 0);
  for (zip_int64_t i = 0; i < entries; ++i) {
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat_index(za.get(), zip_uint64_t(i), 0, &st) != 0 || !(st.valid & ZIP_STAT_NAME))
      fail(name, ": corrupt zip central directory (entry ", i, ")");
    const std::string fname = st.name;
    if (!fname.empty() && fname.back() == '/') continue;  // directory entry
    const std::string key = key_of(fname);
    const std::string what = str_cat(name, ": key '", printable(key), "'");
    MSHAPE_CHECK(!(st.valid & ZIP_STAT_ENCRYPTION_METHOD) || st.encryption_method == ZIP_EM_NONE,
                 what, ": encrypted zip members are not supported");
    MSHAPE_CHECK(!out.count(key), what, ": duplicate key");
    const std::vector<uint8_t> raw = read_member(za.get(), zip_uint64_t(i), st, n, what);
    out.emplace(key, parse_npy(raw.data(), raw.size(), what));
  }
  return out;
}

std::vector<uint8_t> serialize_npz(const Npz& arrays, bool compress) {
  // libzip writes nothing at all for an archive without members; numpy's
  // np.savez() writes the 22-byte end record alone.
  if (arrays.empty()) return {0x50, 0x4b, 0x05, 0x06, 0, 0, 0, 0, 0, 0, 0,
                              0,    0,    0,    0,    0, 0, 0, 0, 0, 0, 0};
  // Members are added by reference: their bytes must live until zip_close().
  std::vector<std::vector<uint8_t>> raws;
  raws.reserve(arrays.size());
  for (const auto& [key, arr] : arrays) {
    MSHAPE_CHECK(!key.empty() && key.size() <= 0xFFFF - 4, "save_npz: invalid key '",
                 printable(key), "'");
    try {
      raws.push_back(serialize_npy(arr));
    } catch (const Error& e) {
      fail("save_npz: key '", printable(key), "': ", e.what());
    }
  }
  zip_error_t err;
  zip_error_init(&err);
  zip_source_t* buf = zip_source_buffer_create(nullptr, 0, 0, &err);
  MSHAPE_CHECK(buf != nullptr, "save_npz: ", zip_error_text(&err));
  zip_source_keep(buf);  // ours after zip_close(), to read the archive back
  zip_t* za = zip_open_from_source(buf, ZIP_TRUNCATE, &err);
  if (za == nullptr) {
    zip_source_free(buf);
    fail("save_npz: ", zip_error_text(&err));
  }
  auto give_up = [&](const std::string& what) {
    std::string msg = zip_error_text(zip_get_error(za));
    zip_discard(za);
    zip_source_free(buf);
    fail("save_npz: ", what, ": ", msg);
  };
  size_t k = 0;
  for (const auto& kv : arrays) {
    const std::vector<uint8_t>& raw = raws[k++];
    const std::string fname = kv.first + ".npy";
    zip_source_t* s = zip_source_buffer(za, raw.data(), raw.size(), 0);
    if (s == nullptr) give_up("key '" + printable(kv.first) + "'");
    const zip_int64_t idx = zip_file_add(za, fname.c_str(), s, ZIP_FL_ENC_UTF_8);
    if (idx < 0) {
      zip_source_free(s);
      give_up("key '" + printable(kv.first) + "'");
    }
    // A fixed time stamp: the same arrays give the same bytes.
    if (zip_set_file_compression(za, zip_uint64_t(idx), compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE,
                                 0) != 0 ||
        zip_file_set_mtime(za, zip_uint64_t(idx), 946728000 /* 2000-01-01 12:00 UTC */, 0) != 0)
      give_up("key '" + printable(kv.first) + "'");
  }
  if (zip_close(za) != 0) give_up("writing the archive");
  std::vector<uint8_t> out;
  zip_stat_t st;
  zip_stat_init(&st);
  bool ok = zip_source_open(buf) == 0;
  if (ok && zip_source_stat(buf, &st) == 0 && (st.valid & ZIP_STAT_SIZE)) {
    out.resize(size_t(st.size));
    ok = zip_source_read(buf, out.data(), out.size()) == zip_int64_t(out.size());
  } else {
    ok = false;
  }
  zip_source_close(buf);
  zip_source_free(buf);
  MSHAPE_CHECK(ok, "save_npz: cannot read the written archive back");
  return out;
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

// JSON value, strict recursive-descent parser, and writer.
//
// Torch-free. The parser tracks line/column for error messages, bounds nesting
// depth, validates UTF-8, and parses numbers with std::from_chars (locale
// independent, exact round trip with to_chars).

#include "io/json.h"
#include "io/utf8.h"

#include <charconv>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/fs.h"

namespace mshape::io {

const char* json_type_name(Json::Type t) {
  switch (t) {
    case Json::Type::kNull:
      return "null";
    case Json::Type::kBool:
      return "bool";
    case Json::Type::kNumber:
      return "number";
    case Json::Type::kString:
      return "string";
    case Json::Type::kArray:
      return "array";
    case Json::Type::kObject:
      return "object";
  }
  return "?";
}

namespace {

[[noreturn]] void type_error(Json::Type want, Json::Type got) {
  fail("JSON: expected ", json_type_name(want), ", got ", json_type_name(got));
}

constexpr int kMaxDepth = 512;

class Parser {
 public:
  Parser(const std::string& s, const std::string& name) : s_(s), name_(name) {}

  Json document() {
    ws();
    Json v = value(0);
    ws();
    if (pos_ != s_.size()) err("unexpected characters after the JSON value");
    return v;
  }

 private:
  [[noreturn]] void err(const std::string& what) const {
    size_t line = 1, col = 1;
    for (size_t i = 0; i < pos_ && i < s_.size(); ++i) {
      if (s_[i] == '\n') {
        ++line;
        col = 1;
      } else {
        ++col;
      }
    }
    fail(name_, ": invalid JSON at line ", line, ", column ", col, ": ", what);
  }
  char peek() const { return pos_ < s_.size() ? s_[pos_] : '\0'; }
  bool at_end() const { return pos_ >= s_.size(); }
  void ws() {
    while (!at_end() &&
           (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r'))
      ++pos_;
  }
  void literal(const char* word) {
    size_t n = std::strlen(word);
    if (s_.compare(pos_, n, word) != 0) err(str_cat("invalid literal (expected '", word, "')"));
    pos_ += n;
  }

  Json value(int depth) {
    if (depth > kMaxDepth) err(str_cat("nesting deeper than ", kMaxDepth, " levels"));
    if (at_end()) err("unexpected end of input, expected a value");
    switch (peek()) {
      case '{':
        return object(depth);
      case '[':
        return array(depth);
      case '"':
        return Json(string());
      case 't':
        literal("true");
        return Json(true);
      case 'f':
        literal("false");
        return Json(false);
      case 'n':
        literal("null");
        return Json();
      default:
        if (peek() == '-' || (peek() >= '0' && peek() <= '9')) return Json(number());
        err(str_cat("unexpected character '", printable(peek()), "'"));
    }
  }

  static std::string printable(char c) {
    if (c >= 0x20 && c < 0x7F) return std::string(1, c);
    return str_cat("\\x", "0123456789abcdef"[(uint8_t(c) >> 4) & 0xF], "0123456789abcdef"[c & 0xF]);
  }

  Json object(int depth) {
    ++pos_;  // '{'
    Json::Object obj;
    ws();
    if (peek() == '}') {
      ++pos_;
      return Json(std::move(obj));
    }
    for (;;) {
      ws();
      if (peek() != '"') err("expected a string key");
      size_t key_pos = pos_;
      std::string key = string();
      ws();
      if (peek() != ':') err("expected ':' after key");
      ++pos_;
      ws();
      Json v = value(depth + 1);
      if (!obj.emplace(std::move(key), std::move(v)).second) {
        pos_ = key_pos;
        err("duplicate key");
      }
      ws();
      if (peek() == ',') {
        ++pos_;
        continue;
      }
      if (peek() == '}') {
        ++pos_;
        return Json(std::move(obj));
      }
      err(at_end() ? "unterminated object" : "expected ',' or '}'");
    }
  }

  Json array(int depth) {
    ++pos_;  // '['
    Json::Array arr;
    ws();
    if (peek() == ']') {
      ++pos_;
      return Json(std::move(arr));
    }
    for (;;) {
      ws();
      arr.push_back(value(depth + 1));
      ws();
      if (peek() == ',') {
        ++pos_;
        continue;
      }
      if (peek() == ']') {
        ++pos_;
        return Json(std::move(arr));
      }
      err(at_end() ? "unterminated array" : "expected ',' or ']'");
    }
  }

  double number() {
    const size_t start = pos_;
    if (peek() == '-') ++pos_;
    if (peek() == '0') {
      ++pos_;
    } else if (peek() >= '1' && peek() <= '9') {
      while (peek() >= '0' && peek() <= '9') ++pos_;
    } else {
      err("invalid number");
    }
    if (peek() == '.') {
      ++pos_;
      if (!(peek() >= '0' && peek() <= '9')) err("invalid number (digit expected after '.')");
      while (peek() >= '0' && peek() <= '9') ++pos_;
    }
    if (peek() == 'e' || peek() == 'E') {
      ++pos_;
      if (peek() == '+' || peek() == '-') ++pos_;
      if (!(peek() >= '0' && peek() <= '9')) err("invalid number (digit expected in exponent)");
      while (peek() >= '0' && peek() <= '9') ++pos_;
    }
    double x = 0;
    auto r = std::from_chars(s_.data() + start, s_.data() + pos_, x);
    if (r.ec == std::errc::result_out_of_range) {
      pos_ = start;
      err("number out of range");
    }
    if (r.ec != std::errc() || r.ptr != s_.data() + pos_) {
      pos_ = start;
      err("invalid number");
    }
    return x;
  }

  uint32_t hex4() {
    if (s_.size() - pos_ < 4) err("truncated \\u escape");
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) {
      char c = s_[pos_++];
      v <<= 4;
      if (c >= '0' && c <= '9')
        v |= uint32_t(c - '0');
      else if (c >= 'a' && c <= 'f')
        v |= uint32_t(c - 'a' + 10);
      else if (c >= 'A' && c <= 'F')
        v |= uint32_t(c - 'A' + 10);
      else
        err("invalid hex digit in \\u escape");
    }
    return v;
  }

  // Copies one UTF-8 encoded code point starting at pos_, validating it.
  void utf8_char(std::string& out) {
    const uint8_t b = uint8_t(s_[pos_]);
    int len = (b >> 5) == 0x6 ? 2 : (b >> 4) == 0xE ? 3 : (b >> 3) == 0x1E ? 4 : 0;
    if (len == 0 || s_.size() - pos_ < size_t(len)) err("invalid UTF-8 in string");
    uint32_t cp = len == 2 ? (b & 0x1F) : len == 3 ? (b & 0x0F) : (b & 0x07);
    for (int k = 1; k < len; ++k) {
      uint8_t c = uint8_t(s_[pos_ + size_t(k)]);
      if ((c & 0xC0) != 0x80) err("invalid UTF-8 in string");
      cp = (cp << 6) | (c & 0x3F);
    }
    static const uint32_t kMin[5] = {0, 0, 0x80, 0x800, 0x10000};
    if (cp < kMin[len] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF))
      err("invalid UTF-8 in string");
    out.append(s_, pos_, size_t(len));
    pos_ += size_t(len);
  }

  std::string string() {
    ++pos_;  // opening quote
    std::string out;
    for (;;) {
      if (at_end()) err("unterminated string");
      const char c = s_[pos_];
      if (c == '"') {
        ++pos_;
        return out;
      }
      if (uint8_t(c) < 0x20) err("unescaped control character in string");
      if (uint8_t(c) >= 0x80) {
        utf8_char(out);
        continue;
      }
      if (c != '\\') {
        out += c;
        ++pos_;
        continue;
      }
      ++pos_;
      if (at_end()) err("unterminated escape");
      const char e = s_[pos_++];
      switch (e) {
        case '"':
          out += '"';
          break;
        case '\\':
          out += '\\';
          break;
        case '/':
          out += '/';
          break;
        case 'b':
          out += '\b';
          break;
        case 'f':
          out += '\f';
          break;
        case 'n':
          out += '\n';
          break;
        case 'r':
          out += '\r';
          break;
        case 't':
          out += '\t';
          break;
        case 'u': {
          uint32_t cp = hex4();
          if (cp >= 0xD800 && cp <= 0xDBFF) {
            if (s_.compare(pos_, 2, "\\u") != 0) err("lone high surrogate in \\u escape");
            pos_ += 2;
            uint32_t lo = hex4();
            if (lo < 0xDC00 || lo > 0xDFFF) err("invalid low surrogate in \\u escape");
            cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
          } else if (cp >= 0xDC00 && cp <= 0xDFFF) {
            err("lone low surrogate in \\u escape");
          }
          append_utf8(out, cp);
          break;
        }
        default:
          --pos_;
          err(str_cat("invalid escape '\\", printable(e), "'"));
      }
    }
  }

  const std::string& s_;
  const std::string& name_;
  size_t pos_ = 0;
};

void write_string(std::string& out, const std::string& s) {
  out += '"';
  for (char c : s) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\r':
        out += "\\r";
        break;
      case '\t':
        out += "\\t";
        break;
      case '\b':
        out += "\\b";
        break;
      case '\f':
        out += "\\f";
        break;
      default:
        if (uint8_t(c) < 0x20) {
          static const char* hex = "0123456789abcdef";
          out += "\\u00";
          out += hex[(uint8_t(c) >> 4) & 0xF];
          out += hex[c & 0xF];
        } else {
          out += c;  // UTF-8 passes through
        }
    }
  }
  out += '"';
}

void write_number(std::string& out, double x) {
  MSHAPE_CHECK(std::isfinite(x), "to_json: non-finite number ", x, " has no JSON form");
  char buf[64];
  // Integral values print without exponent or fraction ("3", not "3e+00").
  if (x == std::floor(x) && std::fabs(x) < 9007199254740992.0) {
    auto r = std::to_chars(buf, buf + sizeof buf, int64_t(x));
    out.append(buf, r.ptr);
    return;
  }
  auto r = std::to_chars(buf, buf + sizeof buf, x);  // shortest exact round trip
  out.append(buf, r.ptr);
}

void write(std::string& out, const Json& v, int indent, int level) {
  auto newline = [&](int lvl) {
    if (indent < 0) return;
    out += '\n';
    out.append(size_t(indent) * size_t(lvl), ' ');
  };
  switch (v.type()) {
    case Json::Type::kNull:
      out += "null";
      break;
    case Json::Type::kBool:
      out += v.as_bool() ? "true" : "false";
      break;
    case Json::Type::kNumber:
      write_number(out, v.as_number());
      break;
    case Json::Type::kString:
      write_string(out, v.as_string());
      break;
    case Json::Type::kArray: {
      const auto& a = v.as_array();
      out += '[';
      for (size_t i = 0; i < a.size(); ++i) {
        if (i) out += ',';
        newline(level + 1);
        write(out, a[i], indent, level + 1);
      }
      if (!a.empty()) newline(level);
      out += ']';
      break;
    }
    case Json::Type::kObject: {
      const auto& o = v.as_object();
      out += '{';
      bool first = true;
      for (const auto& [k, x] : o) {
        if (!first) out += ',';
        first = false;
        newline(level + 1);
        write_string(out, k);
        out += indent < 0 ? ":" : ": ";
        write(out, x, indent, level + 1);
      }
      if (!o.empty()) newline(level);
      out += '}';
      break;
    }
  }
}

}  // namespace

bool Json::as_bool() const {
  if (type_ != Type::kBool) type_error(Type::kBool, type_);
  return bool_;
}
double Json::as_number() const {
  if (type_ != Type::kNumber) type_error(Type::kNumber, type_);
  return num_;
}
int64_t Json::as_int() const {
  double x = as_number();
  MSHAPE_CHECK(x == std::floor(x) && x >= -9223372036854775808.0 && x < 9223372036854775808.0,
               "JSON: expected an integer, got ", x);
  return int64_t(x);
}
const std::string& Json::as_string() const {
  if (type_ != Type::kString) type_error(Type::kString, type_);
  return str_;
}
const Json::Array& Json::as_array() const {
  if (type_ != Type::kArray) type_error(Type::kArray, type_);
  return arr_;
}
Json::Array& Json::as_array() {
  if (type_ != Type::kArray) type_error(Type::kArray, type_);
  return arr_;
}
const Json::Object& Json::as_object() const {
  if (type_ != Type::kObject) type_error(Type::kObject, type_);
  return obj_;
}
Json::Object& Json::as_object() {
  if (type_ != Type::kObject) type_error(Type::kObject, type_);
  return obj_;
}

bool Json::contains(const std::string& key) const {
  return type_ == Type::kObject && obj_.count(key) > 0;
}
const Json& Json::at(const std::string& key) const {
  const Object& o = as_object();
  auto it = o.find(key);
  MSHAPE_CHECK(it != o.end(), "JSON: missing key '", key, "'");
  return it->second;
}
const Json& Json::at(size_t i) const {
  const Array& a = as_array();
  MSHAPE_CHECK(i < a.size(), "JSON: index ", i, " out of range (array of ", a.size(), ")");
  return a[i];
}
size_t Json::size() const {
  if (type_ == Type::kArray) return arr_.size();
  if (type_ == Type::kObject) return obj_.size();
  fail("JSON: size() of a ", json_type_name(type_));
}
Json& Json::operator[](const std::string& key) {
  if (type_ == Type::kNull) type_ = Type::kObject;
  return as_object()[key];
}
void Json::push_back(Json v) {
  if (type_ == Type::kNull) type_ = Type::kArray;
  as_array().push_back(std::move(v));
}
bool Json::operator==(const Json& o) const {
  if (type_ != o.type_) return false;
  switch (type_) {
    case Type::kNull:
      return true;
    case Type::kBool:
      return bool_ == o.bool_;
    case Type::kNumber:
      return num_ == o.num_;
    case Type::kString:
      return str_ == o.str_;
    case Type::kArray:
      return arr_ == o.arr_;
    case Type::kObject:
      return obj_ == o.obj_;
  }
  return false;
}

Json parse_json(const std::string& text, const std::string& name) {
  return Parser(text, name).document();
}

Json load_json(const std::string& path) { return parse_json(read_text_file(path), path); }

std::string to_json(const Json& v, int indent) {
  std::string out;
  write(out, v, indent, 0);
  return out;
}

void save_json(const std::string& path, const Json& v, int indent) {
  std::string text;
  try {
    text = to_json(v, indent) + "\n";
  } catch (const Error& e) {
    fail(path, ": ", e.what());
  }
  write_file_atomic(path, text);
}

}  // namespace mshape::io

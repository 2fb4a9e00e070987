#include "io/json_file.h"

#include <cmath>
#include <set>
#include <vector>

#include "core/error.h"
#include "core/fs.h"

namespace mshape::io {

namespace {

constexpr int kMaxDepth = 512;

// nlohmann's messages start "[json.exception.parse_error.101] parse error at
// line 1, column 5: syntax error ..."; the byte offset is given separately.
std::string strip_prefix(const std::string& what) {
  size_t p = what.find("] ");
  std::string s = p == std::string::npos ? what : what.substr(p + 2);
  const std::string pe = "parse error";
  if (s.compare(0, pe.size(), pe) == 0) {
    size_t c = s.find(": ");
    if (c != std::string::npos) s = s.substr(c + 2);
  }
  return s;
}

// Finds a non-finite number; returns its JSON pointer in *where.
bool find_non_finite(const nlohmann::json& j, const std::string& at, std::string* where) {
  if (j.is_number_float() && !std::isfinite(j.get<double>())) {
    *where = at.empty() ? "/" : at;
    return true;
  }
  if (j.is_object()) {
    for (const auto& [k, v] : j.items())
      if (find_non_finite(v, at + "/" + k, where)) return true;
  } else if (j.is_array()) {
    for (size_t i = 0; i < j.size(); ++i)
      if (find_non_finite(j[i], at + "/" + std::to_string(i), where)) return true;
  }
  return false;
}

}  // namespace

nlohmann::json parse_json_text(const std::string& text, const std::string& name) {
  using nlohmann::json;
  // The callback sees each key before its value: one set of keys per open object.
  std::vector<std::set<std::string>> keys;
  std::string problem;
  auto cb = [&](int depth, json::parse_event_t event, json& parsed) {
    if (!problem.empty()) return false;
    switch (event) {
      case json::parse_event_t::object_start:
        keys.emplace_back();
        break;
      case json::parse_event_t::object_end:
        if (!keys.empty()) keys.pop_back();
        break;
      case json::parse_event_t::key:
        if (!keys.empty() && !keys.back().insert(parsed.get<std::string>()).second)
          problem = "duplicate key '" + parsed.get<std::string>() + "'";
        break;
      default:
        break;
    }
    if (depth > kMaxDepth) problem = "nested deeper than " + std::to_string(kMaxDepth) + " levels";
    return problem.empty();
  };
  // nlohmann stops at a NUL byte and ignores what follows; JSON allows none
  // (not even in strings, where it must be written \u0000).
  if (const size_t nul = text.find('\0'); nul != std::string::npos)
    fail(name, ": invalid JSON at byte ", nul + 1, ": NUL byte");
  json j;
  try {
    j = json::parse(text, cb, /*allow_exceptions=*/true, /*ignore_comments=*/false);
  } catch (const json::parse_error& e) {
    // Our own finding came first (the parser went on to fail on what followed).
    if (!problem.empty()) fail(name, ": invalid JSON: ", problem);
    fail(name, ": invalid JSON at byte ", e.byte, ": ", strip_prefix(e.what()));
  } catch (const json::exception& e) {
    // out_of_range 406: "number overflow parsing '1e999'" (no byte offset).
    if (!problem.empty()) fail(name, ": invalid JSON: ", problem);
    fail(name, ": invalid JSON: ", strip_prefix(e.what()));
  }
  if (!problem.empty()) fail(name, ": invalid JSON: ", problem);
  return j;
}

nlohmann::json load_json_file(const std::string& path) {
  return parse_json_text(read_text_file(path), path);
}

std::string dump_json(const nlohmann::json& j, int indent) {
  std::string where;
  MSHAPE_CHECK(!find_non_finite(j, "", &where), "JSON cannot hold NaN or Inf (at ", where, ")");
  try {
    return j.dump(indent < 0 ? -1 : indent);
  } catch (const nlohmann::json::exception& e) {
    fail(strip_prefix(e.what()));  // e.g. invalid UTF-8 in a string
  }
}

void save_json_file(const std::string& path, const nlohmann::json& j, int indent) {
  std::string text;
  try {
    text = dump_json(j, indent) + "\n";
  } catch (const Error& e) {
    fail(path, ": ", e.what());
  }
  write_file_atomic(path, text);
}

void json_error(const std::string& file, const nlohmann::json::exception& e) {
  fail(file, ": ", strip_prefix(e.what()));
}

namespace {
[[noreturn]] void type_must_be(const char* want, const nlohmann::json& j) {
  throw nlohmann::json::type_error::create(
      302, std::string("type must be ") + want + ", but is " + j.type_name(), &j);
}
}  // namespace

double json_number(const nlohmann::json& j) {
  if (!j.is_number()) type_must_be("number", j);
  return j.get<double>();
}

const nlohmann::json& json_array(const nlohmann::json& j) {
  if (!j.is_array()) type_must_be("array", j);
  return j;
}

const nlohmann::json& json_object(const nlohmann::json& j) {
  if (!j.is_object()) type_must_be("object", j);
  return j;
}

int64_t json_int(const nlohmann::json& j) {
  if (j.is_number_integer()) {  // signed, or unsigned within int64
    if (j.is_number_unsigned() && j.get<uint64_t>() > uint64_t(INT64_MAX))
      throw nlohmann::json::type_error::create(302, "integer " + j.dump() + " is out of range", &j);
    return j.get<int64_t>();
  }
  const double x = json_number(j);
  // 2^63 is exactly representable; anything at or above it overflows int64.
  if (x != std::floor(x) || !(x >= -9223372036854775808.0 && x < 9223372036854775808.0))
    throw nlohmann::json::type_error::create(302, "type must be an integer, but is " + j.dump(),
                                             &j);
  return int64_t(x);
}

}  // namespace mshape::io

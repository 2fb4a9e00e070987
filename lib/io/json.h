#pragma once
// A small JSON value type with a strict RFC 8259 parser and a writer, for
// keypoint files (COCO annotations, OpenPose output) and small metadata.
//
// Numbers are doubles (integers up to 2^53 are exact). Objects keep their
// keys sorted (std::map); duplicate keys are a parse error. Strings are UTF-8;
// invalid UTF-8 and lone surrogates in \u escapes are parse errors. Nesting is
// limited to 512 levels so hostile input cannot overflow the stack.

#include <cstdint>
#include <map>
#include <string>
#include <type_traits>
#include <vector>

namespace mshape::io {

class Json {
 public:
  enum class Type { kNull, kBool, kNumber, kString, kArray, kObject };
  using Array = std::vector<Json>;
  using Object = std::map<std::string, Json>;

  Json() = default;  // null
  Json(std::nullptr_t) {}
  Json(bool b) : type_(Type::kBool), bool_(b) {}
  Json(double x) : type_(Type::kNumber), num_(x) {}
  // Any other arithmetic type (int, int64_t, size_t, float, ...) is a number.
  template <class T, class = std::enable_if_t<std::is_arithmetic_v<T> && !std::is_same_v<T, bool> &&
                                              !std::is_same_v<T, double>>>
  Json(T x) : Json(double(x)) {}
  Json(const char* s) : type_(Type::kString), str_(s) {}
  Json(std::string s) : type_(Type::kString), str_(std::move(s)) {}
  Json(Array a) : type_(Type::kArray), arr_(std::move(a)) {}
  Json(Object o) : type_(Type::kObject), obj_(std::move(o)) {}

  Type type() const { return type_; }
  bool is_null() const { return type_ == Type::kNull; }
  bool is_bool() const { return type_ == Type::kBool; }
  bool is_number() const { return type_ == Type::kNumber; }
  bool is_string() const { return type_ == Type::kString; }
  bool is_array() const { return type_ == Type::kArray; }
  bool is_object() const { return type_ == Type::kObject; }

  // Typed access; throws mshape::Error ("expected number, got string") on a
  // type mismatch.
  bool as_bool() const;
  double as_number() const;
  // Throws unless the number is integral and within int64 range.
  int64_t as_int() const;
  const std::string& as_string() const;
  const Array& as_array() const;
  Array& as_array();
  const Object& as_object() const;
  Object& as_object();

  // Object member lookups. at() throws "missing key 'k'" (or on a non-object).
  bool contains(const std::string& key) const;
  const Json& at(const std::string& key) const;
  // Array element; throws on out-of-range or non-array.
  const Json& at(size_t i) const;
  size_t size() const;  // elements of an array or object; throws otherwise

  // Inserts into an object (a null value becomes an empty object first).
  Json& operator[](const std::string& key);
  // Appends to an array (a null value becomes an empty array first).
  void push_back(Json v);

  bool operator==(const Json& o) const;
  bool operator!=(const Json& o) const { return !(*this == o); }

 private:
  Type type_ = Type::kNull;
  bool bool_ = false;
  double num_ = 0;
  std::string str_;
  Array arr_;
  Object obj_;
};

const char* json_type_name(Json::Type t);

// Parses one JSON document (surrounding whitespace allowed). Errors:
// "<name>: invalid JSON at line L, column C: <what>".
Json parse_json(const std::string& text, const std::string& name);
Json load_json(const std::string& path);

// indent < 0: compact one line; otherwise pretty-printed with `indent` spaces.
// Numbers round-trip exactly; NaN/Inf throw mshape::Error.
std::string to_json(const Json& v, int indent = -1);
// Written atomically, pretty-printed, with a trailing newline.
void save_json(const std::string& path, const Json& v, int indent = 2);

}  // namespace mshape::io

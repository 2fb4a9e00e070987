#pragma once
// Options structs and the visitor that maps them 1:1 onto config keys.
//
// Every algorithm has an options struct with in-class defaults, a check() that
// throws mshape::Error on invalid values, and a visit() listing its fields:
//
//   struct RenderOptions {
//     int image_size = 256;           // pixels
//     double focal_length = 300.0;    // pixels at image_size
//     void visit(mshape::OptionsVisitor& v) {
//       v.field("image_size", image_size);
//       v.field("focal_length", focal_length);
//     }
//     void check() const;
//   };
//
// Nested option structs are visited with v.field("render", render), which
// recurses into render.visit(v) and calls render.check() afterwards when the
// visitor validates. The config reader (io/config.h) is one visitor, the
// resolved-config writer another; this header is torch- and yaml-free.
//
// Choices are enums whose user-visible names are declared once, beside the
// enum, with MSHAPE_ENUM_NAMES (found by argument-dependent lookup):
//
//   enum class Rotation { kAxisAngle, k6d };
//   MSHAPE_ENUM_NAMES(Rotation, {Rotation::kAxisAngle, "axis_angle"}, {Rotation::k6d, "6d"})
//   ...
//   Rotation rotation = Rotation::kAxisAngle;
//   v.field("rotation", rotation);          // config value: axis_angle or 6d
//
// The config reader accepts only the listed names (its error lists them), the
// resolved-config writer writes the name; enum_name(x) gives it for logs and
// outputs, parse_enum<E>(text, what) reads one elsewhere.
//
// check() messages name the field they are about first ("lr must be > 0",
// "resolution: must be in [16,4096]", "proxy.sigma ..." for a nested field),
// without the struct's own key path: the config checker prefixes that path
// and the source of the value ("configs/x.yaml: train.optim.lr must be > 0").

#include <cstdint>
#include <functional>
#include <initializer_list>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/error.h"

namespace mshape {

// One allowed value of an enum option: its value (as an integer) and name.
struct EnumChoice {
  int64_t value;
  const char* name;
};

// The names of an enum's values, in the order users see them listed.
template <class E>
class EnumNames {
  static_assert(std::is_enum_v<E>, "EnumNames is for enums");

 public:
  EnumNames(std::initializer_list<std::pair<E, const char*>> names) {
    for (const auto& [e, n] : names) choices_.push_back({static_cast<int64_t>(e), n});
  }
  const std::vector<EnumChoice>& choices() const { return choices_; }
  // The name of `e` ("?" for a value without one, which a check() should catch).
  const char* name(E e) const {
    for (const EnumChoice& c : choices_)
      if (c.value == static_cast<int64_t>(e)) return c.name;
    return "?";
  }
  // Whether `text` is one of the names; sets *out if so.
  bool find(const std::string& text, E* out) const {
    for (const EnumChoice& c : choices_)
      if (text == c.name) {
        *out = static_cast<E>(c.value);
        return true;
      }
    return false;
  }
  // "axis_angle, 6d": the names for messages.
  std::string list() const {
    std::string s;
    for (const EnumChoice& c : choices_) s += (s.empty() ? "" : ", ") + std::string(c.name);
    return s;
  }

 private:
  std::vector<EnumChoice> choices_;
};

// Declares enum_names(E) beside the enum (same namespace, so ADL finds it).
#define MSHAPE_ENUM_NAMES(E, ...)                                   \
  inline const ::mshape::EnumNames<E>& enum_names(E) {             \
    static const ::mshape::EnumNames<E> kNames{__VA_ARGS__};        \
    return kNames;                                                  \
  }

template <class E, class = std::enable_if_t<std::is_enum_v<E>>>
const char* enum_name(E e) {
  return enum_names(E{}).name(e);
}

// The value named `text`; throws mshape::Error "<what>: expected one of a, b;
// got 'text'" otherwise.
template <class E>
E parse_enum(const std::string& text, const std::string& what) {
  E e{};
  if (!enum_names(E{}).find(text, &e))
    fail(what, ": expected one of ", enum_names(E{}).list(), "; got '", text, "'");
  return e;
}

class OptionsVisitor {
 public:
  virtual ~OptionsVisitor() = default;
  virtual void field(const char* key, bool& value) = 0;
  virtual void field(const char* key, int& value) = 0;
  virtual void field(const char* key, int64_t& value) = 0;
  virtual void field(const char* key, uint64_t& value) = 0;
  virtual void field(const char* key, float& value) = 0;
  virtual void field(const char* key, double& value) = 0;
  virtual void field(const char* key, std::string& value) = 0;
  virtual void field(const char* key, std::vector<int>& value) = 0;
  virtual void field(const char* key, std::vector<double>& value) = 0;
  virtual void field(const char* key, std::vector<std::string>& value) = 0;

  // Enum option: any enum with MSHAPE_ENUM_NAMES (above).
  template <class E, class = std::enable_if_t<std::is_enum_v<E>>,
            class = decltype(enum_names(std::declval<E>()))>
  void field(const char* key, E& value) {
    int64_t v = static_cast<int64_t>(value);
    choice(key, v, enum_names(E{}).choices());
    value = static_cast<E>(v);
  }

  // Nested options struct: anything with visit(OptionsVisitor&) and check().
  template <class S, class = decltype(std::declval<S&>().visit(std::declval<OptionsVisitor&>()))>
  void field(const char* key, S& sub) {
    if (enter(key)) {
      sub.visit(*this);
      leave(key);
      if (validates()) validate(key, [&sub] { sub.check(); });
    }
  }

 protected:
  // An enum field: `value` is one of `choices` (by value); a reader sets it
  // only to one of them.
  virtual void choice(const char* key, int64_t& value, const std::vector<EnumChoice>& choices) = 0;
  // Called around a nested struct; return false from enter() to skip it.
  virtual bool enter(const char* key) = 0;
  virtual void leave(const char* key) = 0;
  // Whether nested check() calls should run (true for the config reader).
  virtual bool validates() const { return false; }
  // Runs a nested struct's check(); visitors override it to add the key path
  // to the error message.
  virtual void validate(const char* key, const std::function<void()>& check) { check(); }
};

}  // namespace mshape

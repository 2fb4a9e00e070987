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

#include <cstdint>
#include <functional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

namespace mshape {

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

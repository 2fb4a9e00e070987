#pragma once
// YAML configs bound into options structs (core/options.h). This header is
// yaml-free; the parser lives in config.cpp.
//
//   struct AppConfig {
//     mshape::RuntimeOptions runtime;
//     TrainOptions train;
//     void visit(mshape::OptionsVisitor& v) { v.field("runtime", runtime); v.field("train", train);
//     } void check() const {}
//   };
//   AppConfig cfg;
//   mshape::io::load_config(cfg, "configs/cpu.yaml", {"train.optim.lr=1e-4"});
//   mshape::io::write_resolved_config(out_dir, cfg);   // out_dir/config.yaml
//
// Files: a map whose keys are the root struct's field names. A top-level key
// `base: other.yaml` (or a list of files) names files loaded first, paths
// relative to the including file; maps are merged deeply, the including file
// wins (later bases win over earlier ones), other values are replaced whole.
// Cycles are rejected. Overrides "a.b=c" are applied on top; the value is
// parsed as YAML ("[1, 2]" is a list, "" an empty string).
//
// Binding fills every field present and keeps in-class defaults for the rest.
// Errors (mshape::Error, one line, naming the file or "--set" the value came
// from and the full key path, once):
//   configs/cpu.yaml: train.optim.lrr: unknown key (did you mean 'lr'?)
//   configs/cpu.yaml: train.batch_size: expected an integer, got 'abc'
//   --set model.head.rotation: expected one of axis_angle, 6d; got 'foo'
//   configs/cpu.yaml: train.optim.lr must be > 0, got -1     (from check())
// After binding, check() of every nested struct (then of the root) runs; a
// check() message that starts with a field name (core/options.h) gets the
// struct's key path in front of that name and names the source of that
// field's value, the config's name where the field kept its default.
// Scalar types: bool (true/false, yes/no, on/off), integers (range-checked),
// float/double (also .inf, -.inf, .nan), strings (any scalar), enums (one of
// their names, core/options.h); lists of those as YAML sequences. null is
// accepted only for a group (as an empty map).

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/options.h"

namespace mshape::io {

class Config {
 public:
  // No file: binding leaves every default (overrides may still be added).
  Config();
  // Loads `path` and its base files.
  static Config load(const std::string& path);
  // Parses YAML text; `name` labels errors, base paths are relative to `base_dir`.
  static Config parse(const std::string& yaml, const std::string& name = "<config>",
                      const std::string& base_dir = ".");

  // Applies "a.b=c" overrides in order.
  void set(const std::string& assignment);
  void set(const std::vector<std::string>& assignments);

  // Binds into `root`: fields, unknown-key check, nested checks, root check.
  template <class S>
  void bind(S& root) const {
    bind_erased([&root](OptionsVisitor& v) { root.visit(v); }, [&root] { root.check(); });
  }

  // Name used in messages: the file loaded (or parse()'s name).
  const std::string& name() const;
  // The merged YAML tree before binding (for debugging and tests).
  std::string merged_yaml() const;

  void bind_erased(const std::function<void(OptionsVisitor&)>& visit,
                   const std::function<void()>& check) const;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

// Config::load(path) (or no file if path is empty), then overrides, then bind.
template <class S>
void load_config(S& root, const std::string& path, const std::vector<std::string>& overrides = {}) {
  Config c = path.empty() ? Config() : Config::load(path);
  c.set(overrides);
  c.bind(root);
}

// Every field of the struct (defaults included) as YAML (yaml-cpp's emitter),
// in visit order: nested structs as maps, lists in flow style, strings and
// enum names double-quoted, floats in shortest round-trip form; no comments.
// Reading it back reproduces the struct exactly.
std::string resolved_yaml_erased(const std::function<void(OptionsVisitor&)>& visit);
template <class S>
std::string resolved_yaml(S& root) {
  return resolved_yaml_erased([&root](OptionsVisitor& v) { root.visit(v); });
}

// Stable 64-bit FNV-1a hash of resolved_yaml() as 16 hex digits: equal for
// equal field values on every machine and run; any field change changes it.
std::string config_hash_of_yaml(const std::string& resolved);
template <class S>
std::string config_hash(S& root) {
  return config_hash_of_yaml(resolved_yaml(root));
}

// Writes resolved_yaml(root) with comments (a header holding its hash; each
// enum field's allowed names, "# one of: axis_angle, 6d") to out_dir/filename
// atomically (folders created); returns the path written.
std::string write_resolved_config_erased(const std::string& out_dir,
                                         const std::function<void(OptionsVisitor&)>& visit,
                                         const std::string& filename);
template <class S>
std::string write_resolved_config(const std::string& out_dir, S& root,
                                  const std::string& filename = "config.yaml") {
  return write_resolved_config_erased(
      out_dir, [&root](OptionsVisitor& v) { root.visit(v); }, filename);
}

}  // namespace mshape::io

#include "io/config.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <map>
#include <utility>

#include <spdlog/spdlog.h>
#include <yaml-cpp/yaml.h>

#include "core/error.h"
#include "core/fs.h"

namespace fs = std::filesystem;

namespace mshape::io {

namespace {

// ---------------------------------------------------------------------------
// Config tree. yaml-cpp nodes have reference semantics that make deep merges
// error-prone, so files are converted once into this plain tree, which also
// remembers which file (or "--set") each value came from for error messages.

struct Value {
  enum class Kind { kNull, kScalar, kList, kMap };
  Kind kind = Kind::kNull;
  std::string scalar;
  bool quoted = false;  // scalar written in quotes in the YAML source
  std::vector<Value> list;
  std::vector<std::pair<std::string, Value>> map;  // in document order
  std::string origin;

  Value* find(const std::string& key) {
    for (auto& kv : map)
      if (kv.first == key) return &kv.second;
    return nullptr;
  }
  const Value* find(const std::string& key) const { return const_cast<Value*>(this)->find(key); }
  void erase(const std::string& key) {
    map.erase(
        std::remove_if(map.begin(), map.end(), [&](const auto& kv) { return kv.first == key; }),
        map.end());
  }
};

Value empty_map(const std::string& origin) {
  Value v;
  v.kind = Value::Kind::kMap;
  v.origin = origin;
  return v;
}

std::string join(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}

// Where a value came from, as messages start: "configs/x.yaml: a.b" for a
// file, "--set a.b" for an override (what the user typed), the origin alone
// for the root.
std::string at(const std::string& origin, const std::string& path) {
  if (path.empty()) return origin;
  return origin == "--set" ? "--set " + path : origin + ": " + path;
}

Value from_yaml(const YAML::Node& n, const std::string& origin, const std::string& path) {
  Value v;
  v.origin = origin;
  switch (n.Type()) {
    case YAML::NodeType::Undefined:
    case YAML::NodeType::Null:
      break;
    case YAML::NodeType::Scalar:
      v.kind = Value::Kind::kScalar;
      v.scalar = n.Scalar();
      v.quoted = n.Tag() == "!";
      break;
    case YAML::NodeType::Sequence:
      v.kind = Value::Kind::kList;
      for (size_t i = 0; i < n.size(); ++i)
        v.list.push_back(from_yaml(n[i], origin, str_cat(path, "[", i, "]")));
      break;
    case YAML::NodeType::Map:
      v.kind = Value::Kind::kMap;
      for (const auto& kv : n) {
        MSHAPE_CHECK(kv.first.IsScalar(), origin, ": a key under '", path, "' is not a string");
        std::string key = kv.first.Scalar();
        std::string p = join(path, key);
        MSHAPE_CHECK(v.find(key) == nullptr, origin, ": duplicate key '", p, "'");
        v.map.emplace_back(key, from_yaml(kv.second, origin, p));
      }
      break;
  }
  return v;
}

// Deep merge of map `src` into map `dst`: maps merge recursively, anything
// else in src replaces dst's value.
void merge_into(Value& dst, Value src) {
  for (auto& kv : src.map) {
    Value* d = dst.find(kv.first);
    if (d != nullptr && d->kind == Value::Kind::kMap && kv.second.kind == Value::Kind::kMap)
      merge_into(*d, std::move(kv.second));
    else if (d != nullptr)
      *d = std::move(kv.second);
    else
      dst.map.emplace_back(kv.first, std::move(kv.second));
  }
}

Value parse_document(const std::string& text, const std::string& name) {
  YAML::Node doc;
  try {
    doc = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    fail(name, ":", e.mark.line + 1, ":", e.mark.column + 1, ": invalid YAML: ", e.msg);
  }
  Value v = from_yaml(doc, name, "");
  if (v.kind == Value::Kind::kNull) return empty_map(name);
  MSHAPE_CHECK(v.kind == Value::Kind::kMap, name, ": expected a map of options at the top level");
  return v;
}

struct LoadStack {
  std::vector<std::string> canonical, display;
};

Value load_tree(Value doc, const std::string& name, const fs::path& base_dir, LoadStack& stack);

Value load_file(const fs::path& path, LoadStack& stack) {
  std::string display = path.lexically_normal().string();
  std::error_code ec;
  fs::path canon = fs::weakly_canonical(path, ec);
  std::string key = ec ? display : canon.string();
  auto it = std::find(stack.canonical.begin(), stack.canonical.end(), key);
  if (it != stack.canonical.end()) {
    std::string chain;
    for (size_t i = static_cast<size_t>(it - stack.canonical.begin()); i < stack.display.size();
         ++i)
      chain += stack.display[i] + " -> ";
    fail(stack.display.back(), ": base cycle: ", chain, display);
  }
  std::string text = read_text_file(display);
  stack.canonical.push_back(key);
  stack.display.push_back(display);
  Value v = load_tree(parse_document(text, display), display, path.parent_path(), stack);
  stack.canonical.pop_back();
  stack.display.pop_back();
  return v;
}

// Resolves the document's `base:` files (loaded first, merged in order),
// then merges the document itself on top.
Value load_tree(Value doc, const std::string& name, const fs::path& base_dir, LoadStack& stack) {
  Value result = empty_map(name);
  if (const Value* base = doc.find("base")) {
    std::vector<std::string> files;
    if (base->kind == Value::Kind::kScalar) {
      files.push_back(base->scalar);
    } else if (base->kind == Value::Kind::kList) {
      for (const Value& b : base->list) {
        MSHAPE_CHECK(b.kind == Value::Kind::kScalar, at(name, "base"),
                     ": expected a file name or a list of file names");
        files.push_back(b.scalar);
      }
    } else {
      fail(at(name, "base"), ": expected a file name or a list of file names");
    }
    for (const std::string& f : files) {
      MSHAPE_CHECK(!f.empty(), at(name, "base"), ": empty file name");
      fs::path p = fs::path(f).is_absolute() ? fs::path(f) : base_dir / f;
      try {
        merge_into(result, load_file(p, stack));
      } catch (const Error& e) {
        std::string msg = e.what();
        // read errors name only the missing file; say who asked for it
        if (msg.find("cannot open") != std::string::npos && msg.find(name + ": ") != 0)
          fail(name, ": base: ", msg);
        throw;
      }
    }
    doc.erase("base");
  }
  merge_into(result, std::move(doc));
  return result;
}

// ---------------------------------------------------------------------------
// Scalar conversion.

std::string describe(const Value& v) {
  switch (v.kind) {
    case Value::Kind::kNull:
      return "null";
    case Value::Kind::kList:
      return "a list";
    case Value::Kind::kMap:
      return "a map";
    case Value::Kind::kScalar:
      break;
  }
  std::string s = v.scalar.size() > 60 ? v.scalar.substr(0, 57) + "..." : v.scalar;
  return "'" + s + "'";
}

bool parse_int(const Value& v, int64_t* out) {
  if (v.kind != Value::Kind::kScalar || v.scalar.empty()) return false;
  const std::string& s = v.scalar;
  size_t start = (s[0] == '+' || s[0] == '-') ? 1 : 0;
  if (start == s.size() || s.find_first_not_of("0123456789", start) != std::string::npos)
    return false;
  errno = 0;
  long long x = std::strtoll(s.c_str(), nullptr, 10);
  if (errno == ERANGE) return false;
  *out = x;
  return true;
}

bool parse_uint(const Value& v, uint64_t* out) {
  if (v.kind != Value::Kind::kScalar || v.scalar.empty()) return false;
  const std::string& s = v.scalar;
  size_t start = s[0] == '+' ? 1 : 0;
  if (start == s.size() || s.find_first_not_of("0123456789", start) != std::string::npos)
    return false;
  errno = 0;
  unsigned long long x = std::strtoull(s.c_str() + start, nullptr, 10);
  if (errno == ERANGE) return false;
  *out = x;
  return true;
}

bool parse_double(const Value& v, double* out) {
  if (v.kind != Value::Kind::kScalar || v.scalar.empty()) return false;
  const std::string& s = v.scalar;
  static const std::map<std::string, double> special = {
      {".inf", INFINITY},   {".Inf", INFINITY},  {".INF", INFINITY},   {"+.inf", INFINITY},
      {"+.Inf", INFINITY},  {"+.INF", INFINITY}, {"-.inf", -INFINITY}, {"-.Inf", -INFINITY},
      {"-.INF", -INFINITY}, {".nan", NAN},       {".NaN", NAN},        {".NAN", NAN}};
  auto it = special.find(s);
  if (it != special.end()) {
    *out = it->second;
    return true;
  }
  // Plain decimal / exponent notation only (strtod would also take hex,
  // "infinity" and leading blanks).
  if (s.find_first_not_of("0123456789+-.eE") != std::string::npos) return false;
  errno = 0;
  char* end = nullptr;
  double x = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || errno == ERANGE) return false;
  *out = x;
  return true;
}

bool parse_bool(const Value& v, bool* out) {
  if (v.kind != Value::Kind::kScalar) return false;
  static const std::map<std::string, bool> words = {
      {"true", true},   {"True", true},   {"TRUE", true}, {"yes", true}, {"Yes", true},
      {"YES", true},    {"on", true},     {"On", true},   {"ON", true},  {"false", false},
      {"False", false}, {"FALSE", false}, {"no", false},  {"No", false}, {"NO", false},
      {"off", false},   {"Off", false},   {"OFF", false}};
  auto it = words.find(v.scalar);
  if (it == words.end()) return false;
  *out = it->second;
  return true;
}

// ---------------------------------------------------------------------------
// The reader: fills fields from the tree and records which keys exist.

class Reader final : public OptionsVisitor {
 public:
  Reader(const Value& root, std::string name) : name_(std::move(name)) {
    frames_.push_back({&root, ""});
  }

  void field(const char* key, bool& value) override {
    scalar(key, value, "true or false", [](const Value& v, bool* o) { return parse_bool(v, o); });
  }
  void field(const char* key, int& value) override { integer(key, value); }
  void field(const char* key, int64_t& value) override { integer(key, value); }
  void field(const char* key, uint64_t& value) override {
    scalar(key, value, "a non-negative integer",
           [](const Value& v, uint64_t* o) { return parse_uint(v, o); });
  }
  void field(const char* key, float& value) override {
    scalar(key, value, "a number (float)", [](const Value& v, float* o) {
      double d;
      if (!parse_double(v, &d)) return false;
      if (std::isfinite(d) && std::fabs(d) > std::numeric_limits<float>::max()) return false;
      *o = static_cast<float>(d);
      return true;
    });
  }
  void field(const char* key, double& value) override {
    scalar(key, value, "a number", [](const Value& v, double* o) { return parse_double(v, o); });
  }
  void field(const char* key, std::string& value) override {
    scalar(key, value, "a string", [](const Value& v, std::string* o) {
      if (v.kind != Value::Kind::kScalar) return false;
      *o = v.scalar;
      return true;
    });
  }
  void field(const char* key, std::vector<int>& value) override {
    list(key, value, "an integer", [](const Value& v, int* o) {
      int64_t x;
      if (!parse_int(v, &x) || x < std::numeric_limits<int>::min() ||
          x > std::numeric_limits<int>::max())
        return false;
      *o = static_cast<int>(x);
      return true;
    });
  }
  void field(const char* key, std::vector<double>& value) override {
    list(key, value, "a number", [](const Value& v, double* o) { return parse_double(v, o); });
  }
  void field(const char* key, std::vector<std::string>& value) override {
    list(key, value, "a string", [](const Value& v, std::string* o) {
      if (v.kind != Value::Kind::kScalar) return false;
      *o = v.scalar;
      return true;
    });
  }

  // parent path -> names of the fields the options structs declare there
  std::map<std::string, std::vector<std::string>> known;

 protected:
  void choice(const char* key, int64_t& value, const std::vector<EnumChoice>& choices) override {
    std::string path;
    const Value* v = lookup(key, &path);
    if (v == nullptr) return;
    if (v->kind == Value::Kind::kScalar)
      for (const EnumChoice& c : choices)
        if (v->scalar == c.name) {
          value = c.value;
          return;
        }
    std::string names;
    for (const EnumChoice& c : choices) names += (names.empty() ? "" : ", ") + std::string(c.name);
    fail(at(v->origin, path), ": expected one of ", names, "; got ", describe(*v));
  }

  bool enter(const char* key) override {
    std::string path;
    const Value* v = lookup(key, &path);
    static const Value kEmpty;
    if (v != nullptr && v->kind != Value::Kind::kMap && v->kind != Value::Kind::kNull)
      fail(at(v->origin, path), ": expected a group of options (a map), got ", describe(*v));
    known[path];  // an entered group is known even if it declares no fields
    frames_.push_back({v != nullptr ? v : &kEmpty, path});
    return true;
  }
  void leave(const char*) override { frames_.pop_back(); }

 private:
  struct Frame {
    const Value* node;
    std::string path;
  };

  const Value* lookup(const char* key, std::string* path) {
    const Frame& f = frames_.back();
    *path = join(f.path, key);
    known[f.path].push_back(key);
    if (f.node->kind != Value::Kind::kMap) return nullptr;
    return f.node->find(key);
  }

  template <class T, class Parse>
  void scalar(const char* key, T& value, const char* what, Parse parse) {
    std::string path;
    const Value* v = lookup(key, &path);
    if (v == nullptr) return;
    T parsed{};
    if (!parse(*v, &parsed))
      fail(at(v->origin, path), ": expected ", what, ", got ", describe(*v));
    value = parsed;
  }

  template <class T>
  void integer(const char* key, T& value) {
    std::string path;
    const Value* v = lookup(key, &path);
    if (v == nullptr) return;
    int64_t x = 0;
    if (!parse_int(*v, &x))
      fail(at(v->origin, path), ": expected an integer, got ", describe(*v));
    if (x < std::numeric_limits<T>::min() || x > std::numeric_limits<T>::max())
      fail(at(v->origin, path), ": expected an integer in [", std::numeric_limits<T>::min(), ", ",
           std::numeric_limits<T>::max(), "], got ", describe(*v));
    value = static_cast<T>(x);
  }

  template <class T, class Parse>
  void list(const char* key, std::vector<T>& value, const char* what, Parse parse) {
    std::string path;
    const Value* v = lookup(key, &path);
    if (v == nullptr) return;
    if (v->kind != Value::Kind::kList)
      fail(at(v->origin, path), ": expected a list, got ", describe(*v));
    std::vector<T> out(v->list.size());
    for (size_t i = 0; i < v->list.size(); ++i)
      if (!parse(v->list[i], &out[i]))
        fail(at(v->origin, str_cat(path, "[", i, "]")), ": expected ", what, ", got ",
             describe(v->list[i]));
    value = std::move(out);
  }

  std::string name_;
  std::vector<Frame> frames_;
};

// Second pass: runs every nested check() (and the root's) and puts the key
// path and the value's source in front of its message. A message that starts
// with one of the struct's field names (core/options.h: "lr must be > 0",
// "proxy.sigma: ...") is about that field: the path is joined onto it and the
// source is where that field's value came from ("--set train.optim.lr must
// be > 0"); any other message gets the struct's path.
class Checker final : public OptionsVisitor {
 public:
  Checker(const Value& root, std::string name) : root_(root), name_(std::move(name)) {
    frames_.push_back({});
  }
  void field(const char* key, bool&) override { note(key); }
  void field(const char* key, int&) override { note(key); }
  void field(const char* key, int64_t&) override { note(key); }
  void field(const char* key, uint64_t&) override { note(key); }
  void field(const char* key, float&) override { note(key); }
  void field(const char* key, double&) override { note(key); }
  void field(const char* key, std::string&) override { note(key); }
  void field(const char* key, std::vector<int>&) override { note(key); }
  void field(const char* key, std::vector<double>&) override { note(key); }
  void field(const char* key, std::vector<std::string>&) override { note(key); }

  // The root struct's check(), after a visit.
  void check_root(const std::function<void()>& check) { run("", frames_.front().keys, check); }

 protected:
  void choice(const char* key, int64_t&, const std::vector<EnumChoice>&) override { note(key); }
  bool enter(const char* key) override {
    note(key);
    frames_.push_back({join(frames_.back().path, key), {}});
    return true;
  }
  void leave(const char*) override {
    left_ = std::move(frames_.back().keys);
    frames_.pop_back();
  }
  bool validates() const override { return true; }
  void validate(const char* key, const std::function<void()>& check) override {
    run(join(frames_.back().path, key), left_, check);
  }

 private:
  struct Frame {
    std::string path;
    std::vector<std::string> keys;  // fields visited so far
  };

  void note(const char* key) { frames_.back().keys.push_back(key); }

  void run(const std::string& path, const std::vector<std::string>& keys,
           const std::function<void()>& check) const {
    try {
      check();
    } catch (const std::exception& e) {
      const std::string msg = e.what();
      std::string token = msg.substr(
          0, msg.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_."));
      while (!token.empty() && token.back() == '.') token.pop_back();
      const std::string first = token.substr(0, token.find('.'));
      if (!first.empty() && std::find(keys.begin(), keys.end(), first) != keys.end()) {
        const std::string full = join(path, token);
        fail(at(origin_of(full), full), msg.substr(token.size()));
      }
      fail(at(origin_of(path), path), ": ", msg);
    }
  }

  // The source of the value at `path`: the file (or --set) it came from, the
  // config's name where it kept its default.
  std::string origin_of(const std::string& path) const {
    const Value* v = &root_;
    for (size_t start = 0; !path.empty();) {
      size_t dot = path.find('.', start);
      v = v->kind == Value::Kind::kMap ? v->find(path.substr(start, dot == std::string::npos
                                                                        ? std::string::npos
                                                                        : dot - start))
                                       : nullptr;
      if (v == nullptr) return name_;
      if (dot == std::string::npos) break;
      start = dot + 1;
    }
    return path.empty() ? name_ : v->origin;
  }

  const Value& root_;
  std::string name_;
  std::vector<Frame> frames_;
  std::vector<std::string> left_;  // fields of the struct just left
};

// Edit distance with adjacent transpositions (optimal string alignment), for
// "did you mean" suggestions: "trian" is one edit from "train".
size_t edit_distance(const std::string& a, const std::string& b) {
  const size_t n = a.size(), m = b.size();
  std::vector<std::vector<size_t>> d(n + 1, std::vector<size_t>(m + 1));
  for (size_t i = 0; i <= n; ++i) d[i][0] = i;
  for (size_t j = 0; j <= m; ++j) d[0][j] = j;
  for (size_t i = 1; i <= n; ++i)
    for (size_t j = 1; j <= m; ++j) {
      d[i][j] = std::min(
          {d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + (a[i - 1] != b[j - 1] ? 1 : 0)});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  return d[n][m];
}

std::string suggestion(const std::string& key, const std::vector<std::string>& candidates) {
  std::string best;
  size_t best_d = std::numeric_limits<size_t>::max();
  for (const std::string& c : candidates) {
    size_t d = edit_distance(key, c);
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  size_t limit = std::max<size_t>(1, std::max(key.size(), best.size()) / 3);
  if (best.empty() || best_d > limit || best_d >= key.size()) return "";
  return " (did you mean '" + best + "'?)";
}

void reject_unknown(const Value& node, const std::string& path,
                    const std::map<std::string, std::vector<std::string>>& known) {
  auto it = known.find(path);
  static const std::vector<std::string> kNone;
  const std::vector<std::string>& names = it != known.end() ? it->second : kNone;
  for (const auto& kv : node.map) {
    std::string p = join(path, kv.first);
    if (std::find(names.begin(), names.end(), kv.first) == names.end())
      fail(at(kv.second.origin, p), ": unknown key", suggestion(kv.first, names));
    if (kv.second.kind == Value::Kind::kMap && known.count(p)) reject_unknown(kv.second, p, known);
  }
}

// ---------------------------------------------------------------------------
// Writer: every field through yaml-cpp's emitter, in a fixed format (the
// hash is of this text): block maps indented by 2, "{}" for a group without
// fields, lists in flow style, strings and enum names double-quoted, floats
// in the shortest form that reads back to the same value.

template <class F>
std::string format_float(F x) {
  if (std::isnan(x)) return ".nan";
  if (std::isinf(x)) return x > 0 ? ".inf" : "-.inf";
  char buf[64];
  auto res = std::to_chars(buf, buf + sizeof(buf), x);  // shortest round-trip form
  std::string s(buf, res.ptr);
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";  // keep it a float in YAML
  return s;
}

// A scalar as the emitter should write it: plain (numbers, booleans, enum
// names are written quoted) or double-quoted.
struct Scalar {
  std::string text;
  bool quoted;
};
YAML::Emitter& operator<<(YAML::Emitter& out, const Scalar& s) {
  if (s.quoted) out << YAML::DoubleQuoted;
  return out << s.text;
}
Scalar plain(std::string s) { return {std::move(s), false}; }
Scalar quoted(std::string s) { return {std::move(s), true}; }

class Writer final : public OptionsVisitor {
 public:
  // annotate: comments for the reader of the file (an enum's allowed names).
  explicit Writer(bool annotate) : annotate_(annotate) {
    out_.SetIndent(2);
    out_ << YAML::BeginMap;
  }
  void field(const char* key, bool& v) override { scalar(key, plain(v ? "true" : "false")); }
  void field(const char* key, int& v) override { scalar(key, plain(std::to_string(v))); }
  void field(const char* key, int64_t& v) override { scalar(key, plain(std::to_string(v))); }
  void field(const char* key, uint64_t& v) override { scalar(key, plain(std::to_string(v))); }
  void field(const char* key, float& v) override { scalar(key, plain(format_float(v))); }
  void field(const char* key, double& v) override { scalar(key, plain(format_float(v))); }
  void field(const char* key, std::string& v) override { scalar(key, quoted(v)); }
  void field(const char* key, std::vector<int>& v) override {
    seq(key, v, [](int x) { return plain(std::to_string(x)); });
  }
  void field(const char* key, std::vector<double>& v) override {
    seq(key, v, [](double x) { return plain(format_float(x)); });
  }
  void field(const char* key, std::vector<std::string>& v) override {
    seq(key, v, [](const std::string& x) { return quoted(x); });
  }

  std::string text() {
    if (empty_) return "";
    out_ << YAML::EndMap;
    MSHAPE_CHECK(out_.good(), "resolved config: YAML emitter: ", out_.GetLastError());
    return std::string(out_.c_str()) + "\n";
  }

 protected:
  void choice(const char* key, int64_t& value, const std::vector<EnumChoice>& choices) override {
    std::string name = "?", names;
    for (const EnumChoice& c : choices) {
      if (c.value == value) name = c.name;
      names += (names.empty() ? "" : ", ") + std::string(c.name);
    }
    scalar(key, quoted(name));
    if (annotate_) out_ << YAML::Comment("one of: " + names);
  }
  // A group is opened when its first field is written, so that one without
  // fields can be written "key: {}".
  bool enter(const char* key) override {
    pending_.push_back(key);
    return true;
  }
  void leave(const char*) override {
    if (pending_.empty()) {
      out_ << YAML::EndMap;
    } else {
      open_pending(pending_.size() - 1);
      out_ << YAML::Key << pending_.back() << YAML::Value << YAML::Flow << YAML::BeginMap
           << YAML::EndMap;
      pending_.pop_back();
    }
  }

 private:
  void open_pending(size_t n) {
    for (size_t i = 0; i < n; ++i) out_ << YAML::Key << pending_[i] << YAML::Value << YAML::BeginMap;
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<std::ptrdiff_t>(n));
    empty_ = false;
  }
  void key(const char* k) {
    open_pending(pending_.size());
    out_ << YAML::Key << k << YAML::Value;
  }
  void scalar(const char* k, const Scalar& s) {
    key(k);
    out_ << s;
  }
  template <class T, class F>
  void seq(const char* k, const std::vector<T>& v, F f) {
    key(k);
    out_ << YAML::Flow << YAML::BeginSeq;
    for (const T& x : v) out_ << f(x);
    out_ << YAML::EndSeq;
  }

  bool annotate_;
  bool empty_ = true;
  std::vector<std::string> pending_;  // groups entered, not yet written
  YAML::Emitter out_;
};

// The merged tree (Config::merged_yaml) in the same layout.
void emit(YAML::Emitter& out, const Value& v) {
  switch (v.kind) {
    case Value::Kind::kNull:
      out << YAML::Null;
      break;
    case Value::Kind::kScalar:
      out << Scalar{v.scalar, v.quoted};
      break;
    case Value::Kind::kList:
      out << YAML::Flow << YAML::BeginSeq;
      for (const Value& x : v.list) emit(out, x);
      out << YAML::EndSeq;
      break;
    case Value::Kind::kMap:
      if (v.map.empty()) out << YAML::Flow;
      out << YAML::BeginMap;
      for (const auto& kv : v.map) {
        out << YAML::Key << kv.first << YAML::Value;
        emit(out, kv.second);
      }
      out << YAML::EndMap;
      break;
  }
}

}  // namespace

// ---------------------------------------------------------------------------

struct Config::Impl {
  std::string name = "<defaults>";
  Value root = empty_map("<defaults>");
};

Config::Config() : impl_(std::make_shared<Impl>()) {}

Config Config::load(const std::string& path) {
  Config c;
  LoadStack stack;
  c.impl_->name = fs::path(path).lexically_normal().string();
  c.impl_->root = load_file(path, stack);
  return c;
}

Config Config::parse(const std::string& yaml, const std::string& name,
                     const std::string& base_dir) {
  Config c;
  LoadStack stack;
  stack.canonical.push_back("<text>:" + name);
  stack.display.push_back(name);
  c.impl_->name = name;
  c.impl_->root = load_tree(parse_document(yaml, name), name, base_dir, stack);
  return c;
}

void Config::set(const std::string& assignment) {
  size_t eq = assignment.find('=');
  MSHAPE_CHECK(eq != std::string::npos && eq > 0, "--set '", assignment, "': expected key=value");
  std::string key = assignment.substr(0, eq), text = assignment.substr(eq + 1);
  std::vector<std::string> parts;
  for (size_t start = 0;;) {
    size_t dot = key.find('.', start);
    parts.push_back(key.substr(start, dot == std::string::npos ? std::string::npos : dot - start));
    MSHAPE_CHECK(!parts.back().empty(), "--set '", assignment, "': empty key component");
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  const std::string origin = "--set";
  Value value;
  if (text.empty()) {  // "--set name=" means the empty string
    value.kind = Value::Kind::kScalar;
    value.quoted = true;
    value.origin = origin;
  } else {
    YAML::Node node;
    try {
      node = YAML::Load(text);
    } catch (const YAML::Exception& e) {
      fail("--set '", assignment, "': invalid YAML value: ", e.msg);
    }
    value = from_yaml(node, origin, key);
  }
  Value* cur = &impl_->root;
  std::string path;
  for (size_t i = 0; i + 1 < parts.size(); ++i) {
    path = join(path, parts[i]);
    Value* next = cur->find(parts[i]);
    if (next == nullptr) {
      cur->map.emplace_back(parts[i], empty_map(origin));
      next = &cur->map.back().second;
    } else if (next->kind == Value::Kind::kNull) {
      *next = empty_map(origin);
    } else if (next->kind != Value::Kind::kMap) {
      fail("--set '", assignment, "': key '", path, "' is ", describe(*next),
           ", not a group of options");
    }
    cur = next;
  }
  Value* last = cur->find(parts.back());
  if (last != nullptr && last->kind == Value::Kind::kMap && value.kind == Value::Kind::kMap)
    merge_into(*last, std::move(value));
  else if (last != nullptr)
    *last = std::move(value);
  else
    cur->map.emplace_back(parts.back(), std::move(value));
}

void Config::set(const std::vector<std::string>& assignments) {
  for (const std::string& a : assignments) set(a);
}

const std::string& Config::name() const { return impl_->name; }

std::string Config::merged_yaml() const {
  if (impl_->root.map.empty()) return "";
  YAML::Emitter out;
  out.SetIndent(2);
  emit(out, impl_->root);
  return std::string(out.c_str()) + "\n";
}

void Config::bind_erased(const std::function<void(OptionsVisitor&)>& visit,
                         const std::function<void()>& check) const {
  // Pass 1: values (type errors), then keys nobody declared. Checks run in a
  // second pass so a misspelt key is reported as such, not as the failed
  // check of the default it left in place.
  Reader reader(impl_->root, impl_->name);
  visit(reader);
  reject_unknown(impl_->root, "", reader.known);
  Checker checker(impl_->root, impl_->name);
  visit(checker);
  checker.check_root(check);
}

namespace {
std::string emit_resolved(const std::function<void(OptionsVisitor&)>& visit, bool annotate) {
  Writer w(annotate);
  visit(w);
  return w.text();
}
}  // namespace

std::string resolved_yaml_erased(const std::function<void(OptionsVisitor&)>& visit) {
  return emit_resolved(visit, false);
}

std::string config_hash_of_yaml(const std::string& resolved) {
  uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a 64
  for (unsigned char c : resolved) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::string write_resolved_config_erased(const std::string& out_dir,
                                         const std::function<void(OptionsVisitor&)>& visit,
                                         const std::string& filename) {
  std::string hash = config_hash_of_yaml(resolved_yaml_erased(visit));
  std::string path = (fs::path(out_dir) / filename).string();
  write_file_atomic(path, "# Resolved configuration: every field, defaults included.\n# hash: " +
                              hash + "\n" + emit_resolved(visit, true));
  spdlog::info("config: wrote {} (hash {})", path, hash);
  return path;
}

}  // namespace mshape::io

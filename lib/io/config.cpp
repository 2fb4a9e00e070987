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
        MSHAPE_CHECK(b.kind == Value::Kind::kScalar, name,
                     ": key 'base': expected a file name or a list of file names");
        files.push_back(b.scalar);
      }
    } else {
      fail(name, ": key 'base': expected a file name or a list of file names");
    }
    for (const std::string& f : files) {
      MSHAPE_CHECK(!f.empty(), name, ": key 'base': empty file name");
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
  bool enter(const char* key) override {
    std::string path;
    const Value* v = lookup(key, &path);
    static const Value kEmpty;
    if (v != nullptr && v->kind != Value::Kind::kMap && v->kind != Value::Kind::kNull)
      fail(v->origin, ": key '", path, "': expected a group of options (a map), got ",
           describe(*v));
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
      fail(v->origin, ": key '", path, "': expected ", what, ", got ", describe(*v));
    value = parsed;
  }

  template <class T>
  void integer(const char* key, T& value) {
    std::string path;
    const Value* v = lookup(key, &path);
    if (v == nullptr) return;
    int64_t x = 0;
    if (!parse_int(*v, &x))
      fail(v->origin, ": key '", path, "': expected an integer, got ", describe(*v));
    if (x < std::numeric_limits<T>::min() || x > std::numeric_limits<T>::max())
      fail(v->origin, ": key '", path, "': expected an integer in [", std::numeric_limits<T>::min(),
           ", ", std::numeric_limits<T>::max(), "], got ", describe(*v));
    value = static_cast<T>(x);
  }

  template <class T, class Parse>
  void list(const char* key, std::vector<T>& value, const char* what, Parse parse) {
    std::string path;
    const Value* v = lookup(key, &path);
    if (v == nullptr) return;
    if (v->kind != Value::Kind::kList)
      fail(v->origin, ": key '", path, "': expected a list, got ", describe(*v));
    std::vector<T> out(v->list.size());
    for (size_t i = 0; i < v->list.size(); ++i)
      if (!parse(v->list[i], &out[i]))
        fail(v->origin, ": key '", path, "[", i, "]': expected ", what, ", got ",
             describe(v->list[i]));
    value = std::move(out);
  }

  std::string name_;
  std::vector<Frame> frames_;
};

// Second pass: runs every nested check() with its key path in the message.
class Checker final : public OptionsVisitor {
 public:
  explicit Checker(std::string name) : name_(std::move(name)) {}
  void field(const char*, bool&) override {}
  void field(const char*, int&) override {}
  void field(const char*, int64_t&) override {}
  void field(const char*, uint64_t&) override {}
  void field(const char*, float&) override {}
  void field(const char*, double&) override {}
  void field(const char*, std::string&) override {}
  void field(const char*, std::vector<int>&) override {}
  void field(const char*, std::vector<double>&) override {}
  void field(const char*, std::vector<std::string>&) override {}

 protected:
  bool enter(const char* key) override {
    path_.push_back(key);
    return true;
  }
  void leave(const char*) override { path_.pop_back(); }
  bool validates() const override { return true; }
  void validate(const char* key, const std::function<void()>& check) override {
    try {
      check();
    } catch (const std::exception& e) {
      std::string path;
      for (const std::string& p : path_) path = join(path, p);
      fail(name_, ": key '", join(path, key), "': ", e.what());
    }
  }

 private:
  std::string name_;
  std::vector<std::string> path_;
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
      fail(kv.second.origin, ": unknown key '", p, "'", suggestion(kv.first, names));
    if (kv.second.kind == Value::Kind::kMap && known.count(p)) reject_unknown(kv.second, p, known);
  }
}

// ---------------------------------------------------------------------------
// Writer: every field as YAML text, in a fixed format (the hash depends on it).

std::string quote(const std::string& s) {
  std::string out = "\"";
  for (unsigned char c : s) {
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
      case '\t':
        out += "\\t";
        break;
      case '\r':
        out += "\\r";
        break;
      default:
        if (c < 0x20 || c == 0x7f) {
          char buf[8];
          std::snprintf(buf, sizeof(buf), "\\x%02x", c);
          out += buf;
        } else {
          out += static_cast<char>(c);
        }
    }
  }
  return out + "\"";
}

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

class Writer final : public OptionsVisitor {
 public:
  void field(const char* key, bool& v) override { line(key, v ? "true" : "false"); }
  void field(const char* key, int& v) override { line(key, std::to_string(v)); }
  void field(const char* key, int64_t& v) override { line(key, std::to_string(v)); }
  void field(const char* key, uint64_t& v) override { line(key, std::to_string(v)); }
  void field(const char* key, float& v) override { line(key, format_float(v)); }
  void field(const char* key, double& v) override { line(key, format_float(v)); }
  void field(const char* key, std::string& v) override { line(key, quote(v)); }
  void field(const char* key, std::vector<int>& v) override {
    seq(key, v, [](int x) { return std::to_string(x); });
  }
  void field(const char* key, std::vector<double>& v) override {
    seq(key, v, [](double x) { return format_float(x); });
  }
  void field(const char* key, std::vector<std::string>& v) override {
    seq(key, v, [](const std::string& x) { return quote(x); });
  }
  std::string text;

 protected:
  bool enter(const char* key) override {
    text += indent() + key + ":\n";
    starts_.push_back(text.size());
    ++depth_;
    return true;
  }
  void leave(const char*) override {
    --depth_;
    if (text.size() == starts_.back()) {  // group without fields
      text.pop_back();
      text += " {}\n";
    }
    starts_.pop_back();
  }

 private:
  std::string indent() const { return std::string(2 * static_cast<size_t>(depth_), ' '); }
  void line(const char* key, const std::string& value) {
    text += indent() + key + ": " + value + "\n";
  }
  template <class T, class F>
  void seq(const char* key, const std::vector<T>& v, F f) {
    std::string s = "[";
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + f(v[i]);
    line(key, s + "]");
  }
  int depth_ = 0;
  std::vector<size_t> starts_;
};

void dump(const Value& v, int depth, std::string& out);

std::string dump_inline(const Value& v) {
  switch (v.kind) {
    case Value::Kind::kNull:
      return "null";
    case Value::Kind::kScalar:
      return v.quoted ? quote(v.scalar) : v.scalar;
    case Value::Kind::kList: {
      std::string s = "[";
      for (size_t i = 0; i < v.list.size(); ++i) s += (i ? ", " : "") + dump_inline(v.list[i]);
      return s + "]";
    }
    case Value::Kind::kMap: {
      std::string s = "{";
      for (size_t i = 0; i < v.map.size(); ++i)
        s += (i ? ", " : "") + v.map[i].first + ": " + dump_inline(v.map[i].second);
      return s + "}";
    }
  }
  return "";
}

void dump(const Value& v, int depth, std::string& out) {
  for (const auto& kv : v.map) {
    out += std::string(2 * static_cast<size_t>(depth), ' ') + kv.first + ":";
    if (kv.second.kind == Value::Kind::kMap && !kv.second.map.empty()) {
      out += "\n";
      dump(kv.second, depth + 1, out);
    } else {
      out += " " + dump_inline(kv.second) + "\n";
    }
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
  std::string out;
  dump(impl_->root, 0, out);
  return out;
}

void Config::bind_erased(const std::function<void(OptionsVisitor&)>& visit,
                         const std::function<void()>& check) const {
  // Pass 1: values (type errors), then keys nobody declared. Checks run in a
  // second pass so a misspelt key is reported as such, not as the failed
  // check of the default it left in place.
  Reader reader(impl_->root, impl_->name);
  visit(reader);
  reject_unknown(impl_->root, "", reader.known);
  Checker checker(impl_->name);
  visit(checker);
  try {
    check();
  } catch (const std::exception& e) {
    fail(impl_->name, ": ", e.what());
  }
}

std::string resolved_yaml_erased(const std::function<void(OptionsVisitor&)>& visit) {
  Writer w;
  visit(w);
  return w.text;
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
  std::string yaml = resolved_yaml_erased(visit);
  std::string hash = config_hash_of_yaml(yaml);
  std::string path = (fs::path(out_dir) / filename).string();
  write_file_atomic(path, "# Resolved configuration: every field, defaults included.\n# hash: " +
                              hash + "\n" + yaml);
  spdlog::info("config: wrote {} (hash {})", path, hash);
  return path;
}

}  // namespace mshape::io

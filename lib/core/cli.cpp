#include "core/cli.h"

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <limits>

#include "core/error.h"

namespace mshape {

namespace {

int64_t parse_int(const std::string& name, const std::string& text, int64_t lo, int64_t hi) {
  errno = 0;
  char* end = nullptr;
  long long v = std::strtoll(text.c_str(), &end, 10);
  MSHAPE_CHECK(!text.empty() && end == text.c_str() + text.size() && errno == 0, "option --", name,
               ": expected an integer, got '", text, "'");
  MSHAPE_CHECK(v >= lo && v <= hi, "option --", name, ": ", text, " is out of range");
  return v;
}

double parse_double(const std::string& name, const std::string& text) {
  errno = 0;
  char* end = nullptr;
  double v = std::strtod(text.c_str(), &end);
  MSHAPE_CHECK(!text.empty() && end == text.c_str() + text.size() && errno == 0, "option --", name,
               ": expected a number, got '", text, "'");
  return v;
}

}  // namespace

ArgParser::ArgParser(std::string program, std::string description)
    : program_(std::move(program)), description_(std::move(description)) {}

void ArgParser::add(Opt opt) {
  if (find(opt.name) != nullptr || opt.name == "help")
    fail("ArgParser: option --", opt.name, " declared twice");
  options_.push_back(std::move(opt));
}

const ArgParser::Opt* ArgParser::find(const std::string& name) const {
  for (const Opt& o : options_)
    if (o.name == name) return &o;
  return nullptr;
}

void ArgParser::flag(const std::string& name, bool* out, const std::string& help) {
  Opt o{name, help, "", "", false, false, nullptr};
  o.set = [name, out](const std::string& v) {
    if (v.empty() || v == "true" || v == "1")
      *out = true;
    else if (v == "false" || v == "0")
      *out = false;
    else
      fail("option --", name, ": expected true or false, got '", v, "'");
  };
  add(std::move(o));
}

void ArgParser::option(const std::string& name, std::string* out, const std::string& help,
                       const std::string& metavar) {
  add({name, help, metavar, out->empty() ? "" : "'" + *out + "'", true, false,
       [out](const std::string& v) { *out = v; }});
}

void ArgParser::option(const std::string& name, int* out, const std::string& help,
                       const std::string& metavar) {
  add({name, help, metavar, std::to_string(*out), true, false, [name, out](const std::string& v) {
         *out = static_cast<int>(
             parse_int(name, v, std::numeric_limits<int>::min(), std::numeric_limits<int>::max()));
       }});
}

void ArgParser::option(const std::string& name, int64_t* out, const std::string& help,
                       const std::string& metavar) {
  add({name, help, metavar, std::to_string(*out), true, false, [name, out](const std::string& v) {
         *out = parse_int(name, v, std::numeric_limits<int64_t>::min(),
                          std::numeric_limits<int64_t>::max());
       }});
}

void ArgParser::option(const std::string& name, double* out, const std::string& help,
                       const std::string& metavar) {
  add({name, help, metavar, str_cat(*out), true, false,
       [name, out](const std::string& v) { *out = parse_double(name, v); }});
}

void ArgParser::repeated(const std::string& name, std::vector<std::string>* out,
                         const std::string& help, const std::string& metavar) {
  add({name, help, metavar, "", true, true, [out](const std::string& v) { out->push_back(v); }});
}

void ArgParser::positional(const std::string& name, std::string* out, const std::string& help) {
  if (!positionals_.empty() && positionals_.back().list)
    fail("ArgParser: positional '", name, "' declared after a list");
  positionals_.push_back({name, help, false, 1, out, nullptr});
}

void ArgParser::positional_list(const std::string& name, std::vector<std::string>* out,
                                const std::string& help, int min_count) {
  if (!positionals_.empty() && positionals_.back().list)
    fail("ArgParser: positional '", name, "' declared after a list");
  positionals_.push_back({name, help, true, min_count, nullptr, out});
}

ArgParser::Result ArgParser::try_parse(const std::vector<std::string>& args, std::string* error) {
  std::vector<std::string> pos;
  try {
    bool options_done = false;
    for (size_t i = 0; i < args.size(); ++i) {
      const std::string& a = args[i];
      if (options_done || a.size() < 2 || a[0] != '-') {
        pos.push_back(a);
        continue;
      }
      if (a == "--") {
        options_done = true;
        continue;
      }
      if (a == "-h" || a == "--help") return Result::kHelp;
      if (a[1] != '-') {
        // "-5" and "-.5" are negative numbers, i.e. positionals; other
        // single-dash words are (unsupported) short options.
        if (std::isdigit(static_cast<unsigned char>(a[1])) || a[1] == '.') {
          pos.push_back(a);
          continue;
        }
        fail("unknown option '", a, "'");
      }
      std::string name = a.substr(2), value;
      bool has_value = false;
      size_t eq = name.find('=');
      if (eq != std::string::npos) {
        value = name.substr(eq + 1);
        name = name.substr(0, eq);
        has_value = true;
      }
      const Opt* o = find(name);
      if (o == nullptr) fail("unknown option '--", name, "'");
      if (o->takes_value && !has_value) {
        if (i + 1 >= args.size()) fail("option --", name, " needs a value");
        value = args[++i];
      }
      o->set(value);
    }
    size_t next = 0;
    for (const Pos& p : positionals_) {
      if (p.list) {
        size_t n = pos.size() - next;
        if (static_cast<int>(n) < p.min_count)
          fail("expected at least ", p.min_count, " ", p.name, " argument(s), got ", n);
        p.many->assign(pos.begin() + static_cast<std::ptrdiff_t>(next), pos.end());
        next = pos.size();
      } else {
        if (next >= pos.size()) fail("missing argument ", p.name);
        *p.single = pos[next++];
      }
    }
    if (next < pos.size()) fail("unexpected argument '", pos[next], "'");
  } catch (const Error& e) {
    if (error != nullptr) *error = e.what();
    return Result::kError;
  }
  return Result::kOk;
}

void ArgParser::parse(int argc, const char* const* argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  std::string error;
  switch (try_parse(args, &error)) {
    case Result::kOk:
      return;
    case Result::kHelp:
      std::fputs(help().c_str(), stdout);
      std::exit(0);
    case Result::kError:
      std::fprintf(stderr, "%s: %s\n%s(run '%s --help' for details)\n", program_.c_str(),
                   error.c_str(), usage().c_str(), program_.c_str());
      std::exit(2);
  }
}

std::string ArgParser::usage() const {
  std::string u = "usage: " + program_ + " [options]";
  for (const Pos& p : positionals_) {
    if (!p.list)
      u += " " + p.name;
    else if (p.min_count > 0)
      u += " " + p.name + "...";
    else
      u += " [" + p.name + "...]";
  }
  return u + "\n";
}

std::string ArgParser::help() const {
  std::string h = description_.empty() ? "" : description_ + "\n\n";
  h += usage();
  auto row = [&h](const std::string& left, const std::string& text) {
    std::string l = "  " + left;
    if (l.size() < 28)
      l.append(28 - l.size(), ' ');
    else
      l += "\n" + std::string(28, ' ');
    h += l + text + "\n";
  };
  if (!positionals_.empty()) {
    h += "\narguments:\n";
    for (const Pos& p : positionals_) row(p.name, p.help);
  }
  h += "\noptions:\n";
  for (const Opt& o : options_) {
    std::string left = "--" + o.name + (o.takes_value ? " " + o.metavar : "");
    std::string text = o.help;
    if (o.repeated) text += " (repeatable)";
    if (!o.default_text.empty()) text += " [default: " + o.default_text + "]";
    row(left, text);
  }
  row("-h, --help", "show this help and exit");
  return h;
}

}  // namespace mshape

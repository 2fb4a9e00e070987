#include "core/cli.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>

namespace mshape {

Cli::Cli(const std::string& program, const std::string& description)
    : CLI::App(description, program) {
  // Help shows each option's default (the variable's value when declared).
  option_defaults()->always_capture_default();
  get_formatter()->column_width(28);
}

Cli::Result Cli::try_parse(const std::vector<std::string>& args, std::string* error) {
  // CLI11 consumes a vector from the back.
  std::vector<std::string> reversed(args.rbegin(), args.rend());
  try {
    parse(reversed);
  } catch (const CLI::CallForHelp&) {
    return Result::kHelp;
  } catch (const CLI::CallForAllHelp&) {
    return Result::kHelp;
  } catch (const CLI::ParseError& e) {
    if (error != nullptr) *error = e.what();
    return Result::kError;
  }
  return Result::kOk;
}

void Cli::parse_or_exit(int argc, const char* const* argv) {
  std::string error;
  switch (try_parse(std::vector<std::string>(argv + 1, argv + argc), &error)) {
    case Result::kOk:
      return;
    case Result::kHelp:
      std::fputs(help().c_str(), stdout);
      std::exit(0);
    case Result::kError:
      std::fprintf(stderr, "%s: %s (run '%s --help')\n", get_name().c_str(), error.c_str(),
                   get_name().c_str());
      std::exit(2);
  }
}

std::string Cli::usage() const {
  std::string h = help();
  size_t start = h.find("Usage:");
  if (start == std::string::npos) return h;
  size_t end = h.find('\n', start);
  return h.substr(start, end == std::string::npos ? std::string::npos : end - start + 1);
}

CLI::Option* add_repeated(CLI::App& app, const std::string& name, std::vector<std::string>* out,
                          const std::string& help, const std::string& metavar) {
  // One value per occurrence (a vector option would otherwise swallow the
  // positionals after it); no "=[]" default in the help.
  return app.add_option(name, *out, help + " (repeatable)")
      ->allow_extra_args(false)
      ->type_name(metavar)
      ->default_str("");
}

void add_config_options(CLI::App& app, std::string* config_path, std::vector<std::string>* sets,
                        const std::string& config_help, const std::string& set_example) {
  app.add_option("--config", *config_path, config_help)->type_name("FILE");
  add_repeated(app, "--set", sets, "override a config key, e.g. " + set_example, "KEY=VALUE");
}

}  // namespace mshape

#pragma once
// JSON files on nlohmann::json, with the project's error rules. The value
// type, parser and writer are nlohmann's; these helpers add:
//  - errors as one mshape::Error line naming the file:
//    "<name>: invalid JSON at byte N: <what>", "<path>: cannot read ...";
//  - duplicate object keys are an error (nlohmann would keep the last one
//    silently; a keypoint or model file with a repeated key is a broken file);
//  - nesting deeper than 512 levels is an error (hostile input);
//  - NaN and Inf are an error on write (nlohmann would write null);
//  - files are written atomically (temporary file + rename) with a trailing
//    newline.
// Strings are UTF-8: invalid UTF-8 and lone surrogates in \u escapes are parse
// errors (nlohmann's lexer), and invalid UTF-8 is an error on write.
//
// Reading user files: nlohmann's typed access (j.at("k").get<double>())
// throws nlohmann::json::exception on a missing key or a type mismatch; catch
// it where the file is read and rethrow with json_error(file, e), so the user
// sees "<file>: key 'k' not found" instead of a library message.

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>

namespace mshape::io {

nlohmann::json parse_json_text(const std::string& text, const std::string& name);
nlohmann::json load_json_file(const std::string& path);

// indent < 0: compact one line; otherwise pretty-printed with `indent`
// spaces. Throws mshape::Error (naming the JSON pointer) on NaN/Inf.
std::string dump_json(const nlohmann::json& j, int indent = -1);
void save_json_file(const std::string& path, const nlohmann::json& j, int indent = 2);

// "<file>: <nlohmann's message without its [json.exception...] prefix>".
[[noreturn]] void json_error(const std::string& file, const nlohmann::json::exception& e);

// Strict typed reads for user files, where nlohmann's get<>() converts
// silently (true -> 1, 2.7 -> 2). They throw nlohmann::json::type_error, so
// the json_error() boundary above reports them like any other type error:
// json_number: a number (not a bool); json_int: a number with an integral
// value within int64 (2.0 is fine, 2.5 and 1e300 are not).
// json_array / json_object return `j` if it is one: a range-for over a
// nlohmann number or string visits that one value, and over an object its
// values, where a user file's wrong type must be an error.
double json_number(const nlohmann::json& j);
int64_t json_int(const nlohmann::json& j);
const nlohmann::json& json_array(const nlohmann::json& j);
const nlohmann::json& json_object(const nlohmann::json& j);

}  // namespace mshape::io

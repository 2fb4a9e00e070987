// io/json_file.h: nlohmann::json with our rules (one-line errors naming the
// file with a byte offset, duplicate keys and deep nesting rejected, NaN/Inf
// rejected on write, atomic files).

#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "io/json_file.h"

namespace io = mshape::io;
using nlohmann::json;

namespace {
std::string error_of(const std::string& text) {
  try {
    io::parse_json_text(text, "k.json");
  } catch (const mshape::Error& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST_CASE("json_file parses an OpenPose-style document", "[io][json]") {
  const std::string text = R"({
    "version": 1.3,
    "people": [{"person_id": [-1], "pose_keypoints_2d": [10.5, 20, 0.9, 0, 0, 0]}],
    "name": "caf\u00e9 \ud83d\ude00 \"q\" \\ \/ \n",
    "ok": true, "missing": null, "big": 1e300, "neg": -0.25E-2
  })";
  json j = io::parse_json_text(text, "frame.json");
  CHECK(j.at("version").get<double>() == 1.3);
  CHECK(j.at("people").at(0).at("pose_keypoints_2d").size() == 6);
  CHECK(j.at("people").at(0).at("person_id").at(0).get<int>() == -1);
  CHECK(j.at("name").get<std::string>() == "caf\xc3\xa9 \xf0\x9f\x98\x80 \"q\" \\ / \n");
  CHECK(j.at("missing").is_null());
  CHECK(j.at("big").get<double>() == 1e300);
}

TEST_CASE("json_file writes round trip and reject NaN/Inf", "[io][json]") {
  json j;
  j["ints"] = {0, -7, int64_t{1} << 52};
  j["reals"] = {0.1, 1.0 / 3.0, -2.5e-300, 1e21};
  j["text"] = "tab\there \"quoted\" \x01 \xc3\xa9";
  j["flags"] = {true, false, nullptr};
  for (int indent : {-1, 0, 2}) CHECK(io::parse_json_text(io::dump_json(j, indent), "rt") == j);
  json bad = {{"a", {1.0, std::nan("")}}};
  std::string msg;
  try {
    io::dump_json(bad);
  } catch (const mshape::Error& e) {
    msg = e.what();
  }
  CHECK(msg == "JSON cannot hold NaN or Inf (at /a/1)");
  CHECK_THROWS_AS(io::dump_json(json(HUGE_VAL)), mshape::Error);
  CHECK_THROWS_AS(io::dump_json(json("\xff")), mshape::Error);  // invalid UTF-8

  auto dir = std::filesystem::temp_directory_path() / "mshape_tests_io_json_file";
  std::string p = (dir / "a" / "b.json").string();
  io::save_json_file(p, j);
  CHECK(io::load_json_file(p) == j);
  try {
    io::save_json_file(p, bad);
  } catch (const mshape::Error& e) {
    msg = e.what();
  }
  CHECK(msg.find(p + ": JSON cannot hold NaN") == 0);
  CHECK(io::load_json_file(p) == j);  // the old file is untouched
}

TEST_CASE("json_file malformed input gives a one-line error with a byte offset",
          "[io][json][errors]") {
  CHECK(error_of("{\"a\": 1,\n \"b\" 2}").find("k.json: invalid JSON at byte 15: ") == 0);
  for (const char* bad :
       {"", "   ", "{", "[", "[1,]", "{\"a\":1,}", "{a:1}", "{'a':1}", "[1 2]", "01", "1.", ".5",
        "-", "1e", "+1", "NaN", "Infinity", "tru", "nul", "\"abc", "\"\\x\"", "\"\\u12\"",
        "\"\\ud800\"", "\"\\udc00\"", "\"\\ud800\\u0041\"", "\"a\nb\"", "\"\xff\"", "\"\xc3\"",
        "\"\xc0\xaf\"", "\"\xed\xa0\x80\"", "[1] x", "// c\n1"}) {
    CAPTURE(bad);
    std::string msg = error_of(bad);
    CHECK(msg.find("k.json: invalid JSON at byte ") == 0);
    CHECK(msg.find('\n') == std::string::npos);
  }
  // A number too big for a double, and a NUL after the document.
  CHECK(error_of("[1e999]") == "k.json: invalid JSON: number overflow parsing '1e999'");
  CHECK(error_of(std::string("[1]\0", 4)) == "k.json: invalid JSON at byte 4: NUL byte");
  CHECK(error_of(std::string("[1]\0[2", 6)) == "k.json: invalid JSON at byte 4: NUL byte");
  // Duplicate keys: ours, nlohmann would keep the last one.
  CHECK(error_of("{\"a\":1,\"b\":{\"a\":2},\"a\":3}") ==
        "k.json: invalid JSON: duplicate key 'a'");
  CHECK(error_of("[{\"a\":1},{\"a\":2}]").empty());  // same key in two objects is fine
  // Deep nesting is rejected, not a stack overflow.
  CHECK(error_of(std::string(100000, '[')).find("nested deeper than 512") != std::string::npos);
  CHECK(error_of(std::string(200, '[') + std::string(200, ']')).empty());
  const std::string doc = R"({"a": [1, 2.5, {"b": "c\u00e9"}], "d": true})";
  for (size_t n = 0; n < doc.size(); ++n) CHECK_FALSE(error_of(doc.substr(0, n)).empty());
  CHECK(error_of(doc).empty());
}

TEST_CASE("json_file: reading errors name the file", "[io][json][errors]") {
  std::string msg;
  try {
    io::load_json_file("/nonexistent/x.json");
  } catch (const mshape::Error& e) {
    msg = e.what();
  }
  CHECK(msg.find("/nonexistent/x.json") != std::string::npos);
  json j = io::parse_json_text(R"({"a": "text"})", "m.json");
  try {
    try {
      (void)j.at("a").get<double>();
    } catch (const json::exception& e) {
      io::json_error("m.json", e);
    }
  } catch (const mshape::Error& e) {
    msg = e.what();
  }
  CHECK(msg.rfind("m.json: type must be number", 0) == 0);
}

TEST_CASE("json_file: strict typed reads for user files", "[io][json][errors]") {
  const json j = io::parse_json_text(
      R"({"i": 3, "f": 2.0, "h": 2.5, "b": true, "s": "x", "big": 1e300, "u": 18446744073709551615,
          "a": [1], "o": {}})",
      "u.json");
  auto error = [&](auto read) -> std::string {
    try {
      try {
        read();
      } catch (const json::exception& e) {
        io::json_error("u.json", e);
      }
    } catch (const mshape::Error& e) {
      return e.what();
    }
    return "";
  };
  CHECK(io::json_int(j.at("i")) == 3);
  CHECK(io::json_int(j.at("f")) == 2);
  CHECK(io::json_number(j.at("i")) == 3.0);
  CHECK(io::json_number(j.at("h")) == 2.5);
  CHECK(io::json_array(j.at("a")).size() == 1);
  CHECK(io::json_object(j.at("o")).empty());
  CHECK(error([&] { io::json_int(j.at("h")); }) == "u.json: type must be an integer, but is 2.5");
  CHECK(error([&] { io::json_int(j.at("b")); }) == "u.json: type must be number, but is boolean");
  CHECK(error([&] { io::json_int(j.at("big")); }).find("must be an integer") != std::string::npos);
  CHECK(error([&] { io::json_int(j.at("u")); }).find("out of range") != std::string::npos);
  CHECK(error([&] { io::json_number(j.at("s")); }) == "u.json: type must be number, but is string");
  CHECK(error([&] { io::json_array(j.at("i")); }) == "u.json: type must be array, but is number");
  CHECK(error([&] { io::json_object(j.at("a")); }) == "u.json: type must be object, but is array");
  CHECK(error([&] { (void)j.at("nope"); }) == "u.json: key 'nope' not found");
}

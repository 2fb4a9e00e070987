// JSON parser and writer: values, escapes, numbers, round trips, malformed input.

#include <catch2/catch.hpp>
#include <filesystem>

#include "core/error.h"
#include "io/json.h"

using mshape::io::Json;
namespace io = mshape::io;

namespace {
std::string error_of(const std::string& text) {
  try {
    io::parse_json(text, "k.json");
  } catch (const mshape::Error& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST_CASE("json parses an OpenPose-style document", "[io][json]") {
  const std::string text = R"({
    "version": 1.3,
    "people": [
      {"person_id": [-1], "pose_keypoints_2d": [10.5, 20, 0.9, 0, 0, 0]},
      {"person_id": [-1], "pose_keypoints_2d": []}
    ],
    "name": "caf\u00e9 \ud83d\ude00 \"q\" \\ \/ \n",
    "ok": true, "missing": null, "big": 1e300, "neg": -0.25E-2
  })";
  Json j = io::parse_json(text, "frame.json");
  CHECK(j.is_object());
  CHECK(j.at("version").as_number() == 1.3);
  const Json& people = j.at("people");
  REQUIRE(people.size() == 2);
  CHECK(people.at(0).at("pose_keypoints_2d").size() == 6);
  CHECK(people.at(0).at("pose_keypoints_2d").at(1).as_int() == 20);
  CHECK(people.at(0).at("person_id").at(0).as_int() == -1);
  CHECK(j.at("name").as_string() == "caf\xc3\xa9 \xf0\x9f\x98\x80 \"q\" \\ / \n");
  CHECK(j.at("ok").as_bool());
  CHECK(j.at("missing").is_null());
  CHECK(j.at("big").as_number() == 1e300);
  CHECK(j.at("neg").as_number() == -0.0025);
  CHECK(j.contains("ok"));
  CHECK_FALSE(j.contains("nope"));
  CHECK_THROWS_AS(j.at("nope"), mshape::Error);
  CHECK_THROWS_AS(j.at("name").as_number(), mshape::Error);
  CHECK_THROWS_AS(j.at("version").as_int(), mshape::Error);
  CHECK_THROWS_AS(people.at(5), mshape::Error);
  // Raw UTF-8 is accepted as is; scalars at top level too.
  CHECK(io::parse_json("\"\xe2\x98\x83\"", "x").as_string() == "\xe2\x98\x83");
  CHECK(io::parse_json("  42 ", "x").as_int() == 42);
}

TEST_CASE("json writer round trips exactly", "[io][json]") {
  Json j;
  j["ints"].push_back(0);
  j["ints"].push_back(-7);
  j["ints"].push_back(int64_t{1} << 52);
  j["ints"].push_back(size_t(3));
  j["reals"].push_back(0.1);
  j["reals"].push_back(1.0 / 3.0);
  j["reals"].push_back(-2.5e-300);
  j["reals"].push_back(1e21);
  j["text"] = "tab\there \"quoted\" \x01 \xc3\xa9";
  j["flags"] = Json(Json::Array{true, false, nullptr});
  j["empty_obj"] = Json(Json::Object{});
  j["empty_arr"] = Json(Json::Array{});
  for (int indent : {-1, 0, 2}) {
    std::string s = io::to_json(j, indent);
    CAPTURE(s);
    CHECK(io::parse_json(s, "rt") == j);
  }
  CHECK(io::to_json(Json(3.0)) == "3");
  CHECK(io::to_json(Json(Json::Array{1, "a"})) == "[1,\"a\"]");
  CHECK(io::to_json(Json("\x01")) == "\"\\u0001\"");
  CHECK_THROWS_AS(io::to_json(Json(std::nan(""))), mshape::Error);
  CHECK_THROWS_AS(io::to_json(Json(HUGE_VAL)), mshape::Error);

  auto dir = std::filesystem::temp_directory_path() / "mshape_tests_io_json";
  std::string p = (dir / "a" / "b.json").string();
  io::save_json(p, j);
  CHECK(io::load_json(p) == j);
}

TEST_CASE("json malformed input gives a located one-line error", "[io][json][errors]") {
  CHECK(error_of("{\"a\": 1,\n \"b\" 2}") ==
        "k.json: invalid JSON at line 2, column 6: expected ':' after key");
  for (const char* bad : {"",
                          "   ",
                          "{",
                          "[",
                          "[1,]",
                          "{\"a\":1,}",
                          "{a:1}",
                          "{'a':1}",
                          "[1 2]",
                          "01",
                          "1.",
                          ".5",
                          "-",
                          "1e",
                          "+1",
                          "NaN",
                          "Infinity",
                          "tru",
                          "nul",
                          "\"abc",
                          "\"\\x\"",
                          "\"\\u12\"",
                          "\"\\ud800\"",
                          "\"\\udc00\"",
                          "\"\\ud800\\u0041\"",
                          "\"a\nb\"",
                          "\"\xff\"",
                          "\"\xc3\"",
                          "\"\xc0\xaf\"",
                          "\"\xed\xa0\x80\"",
                          "{\"a\":1,\"a\":2}",
                          "[1] x",
                          "1e999",
                          "// c\n1",
                          "[1]\x00",
                          "\xef\xbb\xbf{}"}) {
    std::string text = bad;
    if (text == "[1]") text = std::string("[1]\0", 4);
    CAPTURE(text);
    std::string msg = error_of(text);
    CHECK(msg.find("k.json: invalid JSON at line ") == 0);
  }
  // Deep nesting is rejected, not a stack overflow.
  CHECK(error_of(std::string(100000, '[')).find("nesting deeper than 512") != std::string::npos);
  CHECK(error_of(std::string(200, '[') + std::string(200, ']')).empty());
  // Every truncation of a valid document fails cleanly.
  const std::string doc = R"({"a": [1, 2.5, {"b": "c\u00e9"}], "d": true})";
  for (size_t n = 0; n < doc.size(); ++n) {
    CAPTURE(n);
    CHECK_FALSE(error_of(doc.substr(0, n)).empty());
  }
  CHECK(error_of(doc).empty());
}

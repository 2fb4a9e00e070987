// libFuzzer target for the JSON parser/writer (lib/io/json.cpp).
// mshape::Error is the expected outcome for bad input; crashes, sanitizer
// reports, other exceptions, or a parsed value that does not survive
// to_json -> parse_json (compact and pretty) are findings.

#include <cstdint>
#include <string>

#include "core/error.h"
#include "io/json.h"

namespace io = mshape::io;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  io::Json v;
  try {
    v = io::parse_json(text, "fuzz.json");
  } catch (const mshape::Error&) {
    return 0;
  }
  for (int indent : {-1, 2}) {
    try {
      if (io::parse_json(io::to_json(v, indent), "rt.json") != v) __builtin_trap();
    } catch (...) {
      __builtin_trap();  // our own output must always parse back equal
    }
  }
  return 0;
}

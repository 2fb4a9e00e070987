// libFuzzer target for what is ours in lib/io/npy_format.cpp: the npy header
// parser and the npz layer on top of libzip.
//
// Inputs starting with the npy magic go to parse_npy (the header parser, the
// main target), everything else to parse_npz (libzip reads the container; our
// key, size and member checks run on what it returns). Any mshape::Error is an
// accepted outcome; crashes, sanitizer reports, other exceptions, and a parsed
// result that does not survive a serialise/parse round trip are findings.

#include <cstdint>
#include <cstring>

#include "core/error.h"
#include "io/npy.h"

namespace io = mshape::io;

namespace {

void require(bool ok) {
  if (!ok) __builtin_trap();
}

bool same(const io::NpyArray& a, const io::NpyArray& b) {
  return a.dtype == b.dtype && a.shape == b.shape && a.itemsize == b.itemsize && a.data == b.data;
}

void touch(const io::NpyArray& a) {
  require(uint64_t(a.numel()) * uint64_t(a.itemsize) == a.data.size());
  if (a.is_string()) {
    auto s = a.strings();
    require(s.size() == uint64_t(a.numel()));
  }
}

void round_trip(const io::Npz& z) {
  for (bool compress : {false, true}) {
    std::vector<uint8_t> bytes;
    try {
      bytes = io::serialize_npz(z, compress);
    } catch (const mshape::Error&) {
      return;  // e.g. a key too long for a zip name once ".npy" is appended
    }
    io::Npz r;
    try {
      r = io::parse_npz(bytes.data(), bytes.size(), "rt.npz");
    } catch (...) {
      __builtin_trap();  // our own output must always parse
    }
    require(r.size() == z.size());
    for (const auto& [k, a] : z) {
      auto it = r.find(k);
      require(it != r.end() && same(a, it->second));
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Copy into an exactly sized heap buffer so ASan flags any read past the end.
  std::vector<uint8_t> buf(data, data + size);
  const uint8_t* p = buf.data();
  if (size >= 6 && std::memcmp(p, "\x93NUMPY", 6) == 0) {
    try {
      io::NpyArray a = io::parse_npy(p, size, "fuzz.npy");
      touch(a);
      std::vector<uint8_t> bytes = io::serialize_npy(a);
      try {
        require(same(a, io::parse_npy(bytes.data(), bytes.size(), "rt.npy")));
      } catch (...) {
        __builtin_trap();
      }
    } catch (const mshape::Error&) {
    }
    return 0;
  }
  try {
    io::Npz z = io::parse_npz(p, size, "fuzz.npz");
    for (const auto& kv : z) touch(kv.second);
    round_trip(z);
  } catch (const mshape::Error&) {
  }
  return 0;
}

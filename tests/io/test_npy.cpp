// npy/npz reader and writer: round trips per dtype, Fortran order, byte order,
// format versions, our npz layer on libzip (stored/deflated/data-descriptor zips), strings, the
// shared reference file, and malformed input (every truncation point).

#include "core/torch_api.h"
#include <zlib.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>

#include "common/test_support.h"
#include "core/error.h"
#include "io/npy.h"

using mshape::io::DType;
using mshape::io::NpyArray;
using mshape::io::Npz;
namespace io = mshape::io;

namespace {

std::vector<uint8_t> npy_bytes(const std::string& header, const void* data, size_t n,
                               int major = 1) {
  std::vector<uint8_t> out = {0x93, 'N', 'U', 'M', 'P', 'Y', uint8_t(major), 0};
  uint32_t len = uint32_t(header.size());
  out.push_back(uint8_t(len));
  out.push_back(uint8_t(len >> 8));
  if (major >= 2) {
    out.push_back(uint8_t(len >> 16));
    out.push_back(uint8_t(len >> 24));
  }
  out.insert(out.end(), header.begin(), header.end());
  const uint8_t* p = static_cast<const uint8_t*>(data);
  out.insert(out.end(), p, p + n);
  return out;
}

NpyArray parse(const std::vector<uint8_t>& b, const std::string& name = "test.npy") {
  return io::parse_npy(b.data(), b.size(), name);
}

Npz parse_z(const std::vector<uint8_t>& b, const std::string& name = "test.npz") {
  return io::parse_npz(b.data(), b.size(), name);
}

std::string error_of(const std::function<void()>& f) {
  return mshape::test::error_of<mshape::Error>(f);
}

void le16(std::vector<uint8_t>& o, uint32_t v) {
  o.push_back(uint8_t(v));
  o.push_back(uint8_t(v >> 8));
}
void le32(std::vector<uint8_t>& o, uint32_t v) {
  le16(o, v & 0xFFFF);
  le16(o, v >> 16);
}

std::vector<uint8_t> raw_deflate(const std::vector<uint8_t>& in) {
  z_stream zs{};
  REQUIRE(deflateInit2(&zs, 9, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) == Z_OK);
  std::vector<uint8_t> out(deflateBound(&zs, uLong(in.size())));
  zs.next_in = const_cast<Bytef*>(in.data());
  zs.avail_in = uInt(in.size());
  zs.next_out = out.data();
  zs.avail_out = uInt(out.size());
  REQUIRE(deflate(&zs, Z_FINISH) == Z_STREAM_END);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

// An independent minimal zip writer (not the library's): members deflated with
// zlib directly, sizes only in a data descriptor after the data (flag bit 3),
// as streaming zip writers produce.
std::vector<uint8_t> zip_with_descriptors(
    const std::vector<std::pair<std::string, std::vector<uint8_t>>>& members) {
  std::vector<uint8_t> zip, cd;
  for (const auto& [fname, raw] : members) {
    std::vector<uint8_t> body = raw_deflate(raw);
    uint32_t crc = uint32_t(crc32(0, raw.data(), uInt(raw.size())));
    uint32_t offset = uint32_t(zip.size());
    le32(zip, 0x04034b50);
    le16(zip, 20);
    le16(zip, 0x0008);
    le16(zip, 8);
    le16(zip, 0);
    le16(zip, 0x21);
    le32(zip, 0);
    le32(zip, 0);
    le32(zip, 0);
    le16(zip, uint32_t(fname.size()));
    le16(zip, 0);
    zip.insert(zip.end(), fname.begin(), fname.end());
    zip.insert(zip.end(), body.begin(), body.end());
    le32(zip, 0x08074b50);
    le32(zip, crc);
    le32(zip, uint32_t(body.size()));
    le32(zip, uint32_t(raw.size()));
    le32(cd, 0x02014b50);
    le16(cd, 20);
    le16(cd, 20);
    le16(cd, 0x0008);
    le16(cd, 8);
    le16(cd, 0);
    le16(cd, 0x21);
    le32(cd, crc);
    le32(cd, uint32_t(body.size()));
    le32(cd, uint32_t(raw.size()));
    le16(cd, uint32_t(fname.size()));
    le16(cd, 0);
    le16(cd, 0);
    le16(cd, 0);
    le16(cd, 0);
    le32(cd, 0);
    le32(cd, offset);
    cd.insert(cd.end(), fname.begin(), fname.end());
  }
  uint32_t cd_off = uint32_t(zip.size());
  zip.insert(zip.end(), cd.begin(), cd.end());
  le32(zip, 0x06054b50);
  le16(zip, 0);
  le16(zip, 0);
  le16(zip, uint32_t(members.size()));
  le16(zip, uint32_t(members.size()));
  le32(zip, uint32_t(cd.size()));
  le32(zip, cd_off);
  le16(zip, 0);
  return zip;
}

std::vector<torch::Tensor> sample_tensors() {
  torch::manual_seed(3);
  return {
      torch::randn({3, 4}, torch::kFloat32),
      torch::randn({2, 3, 5}, torch::kFloat64),
      torch::randint(-1000000, 1000000, {7}, torch::kInt32),
      torch::randint(-(int64_t{1} << 40), int64_t{1} << 40, {2, 2}, torch::kInt64),
      torch::randint(0, 256, {4, 1, 3}, torch::kUInt8),
      torch::rand({5, 2}).gt(0.5),
      torch::tensor(2.5),                   // 0-d scalar
      torch::zeros({0, 3}, torch::kFloat),  // empty
  };
}

Npz sample_npz() {
  Npz z;
  auto ts = sample_tensors();
  for (size_t i = 0; i < ts.size(); ++i) z["t" + std::to_string(i)] = NpyArray::from_tensor(ts[i]);
  z["names"] = NpyArray::from_strings({"alice", "bob", "\xc3\xa9mile"});
  z["genders"] = NpyArray::from_strings({"f", "m"}, {}, /*unicode=*/false);
  return z;
}

std::string tmp_path(const std::string& leaf) {
  auto dir = std::filesystem::temp_directory_path() / "mshape_tests_io";
  std::filesystem::create_directories(dir);
  return (dir / leaf).string();
}

}  // namespace

TEST_CASE("npy round trip for every numeric dtype", "[io][npy]") {
  for (const auto& t : sample_tensors()) {
    NpyArray a = NpyArray::from_tensor(t);
    std::vector<uint8_t> bytes = io::serialize_npy(a);
    REQUIRE((bytes.size() - a.data.size()) % 64 == 0);  // header padded as numpy does
    NpyArray b = parse(bytes);
    CHECK(b.dtype == a.dtype);
    CHECK(b.shape == a.shape);
    CHECK(b.data == a.data);
    torch::Tensor u = b.tensor();
    CHECK(u.scalar_type() == t.scalar_type());
    CHECK(u.sizes() == t.sizes());
    CHECK(torch::equal(u, t));
  }
}

TEST_CASE("npy from a non-contiguous tensor is written in C order", "[io][npy]") {
  torch::Tensor t = torch::arange(12, torch::kFloat64).reshape({3, 4}).t();
  NpyArray a = NpyArray::from_tensor(t);
  CHECK(torch::equal(parse(io::serialize_npy(a)).tensor(), t));
}

TEST_CASE("npy uint32 widens to int64 exactly", "[io][npy]") {
  uint32_t v[3] = {0, 7, 4000000000u};
  auto b = npy_bytes("{'descr': '<u4', 'fortran_order': False, 'shape': (3,), }\n", v, sizeof v);
  NpyArray a = parse(b);
  CHECK(a.dtype == DType::kUInt32);
  torch::Tensor t = a.tensor();
  CHECK(t.scalar_type() == torch::kInt64);
  CHECK(t[2].item<int64_t>() == 4000000000LL);
  CHECK(parse(io::serialize_npy(a)).data == a.data);
}

TEST_CASE("npy Fortran order is transposed to C order for any rank", "[io][npy]") {
  for (std::vector<int64_t> shape :
       {std::vector<int64_t>{5}, {2, 3}, {2, 3, 4}, {3, 1, 2, 5}, {2, 0, 3}, {1, 4}, {4, 1}}) {
    torch::Tensor t =
        torch::arange(torch::tensor(shape).prod().item<int64_t>(), torch::kFloat64).reshape(shape);
    // Fortran bytes of t are the C bytes of t with all axes reversed.
    std::vector<int64_t> rev(shape.size());
    for (size_t i = 0; i < shape.size(); ++i) rev[i] = int64_t(shape.size() - 1 - i);
    torch::Tensor f = t.permute(rev).contiguous();
    std::string sh = "(";
    for (size_t i = 0; i < shape.size(); ++i) sh += std::to_string(shape[i]) + ", ";
    sh += ")";
    auto b = npy_bytes("{'descr': '<f8', 'fortran_order': True, 'shape': " + sh + ", }\n",
                       f.data_ptr(), size_t(f.numel()) * 8);
    CAPTURE(sh);
    CHECK(torch::equal(parse(b).tensor(), t));
  }
  // uint8, and unicode (itemsize 8), in Fortran order.
  uint8_t fb[6] = {0, 3, 1, 4, 2, 5};  // C order [[0,1,2],[3,4,5]]
  auto b = npy_bytes("{'descr': '|u1', 'fortran_order': True, 'shape': (2, 3), }", fb, 6);
  CHECK(torch::equal(parse(b).tensor(), torch::arange(6, torch::kUInt8).reshape({2, 3})));
  NpyArray s = NpyArray::from_strings({"a", "bb", "c", "dd"}, {2, 2});  // C: [[a,bb],[c,dd]]
  std::vector<uint8_t> fs(s.data.size());
  const int order[4] = {0, 2, 1, 3};  // Fortran element k is C element order[k]
  for (int k = 0; k < 4; ++k) std::memcpy(&fs[size_t(k) * 8], &s.data[size_t(order[k]) * 8], 8);
  auto sb =
      npy_bytes("{'descr': '<U2', 'fortran_order': True, 'shape': (2, 2), }", fs.data(), fs.size());
  CHECK(parse(sb).strings() == std::vector<std::string>{"a", "bb", "c", "dd"});
}

TEST_CASE("npy big-endian data is byte swapped", "[io][npy]") {
  double d[2] = {1.5, -3.25};
  uint8_t be[16];
  for (int i = 0; i < 2; ++i)
    for (int k = 0; k < 8; ++k) be[i * 8 + k] = reinterpret_cast<uint8_t*>(&d[i])[7 - k];
  auto b = npy_bytes("{'descr': '>f8', 'fortran_order': False, 'shape': (2,), }", be, 16);
  torch::Tensor t = parse(b).tensor();
  CHECK(t[0].item<double>() == 1.5);
  CHECK(t[1].item<double>() == -3.25);

  uint8_t bi[4] = {0x12, 0x34, 0x56, 0x78};
  auto b2 = npy_bytes("{'descr': '>i4', 'fortran_order': False, 'shape': (), }", bi, 4);
  CHECK(parse(b2).tensor().item<int32_t>() == 0x12345678);

  uint8_t bu[8] = {0, 0, 0, 'h', 0, 0, 0x01, 0x00};  // "h", U+0100 as UTF-32BE
  auto b3 = npy_bytes("{'descr': '>U2', 'fortran_order': False, 'shape': (), }", bu, 8);
  CHECK(parse(b3).strings() == std::vector<std::string>{"h\xc4\x80"});
}

TEST_CASE("npy format versions 1.0, 2.0 and 3.0 and header variants", "[io][npy]") {
  float v[2] = {1.f, 2.f};
  const std::string h = "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }\n";
  for (int major : {1, 2, 3}) {
    NpyArray a = parse(npy_bytes(h, v, 8, major));
    CHECK(a.shape == std::vector<int64_t>{2});
    CHECK(a.tensor()[1].item<float>() == 2.f);
  }
  // Key order, double quotes, no trailing comma, Python 2 longs, '=' native order.
  NpyArray a =
      parse(npy_bytes("{\"shape\": (1L, 2L), \"fortran_order\": False, \"descr\": \"=f4\"}", v, 8));
  CHECK(a.shape == std::vector<int64_t>{1, 2});
  // The writer uses version 1.0 (2.0 only for headers > 64 KiB, unreachable with <= 64 dims).
  NpyArray many;
  many.dtype = DType::kUInt8;
  many.itemsize = 1;
  many.shape.assign(64, 1);
  many.data = {42};
  auto bytes = io::serialize_npy(many);
  CHECK(bytes[6] == 1);
  CHECK(parse(bytes).shape.size() == 64);
}

TEST_CASE("strings: unicode and bytes round trip", "[io][npy][strings]") {
  std::vector<std::string> names = {"img_001.png", "", "J\xc3\xb6rg \xe2\x98\x83",
                                    "\xf0\x9f\x98\x80"};
  NpyArray u = NpyArray::from_strings(names, {2, 2});
  CHECK(u.dtype == DType::kUnicode);
  CHECK(u.itemsize == 4 * 11);
  NpyArray u2 = parse(io::serialize_npy(u));
  CHECK(u2.shape == std::vector<int64_t>{2, 2});
  CHECK(u2.strings() == names);
  CHECK_THROWS_AS(u2.tensor(), mshape::Error);

  NpyArray b = NpyArray::from_strings({"male", "female", "x"}, {}, false);
  CHECK(b.dtype == DType::kBytes);
  CHECK(b.itemsize == 6);
  NpyArray b2 = parse(io::serialize_npy(b));
  CHECK(b2.shape == std::vector<int64_t>{3});
  CHECK(b2.strings() == std::vector<std::string>{"male", "female", "x"});

  // Exactly as numpy writes np.array(['ab', 'c']) and np.array([b'ab', b'c']).
  uint8_t ud[16] = {'a', 0, 0, 0, 'b', 0, 0, 0, 'c', 0, 0, 0, 0, 0, 0, 0};
  CHECK(parse(npy_bytes("{'descr': '<U2', 'fortran_order': False, 'shape': (2,), }", ud, 16))
            .strings() == std::vector<std::string>{"ab", "c"});
  const char sd[4] = {'a', 'b', 'c', 0};
  CHECK(parse(npy_bytes("{'descr': '|S2', 'fortran_order': False, 'shape': (2,), }", sd, 4))
            .strings() == std::vector<std::string>{"ab", "c"});

  CHECK_THROWS_AS(NpyArray::from_strings({"\xff"}), mshape::Error);  // invalid UTF-8
  CHECK_THROWS_AS(NpyArray::from_strings({"a", "b"}, {3}), mshape::Error);
  CHECK_THROWS_AS(NpyArray::from_tensor(torch::zeros({2}, torch::kFloat16)), mshape::Error);
}

TEST_CASE("npz stored and deflated round trips", "[io][npz]") {
  Npz z = sample_npz();
  for (bool compress : {false, true})
    for (bool again : {false, true}) {
      CAPTURE(compress, again);
      std::vector<uint8_t> bytes = io::serialize_npz(z, compress);
      CHECK(bytes == io::serialize_npz(z, compress));  // deterministic
      Npz r = parse_z(bytes);
      REQUIRE(r.size() == z.size());
      for (const auto& [k, a] : z) {
        CAPTURE(k);
        const NpyArray& b = io::npz_get(r, k, "x.npz");
        CHECK(b.dtype == a.dtype);
        CHECK(b.shape == a.shape);
        CHECK(b.data == a.data);
      }
      CHECK(io::npz_get(r, "genders", "x").strings() == std::vector<std::string>{"f", "m"});
      CHECK(torch::equal(io::npz_tensor(r, "t1", "x"), sample_tensors()[1]));
    }
  // Deflate really compresses zeros.
  Npz zeros{{"z", NpyArray::from_tensor(torch::zeros({1000}))}};
  CHECK(io::serialize_npz(zeros, true).size() < 400);
  CHECK(io::serialize_npz(zeros, false).size() > 4000);
}

TEST_CASE("npz from an independent writer: deflate + data descriptors, odd members", "[io][npz]") {
  torch::Tensor t = torch::arange(100, torch::kInt64).reshape({10, 10});
  auto npy = io::serialize_npy(NpyArray::from_tensor(t));
  auto zip = zip_with_descriptors({{"a.npy", npy}, {"dir/", {}}, {"b", npy}});
  Npz r = parse_z(zip);
  CHECK(r.size() == 2);  // directory entries skipped; "b" (no suffix) kept as is
  CHECK(torch::equal(io::npz_tensor(r, "a", "x"), t));
  CHECK(torch::equal(io::npz_tensor(r, "b", "x"), t));
  // Duplicate keys are an error.
  CHECK_THROWS_AS(parse_z(zip_with_descriptors({{"a.npy", npy}, {"a", npy}})), mshape::Error);
}

TEST_CASE("save/load npy and npz through files", "[io][npz]") {
  Npz z = sample_npz();
  std::string p = tmp_path("sample.npz");
  io::save_npz(p, z, true);
  Npz r = io::load_npz(p);
  CHECK(r.size() == z.size());
  CHECK(r.at("names").strings() == z.at("names").strings());
  std::string q = tmp_path("sub/a.npy");
  io::save_npy(q, z.at("t0"));
  CHECK(io::load_npy(q).data == z.at("t0").data);
  std::string msg = error_of([&] { io::load_npz(tmp_path("does_not_exist.npz")); });
  CHECK(msg.find("does_not_exist.npz") != std::string::npos);
  // Loading an npy as npz names the file.
  msg = error_of([&] { io::load_npz(q); });
  CHECK(msg.find("a.npy") != std::string::npos);
  CHECK(msg.find("not a zip") != std::string::npos);
}

TEST_CASE("npz errors name the file and the key", "[io][npz][errors]") {
  Npz z = sample_npz();
  std::string msg = error_of([&] { io::npz_get(z, "shapedirs", "model.npz"); });
  CHECK(msg.find("model.npz: missing key 'shapedirs'") == 0);
  CHECK(msg.find("names") != std::string::npos);
  msg = error_of([&] { io::npz_tensor(z, "names", "model.npz"); });
  CHECK(msg.find("key 'names'") != std::string::npos);

  // A member whose npy header claims more data than it holds.
  torch::Tensor t = torch::zeros({6890, 3, 10}, torch::kFloat64);
  auto npy = io::serialize_npy(NpyArray::from_tensor(t));
  npy.resize(npy.size() - 1652400);  // leaves 1200 data bytes
  auto zip = zip_with_descriptors({{"shapedirs.npy", npy}});
  msg = error_of([&] { parse_z(zip, "model.npz"); });
  CHECK(msg ==
        "model.npz: key 'shapedirs': truncated data: header says [6890,3,10] float64 "
        "(1653600 bytes), 1200 present");

  // CRC mismatch.
  auto good = io::serialize_npz({{"k", NpyArray::from_tensor(torch::ones({4}))}}, false);
  auto bad = good;
  bad[good.size() - 22 - (46 + 5) - 1] ^= 0x40;  // last data byte of the only member
  msg = error_of([&] { parse_z(bad, "m.npz"); });
  CHECK(msg == "m.npz: key 'k': corrupt zip member: CRC error");  // libzip's check
}

TEST_CASE("malformed npy headers throw mshape::Error", "[io][npy][errors]") {
  float v[8] = {};
  auto bad = [&](const std::string& h, size_t n = 16) {
    CAPTURE(h);
    CHECK_THROWS_AS(parse(npy_bytes(h, v, n)), mshape::Error);
  };
  bad("{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }", 12);  // truncated
  bad("{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }",
      20);  // trailing bytes... (v has 16)
  bad("{'descr': '<f2', 'fortran_order': False, 'shape': (8,), }");
  bad("{'descr': '<c8', 'fortran_order': False, 'shape': (2,), }");
  bad("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (4,), }");
  bad("{'descr': '<f4', 'fortran_order': False, 'shape': (-4,), }");
  bad("{'descr': '<f4', 'fortran_order': 0, 'shape': (4,), }");
  bad("{'descr': '<f4', 'shape': (4,), }");
  bad("{'descr': '<f4', 'fortran_order': False, 'shape': (4,), 'x': 1}");
  bad("{'descr': '<f4', 'descr': '<f4', 'fortran_order': False, 'shape': (4,)}");
  bad("{'descr': '<f4', 'fortran_order': False, 'shape': (4,) junk");
  bad("{'descr': '<f4', 'fortran_order': False, 'shape': (4611686018427387904, "
      "4611686018427387904), }");
  bad("{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999,), }");
  bad("{'descr': '<f4', 'fortran_order': False, 'shape': (2147483648, 2147483648, 4), }");
  bad("{'descr': '<U0', 'fortran_order': False, 'shape': (4,), }");
  bad("{'descr': '<U99999999999', 'fortran_order': False, 'shape': (4,), }");
  // Header length beyond the file; bad magic; bad version.
  auto b = npy_bytes("{}", v, 0);
  b[8] = 0xFF;
  CHECK_THROWS_AS(parse(b), mshape::Error);
  b = npy_bytes("{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }", v, 16);
  b[1] = 'X';
  CHECK_THROWS_AS(parse(b), mshape::Error);
  b[1] = 'N';
  b[6] = 4;
  CHECK_THROWS_AS(parse(b), mshape::Error);
  // Large but plausible shapes with no data are a truncation, not an allocation.
  std::string msg = error_of([&] {
    parse(npy_bytes("{'descr': '<f8', 'fortran_order': False, 'shape': (100000, 100000), }", v, 0),
          "big.npy");
  });
  CHECK(msg.find("big.npy: truncated data") == 0);
}

TEST_CASE("every truncation of a valid npy/npz throws mshape::Error", "[io][errors]") {
  Npz z = sample_npz();
  std::vector<uint8_t> npy = io::serialize_npy(z.at("t1"));
  for (size_t n = 0; n < npy.size(); ++n)
    CHECK_THROWS_AS(io::parse_npy(npy.data(), n, "t.npy"), mshape::Error);
  for (bool compress : {false, true}) {
    {
      std::vector<uint8_t> zip = io::serialize_npz(z, compress);
      size_t failures = 0;
      for (size_t n = 0; n < zip.size(); ++n) {
        // Copy so ASan would see any read past the prefix.
        std::vector<uint8_t> prefix(zip.begin(), zip.begin() + n);
        try {
          parse_z(prefix);
        } catch (const mshape::Error&) {
          ++failures;
        }
      }
      CAPTURE(compress);
      CHECK(failures == zip.size());
    }
  }
}

TEST_CASE("single-byte corruption never crashes", "[io][errors]") {
  Npz z;
  z["a"] = NpyArray::from_tensor(torch::arange(6, torch::kInt32).reshape({2, 3}));
  z["s"] = NpyArray::from_strings({"xy", "z"});
  for (bool compress : {false, true}) {
    std::vector<uint8_t> zip = io::serialize_npz(z, compress);
    for (size_t i = 0; i < zip.size(); ++i)
      for (uint8_t x : {0x01, 0x80, 0xFF}) {
        std::vector<uint8_t> c = zip;
        c[i] ^= x;
        try {
          Npz r = parse_z(c);
          for (auto& kv : r) {  // whatever parsed must be self-consistent
            if (kv.second.is_string())
              kv.second.strings();
            else
              kv.second.tensor();
          }
        } catch (const mshape::Error&) {
        }
      }
  }
  // Corrupt member contents straight into parse_npy (the zip layer's CRC
  // check would stop them first).
  std::vector<uint8_t> npy = io::serialize_npy(z.at("s"));
  for (size_t i = 0; i < npy.size(); ++i) {
    std::vector<uint8_t> c = npy;
    c[i] ^= 0xFF;
    try {
      io::parse_npy(c.data(), c.size(), "c.npy").strings();
    } catch (const mshape::Error&) {
    }
  }
}

TEST_CASE("writer rejects inconsistent arrays", "[io][errors]") {
  NpyArray a;
  a.dtype = DType::kFloat64;
  a.itemsize = 8;
  a.shape = {3};
  a.data.resize(16);
  CHECK_THROWS_AS(io::serialize_npy(a), mshape::Error);
  a.itemsize = 4;
  a.data.resize(12);
  CHECK_THROWS_AS(io::serialize_npy(a), mshape::Error);
  std::string msg = error_of([&] { io::serialize_npz({{"bad", a}}); });
  CHECK(msg.find("key 'bad'") != std::string::npos);
}

TEST_CASE("reference SMPL-format file loads with the expected keys", "[io][reference]") {
  const std::string path =
      std::string(MSHAPE_SOURCE_DIR) + "/tests/fixtures/smpl_lbs/smpl_lbs_vectors.npz";
  REQUIRE(std::filesystem::exists(path));
  Npz z = io::load_npz(path);
  struct Expect {
    const char* key;
    DType dtype;
    std::vector<int64_t> shape;
  };
  const std::vector<Expect> expect = {
      {"v_template", DType::kFloat32, {600, 3}},
      {"shapedirs", DType::kFloat32, {600, 3, 10}},
      {"posedirs", DType::kFloat32, {600, 3, 207}},
      {"J_regressor", DType::kFloat32, {24, 600}},
      {"weights", DType::kFloat32, {600, 24}},
      {"kintree_table", DType::kInt64, {2, 24}},
      {"f", DType::kInt64, {1196, 3}},
      {"test_betas", DType::kFloat64, {6, 10}},
      {"test_pose", DType::kFloat64, {6, 72}},
      {"test_vertices", DType::kFloat64, {6, 600, 3}},
      {"test_joints", DType::kFloat64, {6, 24, 3}},
      {"test_grad_weights", DType::kFloat64, {6, 600, 3}},
      {"test_grad_pose", DType::kFloat64, {6, 72}},
      {"test_grad_betas", DType::kFloat64, {6, 10}},
  };
  CHECK(z.size() == expect.size());
  for (const auto& e : expect) {
    CAPTURE(e.key);
    const NpyArray& a = io::npz_get(z, e.key, path);
    CHECK(a.dtype == e.dtype);
    CHECK(a.shape == e.shape);
  }
  torch::Tensor kt = io::npz_tensor(z, "kintree_table", path);
  CHECK(kt[0][0].item<int64_t>() == 4294967295LL);  // root parent as written by SMPL
  CHECK(kt[0][1].item<int64_t>() == 0);
  CHECK(kt[1][23].item<int64_t>() == 23);
  torch::Tensor w = io::npz_tensor(z, "weights", path);
  CHECK(torch::allclose(w.sum(1), torch::ones({600}), 1e-5, 1e-5));
  // Re-serialising reproduces the same arrays.
  Npz r = parse_z(io::serialize_npz(z, true));
  CHECK(r.at("posedirs").data == z.at("posedirs").data);
}

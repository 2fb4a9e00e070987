// OBJ / PLY writers: exact round trips (float32 bits, faces, colours), atomic
// replacement, one-line errors.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "io/mesh.h"

namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  const auto d = fs::temp_directory_path() / ("mshape_test_mesh_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// A tetrahedron with awkward float values.
struct Tet {
  std::vector<float> v = {0.f, 0.f,  0.f,  1.f / 3.f, 0.f, 0.f, 0.f, -1.2345678e-7f,
                          2.f, 0.1f, 0.7f, -3.25e5f};
  std::vector<int32_t> f = {0, 2, 1, 0, 1, 3, 1, 2, 3, 2, 0, 3};
  std::vector<float> c = {0.f, 0.5f, 1.f, 1.f, 0.f, 0.f, 0.2f, 0.4f, 0.6f, 2.f, -1.f, 0.999f};
  mshape::io::MeshView view(bool colours) const {
    return {v.data(), 4, f.data(), 4, colours ? c.data() : nullptr};
  }
};

}  // namespace

TEST_CASE("OBJ round trip keeps float32 values, faces and colours", "[mesh]") {
  const auto dir = temp_dir("obj");
  Tet t;
  const auto path = (dir / "sub" / "tet.obj").string();
  mshape::io::save_obj(path, t.view(true), "made by a test\nsecond line");
  const auto m = mshape::io::load_obj(path);
  CHECK(m.vertices == t.v);
  CHECK(m.faces == t.f);
  REQUIRE(m.colours.size() == 12);
  CHECK(m.colours[9] == 1.f);   // clamped
  CHECK(m.colours[10] == 0.f);  // clamped
  CHECK(m.colours[1] == 0.5f);
  std::ifstream in(path);
  std::string first;
  std::getline(in, first);
  CHECK(first == "# made by a test");
  // Without colours: plain "v x y z".
  mshape::io::save_obj(path, t.view(false));
  CHECK(mshape::io::load_obj(path).colours.empty());
  // No temporary files are left behind.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir / "sub")) files += e.is_regular_file();
  CHECK(files == 1);
}

TEST_CASE("PLY round trip (binary little-endian) with and without colours", "[mesh]") {
  const auto dir = temp_dir("ply");
  Tet t;
  const auto path = (dir / "tet.ply").string();
  mshape::io::save_ply(path, t.view(true), "a comment");
  auto m = mshape::io::load_ply(path);
  CHECK(m.vertices == t.v);
  CHECK(m.faces == t.f);
  REQUIRE(m.colours.size() == 12);
  CHECK(m.colours[1] == Approx(128 / 255.0));
  CHECK(m.colours[9] == 1.f);
  CHECK(m.colours[10] == 0.f);
  // Size: header + 4 * (12 + 3) + 4 * 13 bytes.
  const auto size = fs::file_size(path);
  std::ifstream in(path, std::ios::binary);
  std::string all((std::istreambuf_iterator<char>(in)), {});
  CHECK(size == all.find("end_header\n") + 11 + 4 * 15 + 4 * 13);
  mshape::io::save_ply(path, t.view(false));
  m = mshape::io::load_ply(path);
  CHECK(m.colours.empty());
  CHECK(m.vertices == t.v);
}

TEST_CASE("an ASCII PLY with quads is read and triangulated", "[mesh]") {
  const auto dir = temp_dir("ascii");
  const auto path = (dir / "quad.ply").string();
  std::ofstream(path) << "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                         "property float y\nproperty float z\nelement face 1\n"
                         "property list uchar int vertex_indices\nend_header\n"
                         "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
  const auto m = mshape::io::load_ply(path);
  CHECK(m.num_vertices() == 4);
  CHECK(m.faces == std::vector<int32_t>{0, 1, 2, 0, 2, 3});
}

TEST_CASE("mesh writers and readers reject bad input naming the file", "[mesh]") {
  const auto dir = temp_dir("bad");
  Tet t;
  auto bad = t.f;
  bad[5] = 4;
  mshape::io::MeshView view{t.v.data(), 4, bad.data(), 4, nullptr};
  CHECK_THROWS_WITH(mshape::io::save_obj((dir / "x.obj").string(), view),
                    Catch::Contains("x.obj: face 1 has vertex id 4 outside [0, 4)"));
  CHECK_THROWS_AS(mshape::io::save_ply((dir / "x.ply").string(), view), mshape::Error);
  CHECK_FALSE(fs::exists(dir / "x.obj"));
  const auto obj = (dir / "broken.obj").string();
  std::ofstream(obj) << "v 0 0 0\nf 1 2 3\n";
  CHECK_THROWS_WITH(mshape::io::load_obj(obj), Catch::Contains("broken.obj:2"));
  const auto ply = (dir / "trunc.ply").string();
  std::ofstream(ply, std::ios::binary) << "ply\nformat binary_little_endian 1.0\nelement vertex 2\n"
                                          "property float x\nproperty float y\nproperty float z\n"
                                          "end_header\n\x01\x02";
  CHECK_THROWS_WITH(mshape::io::load_ply(ply), Catch::Contains("truncated"));
  CHECK_THROWS_WITH(mshape::io::load_ply(obj), Catch::Contains("not a PLY file"));
}

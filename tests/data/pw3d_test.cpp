#include <catch2/catch.hpp>

#include <algorithm>
#include <filesystem>

#include "core/torch_api.h"

#include "core/error.h"
#include "testing/fixtures.h"
#include "data/proxy.h"
#include "data/pw3d.h"
#include "io/npy.h"
#include "test_util.h"

using namespace mshape;
using namespace mshape::data;
using Catch::Matchers::Contains;

namespace {

std::string load_error(const Pw3dOptions& o) {
  return test::error_of<Error>([&] { load_pw3d(o); });
}

}  // namespace

TEST_CASE("pw3d: fixture round trip (SPIN npz layout)", "[data][pw3d]") {
  test::TempDir dir;
  auto& model = test::test_model();
  for (int variant = 0; variant < 2; ++variant) {
    Pw3dFixtureOptions fo;
    fo.num_samples = 4;
    fo.seed = 11;
    fo.gender_as_int = variant == 1;
    fo.use_wh = variant == 1;
    const std::string root = dir.sub("pw3d" + std::to_string(variant));
    const Pw3dFixture fx = write_pw3d_fixture(root, model, fo);
    Pw3dOptions o;
    o.image_root = root;
    const Pw3dDataset d = load_pw3d(o);
    REQUIRE(d.size() == 4);
    CHECK(d.npz_path == fx.npz_path);
    CHECK(d.imgnames[0] == "imageFiles/seq_00/image_00000.jpg");
    CHECK(d.imgnames[1] == "imageFiles/seq_01/image_00000.jpg");
    CHECK(d.imgnames[2] == "imageFiles/seq_00/image_00001.jpg");
    CHECK(d.genders == std::vector<char>({'m', 'f', 'm', 'f'}));
    CHECK(d.pose.sizes() == at::IntArrayRef({4, 72}));
    CHECK(d.shape.sizes() == at::IntArrayRef({4, 10}));
    CHECK(d.joints2d_source == "part");
    REQUIRE(d.joints2d_coco.sizes() == at::IntArrayRef({4, 17, 3}));
    for (int64_t i = 0; i < d.size(); ++i) CHECK(std::filesystem::exists(d.image_path(i)));
    // Box sides come back in pixels from `scale` (x200) and from `wh` alike.
    CHECK((d.box_size > 20).all().item<bool>());
    CHECK((d.box_size < 240 * 1.2 + 1).all().item<bool>());

    // COCO joints from `part` are the projections of the posed joints:
    // they sit inside the crop box.
    for (int64_t i = 0; i < d.size(); ++i) {
      const encoding::CropTransform c = pw3d_crop(d, i, 256);
      for (int k = 0; k < 17; ++k) {
        double u, v;
        c.apply(d.joints2d_coco[i][k][0].item<float>(), d.joints2d_coco[i][k][1].item<float>(), &u,
                &v);
        CHECK(u > 0);
        CHECK(u < 256);
        CHECK(v > 0);
        CHECK(v < 256);
      }
    }

    // The regressor file: [17,V] float64; the 14 joints are the H36M rows of
    // kH36mToLsp14, regressed from posed vertices.
    const at::Tensor reg = load_h36m_regressor(fx.regressor_path, model->num_vertices());
    CHECK(reg.sizes() == at::IntArrayRef({17, model->num_vertices()}));
    CHECK(reg.scalar_type() == torch::kFloat64);
    const at::Tensor j14 = regress_lsp14(fx.vertices, reg);
    REQUIRE(j14.sizes() == at::IntArrayRef({4, 14, 3}));
    const at::Tensor h36m = torch::einsum("jv,bvc->bjc", {reg.to(torch::kFloat32), fx.vertices});
    for (int j = 0; j < 14; ++j)
      CHECK(torch::allclose(j14.select(1, j), h36m.select(1, kH36mToLsp14[size_t(j)]), 1e-5, 1e-6));
  }
}

TEST_CASE("pw3d: 14-joint map and 2D joint maps", "[data][pw3d]") {
  const at::Tensor x = torch::arange(2 * 17 * 3, torch::kFloat32).reshape({2, 17, 3});
  const at::Tensor y = lsp14_from_h36m(x);
  REQUIRE(y.sizes() == at::IntArrayRef({2, 14, 3}));
  const int expect[14] = {6, 5, 4, 1, 2, 3, 16, 15, 14, 11, 12, 13, 8, 10};
  for (int j = 0; j < 14; ++j) CHECK(torch::equal(y.select(1, j), x.select(1, expect[j])));
  CHECK_THROWS(lsp14_from_h36m(torch::zeros({2, 16, 3})));
  // Both maps hit 17 distinct source joints.
  for (const auto& m : {kSpin24ToCoco, kOpenpose25ToCoco}) {
    std::vector<int> v(m.begin(), m.end());
    std::sort(v.begin(), v.end());
    CHECK(std::unique(v.begin(), v.end()) == v.end());
  }
  CHECK(kOpenpose25ToCoco[5] == 5);  // left shoulder
  CHECK(kOpenpose25ToCoco[6] == 2);  // right shoulder
  CHECK(kSpin24ToCoco[15] == 5);     // left ankle
  CHECK(kSpin24ToCoco[16] == 0);     // right ankle
}

TEST_CASE("pw3d: validation errors", "[data][pw3d]") {
  test::TempDir dir;
  Pw3dFixtureOptions fo;
  fo.num_samples = 2;
  const std::string root = dir.sub("pw3d");
  const Pw3dFixture fx = write_pw3d_fixture(root, test::test_model(), fo);
  const io::Npz good = io::load_npz(fx.npz_path);
  Pw3dOptions o;
  o.image_root = root;
  auto with = [&](auto edit) {
    io::Npz z = good;
    edit(z);
    io::save_npz(fx.npz_path, z);
    return load_error(o);
  };
  CHECK_THAT(with([](io::Npz& z) { z.erase("pose"); }),
             Contains("3dpw_test.npz") && Contains("pose"));
  CHECK_THAT(with([](io::Npz& z) {
               z["shape"] = io::NpyArray::from_tensor(torch::zeros({2, 11}));
             }),
             Contains("3dpw_test.npz: key 'shape': expected shape [N,10] with N=2 (from "
                      "'imgname'), got [2,11]"));
  CHECK_THAT(with([](io::Npz& z) {
               z["center"] = io::NpyArray::from_tensor(torch::zeros({3, 2}));
             }),
             Contains("key 'center': expected shape [N,2] with N=2"));
  CHECK_THAT(with([](io::Npz& z) { z.erase("scale"); }),
             Contains("key 'scale': missing (nor 'wh')"));
  CHECK_THAT(with([](io::Npz& z) { z["scale"] = io::NpyArray::from_tensor(torch::zeros({2})); }),
             Contains("key 'scale': every scale must be > 0"));
  CHECK_THAT(with([](io::Npz& z) {
               z["gender"] = io::NpyArray::from_tensor(torch::tensor({0, 2}));
             }),
             Contains("key 'gender': row 1: expected 0 (male) or 1 (female)"));
  CHECK_THAT(with([](io::Npz& z) {
               z["part"] = io::NpyArray::from_tensor(torch::zeros({2, 17, 3}));
             }),
             Contains("key 'part': expected shape [N,24,3]"));
  o.joints2d = mshape::data::Pw3dJoints2d::kOpenpose;
  CHECK_THAT(with([](io::Npz&) {}), Contains("key 'openpose': missing"));
  o.joints2d = mshape::data::Pw3dJoints2d::kNone;
  CHECK(with([](io::Npz&) {}).empty());
  o.joints2d = mshape::data::Pw3dJoints2d::kAuto;
  CHECK(with([](io::Npz& z) {
          z.erase("part");
          z["openpose"] = io::NpyArray::from_tensor(torch::ones({2, 25, 3}));
        }).empty());

  io::save_npz(fx.npz_path, good);
  std::filesystem::remove(root + "/imageFiles/seq_00/image_00000.jpg");
  const std::string e = load_error(o);
  CHECK(e.find('\n') == std::string::npos);
  CHECK_THAT(e, Contains(root + "/imageFiles/seq_00/image_00000.jpg: not found") &&
                    Contains("virtualhumans.mpi-inf.mpg.de/3DPW") && Contains("nkolot/SPIN"));
  std::filesystem::remove(fx.npz_path);
  CHECK_THAT(load_error(o), Contains("3dpw_test.npz: not found"));

  CHECK_THROWS_WITH(load_h36m_regressor(root + "/missing.npy", 2000),
                    Contains("missing.npy: H36M joint regressor not found"));
  CHECK_THROWS_WITH(load_h36m_regressor(fx.regressor_path, 6890),
                    Contains("expected shape [17,V] with V=6890") && Contains("got [17,2000]"));
}

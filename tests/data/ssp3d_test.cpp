#include <catch2/catch.hpp>

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>

#include "core/torch_api.h"

#include "core/error.h"
#include "testing/fixtures.h"
#include "data/ssp3d.h"
#include "io/npy.h"
#include "test_util.h"

using namespace mshape;
using namespace mshape::data;
using Catch::Matchers::Contains;

namespace {

// One fixture for the whole file (3 subjects: 3, 4 and 1 images).
const std::string& base_fixture() {
  static test::TempDir dir;
  static std::string root = [] {
    Ssp3dFixtureOptions opt;
    opt.images_per_subject = {3, 4, 1};
    opt.seed = 7;
    write_ssp3d_fixture(dir.sub("ssp3d"), test::test_model(), opt);
    return dir.sub("ssp3d");
  }();
  return root;
}

// A fresh copy of the fixture whose labels.npz is edited by `edit`.
struct EditedCopy {
  test::TempDir dir;
  std::string root;
  template <class F>
  explicit EditedCopy(F edit) {
    root = dir.sub("ssp3d");
    test::copy_tree(base_fixture(), root);
    io::Npz npz = io::load_npz(root + "/labels.npz");
    edit(npz);
    io::save_npz(root + "/labels.npz", npz);
  }
};

std::string load_error(const std::string& root) {
  Ssp3dOptions o;
  o.root = root;
  return test::error_of<Error>([&] { load_ssp3d(o); });
}

}  // namespace

TEST_CASE("ssp3d: fixture round trip through the reader", "[data][ssp3d]") {
  const std::string& root = base_fixture();
  Ssp3dOptions o;
  o.root = root;
  const Ssp3dDataset d = load_ssp3d(o);
  REQUIRE(d.size() == 8);
  REQUIRE(d.num_subjects == 3);
  CHECK(d.subject == std::vector<int>({0, 0, 0, 1, 1, 1, 1, 2}));
  CHECK(d.fnames[0] == "subject00_0000.png");
  CHECK(d.fnames[7] == "subject02_0000.png");
  CHECK(d.genders == std::vector<char>({'m', 'm', 'm', 'f', 'f', 'f', 'f', 'm'}));
  CHECK(d.shapes.sizes() == at::IntArrayRef({8, 10}));
  CHECK(d.poses.sizes() == at::IntArrayRef({8, 72}));
  CHECK(d.joints2d.sizes() == at::IntArrayRef({8, 17, 3}));
  CHECK(torch::equal(d.shapes[0], d.shapes[2]));
  CHECK(!torch::equal(d.shapes[0], d.shapes[3]));
  for (int64_t i = 0; i < d.size(); ++i) {
    CHECK(std::filesystem::exists(d.image_path(i)));
    CHECK(std::filesystem::exists(d.silhouette_path(i)));
  }
  // fname-prefix grouping agrees on this layout.
  o.grouping = mshape::data::Ssp3dGrouping::kFnamePrefix;
  CHECK(load_ssp3d(o).subject == d.subject);

  // The labels follow the dataset's camera convention: COCO joints of the
  // posed body, translated by cam_trans, projected with f = 5000 at 512².
  auto& model = test::test_model();
  torch::NoGradGuard ng;
  const auto out = model->forward(d.shapes, d.poses.slice(1, 3, 72).contiguous(),
                                  d.poses.slice(1, 0, 3).contiguous());
  const at::Tensor p = out.coco_joints + d.cam_trans.unsqueeze(1);
  const at::Tensor uv = p.slice(2, 0, 2) / p.slice(2, 2, 3) * kSsp3dFocalLength + 256.0;
  CHECK(torch::allclose(uv, d.joints2d.slice(2, 0, 2), 0.0, 1e-2));
  // Bounding boxes are (row, col) and contain the in-image joints.
  for (int64_t i = 0; i < d.size(); ++i) {
    const float row = d.bbox_centres[i][0].item<float>(), col = d.bbox_centres[i][1].item<float>();
    const float half = 0.5f * d.bbox_whs[i].item<float>();
    for (int k = 0; k < 17; ++k) {
      const float x = d.joints2d[i][k][0].item<float>(), y = d.joints2d[i][k][1].item<float>();
      CHECK(std::abs(x - col) <= half + 2);
      CHECK(std::abs(y - row) <= half + 2);
    }
  }
  // Some joints have confidences below the paper's threshold.
  CHECK((d.joints2d.select(2, 2) < 0.025).sum().item<int64_t>() > 0);
}

TEST_CASE("ssp3d: fixture is deterministic for a seed", "[data][ssp3d]") {
  test::TempDir dir;
  Ssp3dFixtureOptions opt;
  opt.images_per_subject = {3, 4, 1};
  opt.seed = 7;
  opt.write_images = false;
  write_ssp3d_fixture(dir.sub("a"), test::test_model(), opt);
  const io::Npz a = io::load_npz(dir.sub("a") + "/labels.npz");
  const io::Npz b = io::load_npz(base_fixture() + "/labels.npz");
  for (const auto& [key, arr] : b) CHECK(a.at(key).data == arr.data);
}

TEST_CASE("ssp3d: validation errors are one line and name file and key", "[data][ssp3d]") {
  auto one_line = [](const std::string& s) {
    return !s.empty() && s.find('\n') == std::string::npos;
  };
  SECTION("missing key") {
    EditedCopy c([](io::Npz& z) { z.erase("cam_trans"); });
    const std::string e = load_error(c.root);
    CHECK(one_line(e));
    CHECK_THAT(e, Contains("labels.npz") && Contains("cam_trans"));
  }
  SECTION("wrong shape of every key") {
    const std::map<std::string, std::vector<int64_t>> bad = {
        {"shapes", {8, 9}},       {"poses", {8, 69}},    {"cam_trans", {7, 3}},
        {"joints2D", {8, 17, 2}}, {"bbox_centres", {8}}, {"bbox_whs", {8, 1}}};
    for (const auto& [key, shape] : bad) {
      EditedCopy c([&](io::Npz& z) {
        z[key] = io::NpyArray::from_tensor(torch::ones(shape, torch::kFloat32));
      });
      const std::string e = load_error(c.root);
      INFO(e);
      CHECK(one_line(e));
      CHECK_THAT(e, Contains("labels.npz: key '" + key + "': expected shape") &&
                        Contains("N=8 (from 'fnames')") && Contains("got " + io::shape_str(shape)));
    }
  }
  SECTION("string keys") {
    {
      EditedCopy c([](io::Npz& z) { z["genders"] = io::NpyArray::from_strings({"m", "x"}); });
      CHECK_THAT(load_error(c.root), Contains("key 'genders': expected shape [N] with N=8"));
    }
    {
      EditedCopy c([](io::Npz& z) {
        std::vector<std::string> g(8, "m");
        g[3] = "q";
        z["genders"] = io::NpyArray::from_strings(g);
      });
      CHECK_THAT(load_error(c.root), Contains("key 'genders': row 3: expected 'm' or 'f'"));
    }
    {
      EditedCopy c([](io::Npz& z) { z["fnames"] = io::NpyArray::from_tensor(torch::zeros({8})); });
      CHECK_THAT(load_error(c.root), Contains("key 'fnames': expected an array of strings"));
    }
    {
      EditedCopy c([](io::Npz& z) {
        z["shapes"] = io::NpyArray::from_strings(std::vector<std::string>(8, "a"));
      });
      CHECK_THAT(load_error(c.root), Contains("key 'shapes': expected a numeric array"));
    }
  }
  SECTION("missing image, silhouette, labels or root") {
    test::TempDir dir;
    const std::string root = dir.sub("ssp3d");
    test::copy_tree(base_fixture(), root);
    std::filesystem::remove(root + "/images/subject01_0002.png");
    std::string e = load_error(root);
    CHECK(one_line(e));
    CHECK_THAT(e, Contains(root + "/images/subject01_0002.png: not found") &&
                      Contains("SSP-3D comes from https://github.com/akashsengupta1997/SSP-3D") &&
                      Contains("--data-root"));
    Ssp3dOptions o;
    o.root = root;
    o.check_files = false;
    CHECK_NOTHROW(load_ssp3d(o));

    std::filesystem::copy(base_fixture() + "/images/subject01_0002.png",
                          root + "/images/subject01_0002.png");
    std::filesystem::remove(root + "/silhouettes/subject00_0000.png");
    CHECK_THAT(load_error(root), Contains("silhouettes/subject00_0000.png: not found"));

    std::filesystem::remove(root + "/labels.npz");
    e = load_error(root);
    CHECK_THAT(e, Contains(root + "/labels.npz: not found") && Contains("SSP-3D comes from"));
    CHECK_THAT(load_error(dir.sub("nowhere")), Contains("SSP-3D folder not found"));
  }
}

TEST_CASE("ssp3d: subjects from shapes and from file names", "[data][ssp3d]") {
  const at::Tensor s =
      torch::tensor({1.f, 2.f, 1.f, 2.f, 3.f, 4.f, 1.f, 2.f, -0.f, 0.f, 0.f, 0.f}).reshape({6, 2});
  CHECK(subjects_from_shapes(s) == std::vector<int>({0, 0, 1, 0, 2, 2}));
  CHECK(subjects_from_fname_prefix({"anna_0001.png", "anna_0002.png", "bob-3.jpg", "carl.png",
                                    "dir/anna_7.png", "x_y_01.png", "x_y_02.png"}) ==
        std::vector<int>({0, 0, 1, 2, 0, 3, 3}));
}

TEST_CASE("ssp3d: evaluation groups", "[data][ssp3d]") {
  // Subjects with 6, 1, 3 and 5 images, interleaved.
  std::vector<int> subject_of;
  const std::vector<int> counts = {6, 1, 3, 5};
  for (int round = 0; round < 6; ++round)
    for (int s = 0; s < 4; ++s)
      if (round < counts[size_t(s)]) subject_of.push_back(s);
  const int64_t n = int64_t(subject_of.size());

  std::map<int, std::vector<int64_t>> perm1;  // per-subject order for N = 1
  for (int N = 1; N <= 5; ++N) {
    const auto groups = make_eval_groups(subject_of, N, 42);
    std::vector<int> seen(size_t(n), 0);
    std::map<int, std::vector<size_t>> sizes;
    std::map<int, std::vector<int64_t>> order;
    for (const auto& g : groups) {
      REQUIRE(!g.indices.empty());
      CHECK(int(g.indices.size()) <= N);
      for (int64_t i : g.indices) {
        ++seen[size_t(i)];
        CHECK(subject_of[size_t(i)] == g.subject);
        order[g.subject].push_back(i);
      }
      sizes[g.subject].push_back(g.indices.size());
    }
    for (int v : seen) CHECK(v == 1);  // every image in exactly one group
    for (int s = 0; s < 4; ++s) {
      const size_t c = size_t(counts[size_t(s)]);
      CHECK(sizes[s].size() == (c + size_t(N) - 1) / size_t(N));
      for (size_t k = 0; k + 1 < sizes[s].size(); ++k) CHECK(sizes[s][k] == size_t(N));
    }
    if (N == 1) perm1 = order;
    CHECK(order == perm1);  // one permutation per subject, cut differently per N
    CHECK(groups.size() == make_eval_groups(subject_of, N, 42).size());
    const auto again = make_eval_groups(subject_of, N, 42);
    for (size_t g = 0; g < groups.size(); ++g) CHECK(again[g].indices == groups[g].indices);
  }
  // The paper's example: 6 images, N = 4 -> groups of 4 and 2.
  const auto g4 = make_eval_groups(std::vector<int>(6, 0), 4, 1);
  REQUIRE(g4.size() == 2);
  CHECK(g4[0].indices.size() == 4);
  CHECK(g4[1].indices.size() == 2);
  // The shuffle depends on the seed.
  bool differs = false;
  for (uint64_t seed = 1; seed < 5 && !differs; ++seed)
    differs = make_eval_groups(subject_of, 5, seed)[0].indices !=
              make_eval_groups(subject_of, 5, 0)[0].indices;
  CHECK(differs);
  CHECK_THROWS_WITH(make_eval_groups(subject_of, 0, 1), Contains("max_group_size must be >= 1"));
}

#include "body/model_data.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include "core/error.h"
#include "io/npy.h"

namespace mshape::body {

namespace {

using io::DType;

std::string shape_of(const at::Tensor& t) {
  std::string s = "[";
  for (int64_t i = 0; i < t.dim(); ++i) s += (i ? "," : "") + std::to_string(t.size(i));
  return s + "]";
}

bool is_float(DType d) { return d == DType::kFloat32 || d == DType::kFloat64; }
bool is_int(DType d) {
  return d == DType::kInt32 || d == DType::kInt64 || d == DType::kUInt32 || d == DType::kUInt8;
}

// Reads a float array as float64, checking the dtype.
at::Tensor float_key(const io::Npz& npz, const std::string& key, const std::string& file) {
  const auto& a = io::npz_get(npz, key, file);
  MSHAPE_CHECK(is_float(a.dtype), file, ": key '", key, "': expected float32 or float64, got ",
               io::dtype_name(a.dtype));
  return a.tensor().to(torch::kFloat64).contiguous();
}

at::Tensor int_key(const io::Npz& npz, const std::string& key, const std::string& file) {
  const auto& a = io::npz_get(npz, key, file);
  MSHAPE_CHECK(is_int(a.dtype), file, ": key '", key, "': expected an integer array, got ",
               io::dtype_name(a.dtype));
  return a.tensor().to(torch::kInt64).contiguous();
}

// Shape check with a message naming the key, the expected layout and the
// dimensions it was derived from.
void expect_shape(const at::Tensor& t, std::vector<int64_t> expected, const std::string& file,
                  const std::string& key, const std::string& layout, const std::string& given) {
  bool ok = t.dim() == static_cast<int64_t>(expected.size());
  for (size_t i = 0; ok && i < expected.size(); ++i)
    if (expected[i] >= 0 && t.size(static_cast<int64_t>(i)) != expected[i]) ok = false;
  MSHAPE_CHECK(ok, file, ": key '", key, "': expected shape ", layout,
               given.empty() ? "" : " with ", given, ", got ", shape_of(t));
}

void expect_range(const at::Tensor& t, int64_t lo, int64_t hi, const std::string& file,
                  const std::string& key) {
  if (t.numel() == 0) return;
  const int64_t mn = t.min().item<int64_t>(), mx = t.max().item<int64_t>();
  MSHAPE_CHECK(mn >= lo && mx < hi, file, ": key '", key, "': values must be in [", lo, ",", hi,
               "), got [", mn, ",", mx, "]");
}

// Row 0 of kintree_table -> parents with -1 for the root. The root entry is
// 4294967295 (uint32 max, as written by the official files) or -1.
at::Tensor parents_from_kintree(const at::Tensor& kintree, const std::string& file) {
  auto parents = kintree[0].clone();
  const int64_t root = parents[0].item<int64_t>();
  MSHAPE_CHECK(root == -1 || root == 4294967295LL, file,
               ": key 'kintree_table': root parent must be -1 or 4294967295, got ", root);
  parents[0] = -1;
  return parents;
}

void check_parents(const at::Tensor& parents, const std::string& file) {
  auto p = parents.accessor<int64_t, 1>();
  MSHAPE_CHECK(p[0] == -1, file, ": key 'kintree_table': joint 0 must be the root");
  for (int64_t i = 1; i < parents.size(0); ++i)
    MSHAPE_CHECK(p[i] >= 0 && p[i] < i, file, ": key 'kintree_table': parent of joint ", i, " is ",
                 p[i], "; parents must precede their children");
}

}  // namespace

int64_t BodyModelData::num_vertices() const { return v_template.size(0); }
int64_t BodyModelData::num_betas() const { return shapedirs.size(2); }
int64_t BodyModelData::num_faces() const { return faces.size(0); }

void validate_body_model(const BodyModelData& d, const std::string& what) {
  for (auto [t, key] : {std::pair{&d.v_template, "v_template"},
                        {&d.shapedirs, "shapedirs"},
                        {&d.posedirs, "posedirs"},
                        {&d.J_regressor, "J_regressor"},
                        {&d.weights, "weights"},
                        {&d.parents, "kintree_table"},
                        {&d.faces, "f"}})
    MSHAPE_CHECK(t->defined(), what, ": key '", key, "' is missing");
  expect_shape(d.v_template, {-1, 3}, what, "v_template", "[V,3]", "");
  const int64_t v = d.v_template.size(0);
  MSHAPE_CHECK(v > 0, what, ": key 'v_template': no vertices");
  const std::string vs = "V=" + std::to_string(v) + " (from v_template)";
  expect_shape(d.shapedirs, {v, 3, -1}, what, "shapedirs", "[V,3,NB]", vs);
  expect_shape(d.posedirs, {v, 3, kNumPoseBlend}, what, "posedirs", "[V,3,207]", vs);
  expect_shape(d.J_regressor, {kNumJoints, v}, what, "J_regressor", "[24,V]", vs);
  expect_shape(d.weights, {v, kNumJoints}, what, "weights", "[V,24]", vs);
  expect_shape(d.parents, {kNumJoints}, what, "kintree_table", "[24] parents", "");
  expect_shape(d.faces, {-1, 3}, what, "f", "[F,3]", "");
  expect_range(d.faces, 0, v, what, "f");
  check_parents(d.parents, what);
  if (d.part_labels.defined()) {
    expect_shape(d.part_labels, {v}, what, "part_labels", "[V]", vs);
    expect_range(d.part_labels, 0, kNumJoints, what, "part_labels");
  }
  if (d.coco_face_vertex_ids.defined()) {
    expect_shape(d.coco_face_vertex_ids, {5}, what, "coco_face_vertex_ids", "[5]", "");
    expect_range(d.coco_face_vertex_ids, 0, v, what, "coco_face_vertex_ids");
  }
  for (const at::Tensor* t : {&d.v_template, &d.shapedirs, &d.posedirs, &d.J_regressor, &d.weights})
    MSHAPE_CHECK(torch::isfinite(*t).all().item<bool>(), what,
                 ": non-finite values in the model arrays");
}

BodyModelData load_body_model(const std::string& path, int64_t num_betas) {
  MSHAPE_CHECK(num_betas > 0, path, ": num_betas must be positive, got ", num_betas);
  const io::Npz npz = io::load_npz(path);
  BodyModelData d;
  d.source = path;
  d.v_template = float_key(npz, "v_template", path);
  expect_shape(d.v_template, {-1, 3}, path, "v_template", "[V,3]", "");
  const int64_t v = d.v_template.size(0);
  const std::string vs = "V=" + std::to_string(v) + " (from v_template)";

  d.shapedirs = float_key(npz, "shapedirs", path);
  expect_shape(d.shapedirs, {v, 3, -1}, path, "shapedirs", "[V,3,NB]", vs);
  MSHAPE_CHECK(d.shapedirs.size(2) >= num_betas, path, ": key 'shapedirs': has ",
               d.shapedirs.size(2), " shape components, ", num_betas, " betas requested");
  // SMPL v1.1 ships 300 components; keep the leading num_betas.
  d.shapedirs = d.shapedirs.narrow(2, 0, num_betas).contiguous();

  d.posedirs = float_key(npz, "posedirs", path);
  d.J_regressor = float_key(npz, "J_regressor", path);
  d.weights = float_key(npz, "weights", path);
  auto kintree = int_key(npz, "kintree_table", path);
  expect_shape(kintree, {2, kNumJoints}, path, "kintree_table", "[2,24]", "");
  d.parents = parents_from_kintree(kintree, path);
  d.faces = int_key(npz, "f", path);
  if (npz.count("part_labels")) d.part_labels = int_key(npz, "part_labels", path);
  if (npz.count("coco_face_vertex_ids"))
    d.coco_face_vertex_ids = int_key(npz, "coco_face_vertex_ids", path).reshape({-1});

  validate_body_model(d, path);
  auto row_sums = d.weights.sum(1);
  const double worst = (row_sums - 1).abs().max().item<double>();
  if (worst > 1e-3)
    spdlog::warn("{}: skinning weights rows deviate from sum 1 by up to {:.3g}", path, worst);
  spdlog::debug("{}: body model V={} F={} betas={}", path, v, d.num_faces(), num_betas);
  return d;
}

void save_body_model(const std::string& path, const BodyModelData& d, bool as_float32) {
  validate_body_model(d, d.source.empty() ? path : d.source);
  const auto ft = as_float32 ? torch::kFloat32 : torch::kFloat64;
  io::Npz npz;
  auto put = [&](const char* key, const at::Tensor& t) {
    npz[key] = io::NpyArray::from_tensor(t.contiguous());
  };
  put("v_template", d.v_template.to(ft));
  put("shapedirs", d.shapedirs.to(ft));
  put("posedirs", d.posedirs.to(ft));
  put("J_regressor", d.J_regressor.to(ft));
  put("weights", d.weights.to(ft));
  auto kintree = torch::stack({d.parents, torch::arange(kNumJoints, torch::kInt64)});
  kintree[0][0] = static_cast<int64_t>(4294967295LL);
  put("kintree_table", kintree);
  put("f", d.faces.to(torch::kInt64));
  if (d.part_labels.defined()) put("part_labels", d.part_labels.to(torch::kInt64));
  if (d.coco_face_vertex_ids.defined())
    put("coco_face_vertex_ids", d.coco_face_vertex_ids.to(torch::kInt64));
  io::save_npz(path, npz, /*compress=*/true);
}

bool has_coco_face_vertex_ids(const BodyModelData& d) {
  return d.coco_face_vertex_ids.defined() || d.num_vertices() == kSmplNumVertices;
}

at::Tensor resolve_coco_face_vertex_ids(const BodyModelData& d) {
  if (d.coco_face_vertex_ids.defined()) return d.coco_face_vertex_ids;
  MSHAPE_CHECK(d.num_vertices() == kSmplNumVertices, d.source,
               ": key 'coco_face_vertex_ids' missing and the model has V=", d.num_vertices(),
               " vertices, so the official SMPL face keypoint ids (V=6890) do not apply");
  return torch::tensor(
      std::vector<int64_t>(kSmplCocoFaceVertexIds.begin(), kSmplCocoFaceVertexIds.end()),
      torch::kInt64);
}

at::Tensor resolve_part_labels(const BodyModelData& d) {
  if (d.part_labels.defined()) return d.part_labels;
  return d.weights.argmax(1);
}

at::Tensor load_joint_regressor(const std::string& path, int64_t num_vertices) {
  const io::NpyArray a = io::load_npy(path);
  MSHAPE_CHECK(is_float(a.dtype), path, ": expected a float32 or float64 joint regressor, got ",
               io::dtype_name(a.dtype));
  auto r = a.tensor().to(torch::kFloat64).contiguous();
  MSHAPE_CHECK(r.dim() == 2 && r.size(1) == num_vertices, path,
               ": expected a joint regressor of shape [J,V] with V=", num_vertices, ", got ",
               shape_of(r));
  MSHAPE_CHECK(torch::isfinite(r).all().item<bool>(), path, ": non-finite regressor values");
  return r;
}

}  // namespace mshape::body

#include "data/pw3d.h"

#include <cctype>

#include <spdlog/spdlog.h>
#include "core/torch_api.h"

#include "core/error.h"
#include "data/npz_check.h"
#include "data/ssp3d.h"
#include "io/npy.h"

namespace mshape::data {
namespace {

std::string where_from() {
  return str_cat("3DPW images come from ", kPw3dUrl,
                 " and the preprocessed npz (3dpw_test.npz) from ", kSpinUrl,
                 " (data/dataset_extras); pass the image folder as --data-root");
}

// [N,J,3] joints -> [N,17,3] COCO through `map`.
at::Tensor to_coco(const at::Tensor& joints, const std::array<int, 17>& map) {
  std::vector<int64_t> idx(map.begin(), map.end());
  return joints.index_select(1, torch::tensor(idx, torch::kInt64)).contiguous();
}

}  // namespace

void Pw3dOptions::check() const {
  MSHAPE_CHECK(!image_root.empty() || !npz_path.empty(),
               "pw3d: image_root: the 3DPW folder must be given (", kPw3dUrl, ")");
}

std::string Pw3dDataset::image_path(int64_t i) const {
  return detail::join_path(image_root, imgnames.at(size_t(i)));
}

Pw3dDataset load_pw3d(const Pw3dOptions& options) {
  options.check();
  Pw3dDataset d;
  d.image_root = options.image_root;
  d.npz_path = options.npz_path.empty() ? detail::join_path(options.image_root, "3dpw_test.npz")
                                        : options.npz_path;
  const std::string& file = d.npz_path;
  MSHAPE_CHECK(detail::file_exists(file), file, ": not found; ", where_from());
  const io::Npz npz = io::load_npz(file);

  d.imgnames = detail::string_key(npz, "imgname", file, -1, "");
  const int64_t n = d.size();
  MSHAPE_CHECK(n > 0, file, ": key 'imgname': no samples");
  d.center = detail::numeric_key(npz, "center", file, {-2, 2}, n, "imgname");
  if (npz.count("scale")) {
    d.box_size = detail::numeric_key(npz, "scale", file, {-2}, n, "imgname") * 200.0;
    MSHAPE_CHECK((d.box_size > 0).all().item<bool>(), file,
                 ": key 'scale': every scale must be > 0");
  } else if (npz.count("wh")) {
    d.box_size = detail::numeric_key(npz, "wh", file, {-2}, n, "imgname");
    MSHAPE_CHECK((d.box_size > 0).all().item<bool>(), file,
                 ": key 'wh': every box side must be > 0");
  } else {
    fail(file, ": key 'scale': missing (nor 'wh'); expected [N] box sizes");
  }
  d.pose = detail::numeric_key(npz, "pose", file, {-2, 72}, n, "imgname");
  d.shape = detail::numeric_key(npz, "shape", file, {-2, 10}, n, "imgname");

  const io::NpyArray& g = io::npz_get(npz, "gender", file);
  d.genders.resize(size_t(n));
  if (g.is_string()) {
    const std::vector<std::string> s = detail::string_key(npz, "gender", file, n, "imgname");
    for (int64_t i = 0; i < n; ++i) {
      std::string v;
      for (char c : s[size_t(i)]) v += char(std::tolower(static_cast<unsigned char>(c)));
      MSHAPE_CHECK(v == "m" || v == "f" || v == "male" || v == "female", file,
                   ": key 'gender': row ", i, ": expected 'm' or 'f', got '", s[size_t(i)], "'");
      d.genders[size_t(i)] = v[0];
    }
  } else {
    const at::Tensor t = detail::numeric_key(npz, "gender", file, {-2}, n, "imgname");
    const float* p = t.data_ptr<float>();
    for (int64_t i = 0; i < n; ++i) {
      MSHAPE_CHECK(p[i] == 0.f || p[i] == 1.f, file, ": key 'gender': row ", i,
                   ": expected 0 (male) or 1 (female), got ", p[i]);
      d.genders[size_t(i)] = p[i] == 0.f ? 'm' : 'f';
    }
  }

  const bool want_part =
      options.joints2d == Pw3dJoints2d::kPart || options.joints2d == Pw3dJoints2d::kAuto;
  const bool want_op =
      options.joints2d == Pw3dJoints2d::kOpenpose || options.joints2d == Pw3dJoints2d::kAuto;
  if (want_part && npz.count("part")) {
    d.joints2d_coco =
        to_coco(detail::numeric_key(npz, "part", file, {-2, 24, 3}, n, "imgname"), kSpin24ToCoco);
    d.joints2d_source = "part";
  } else if (want_op && npz.count("openpose")) {
    d.joints2d_coco = to_coco(detail::numeric_key(npz, "openpose", file, {-2, 25, 3}, n, "imgname"),
                              kOpenpose25ToCoco);
    d.joints2d_source = "openpose";
  } else if (options.joints2d == Pw3dJoints2d::kPart ||
             options.joints2d == Pw3dJoints2d::kOpenpose) {
    fail(file, ": key '", enum_name(options.joints2d), "': missing (asked for by joints2d = '",
         enum_name(options.joints2d), "')");
  }

  if (options.check_files) {
    for (int64_t i = 0; i < n; ++i) {
      const std::string p = d.image_path(i);
      MSHAPE_CHECK(detail::file_exists(p), p, ": not found (listed in ", file,
                   " key 'imgname' row ", i, "); ", where_from());
    }
  }
  spdlog::info("pw3d: {} samples from {} (2D joints: {})", n, file,
               d.joints2d_source.empty() ? "none" : d.joints2d_source);
  return d;
}

at::Tensor load_h36m_regressor(const std::string& path, int64_t num_vertices) {
  MSHAPE_CHECK(detail::file_exists(path), path,
               ": H36M joint regressor not found; J_regressor_h36m.npy ([17,6890]) comes with ",
               kSpinUrl, " (data/J_regressor_h36m.npy)");
  const io::NpyArray a = io::load_npy(path);
  MSHAPE_CHECK(!a.is_string(), path, ": expected a numeric array, got strings");
  MSHAPE_CHECK(a.shape.size() == 2 && a.shape[0] == 17 && a.shape[1] == num_vertices, path,
               ": expected shape [17,V] with V=", num_vertices, " (the body model's), got ",
               io::shape_str(a.shape));
  at::Tensor r = a.tensor().to(torch::kFloat64).contiguous();
  MSHAPE_CHECK(torch::isfinite(r).all().item<bool>(), path, ": contains NaN or infinite values");
  return r;
}

at::Tensor lsp14_from_h36m(const at::Tensor& h36m_joints) {
  TORCH_CHECK(h36m_joints.dim() >= 2 && h36m_joints.size(-2) == 17 && h36m_joints.size(-1) == 3,
              "lsp14_from_h36m: expected [...,17,3], got ", h36m_joints.sizes());
  std::vector<int64_t> idx(kH36mToLsp14.begin(), kH36mToLsp14.end());
  return h36m_joints.index_select(
      -2,
      torch::tensor(idx, torch::TensorOptions().dtype(torch::kInt64).device(h36m_joints.device())));
}

at::Tensor regress_lsp14(const at::Tensor& vertices, const at::Tensor& regressor) {
  TORCH_CHECK(vertices.dim() == 3 && vertices.size(2) == 3,
              "regress_lsp14: vertices must be [B,V,3], got ", vertices.sizes());
  TORCH_CHECK(
      regressor.dim() == 2 && regressor.size(0) == 17 && regressor.size(1) == vertices.size(1),
      "regress_lsp14: regressor must be [17,V] with V=", vertices.size(1), ", got ",
      regressor.sizes());
  const at::Tensor r = regressor.to(vertices.options());
  return lsp14_from_h36m(torch::einsum("jv,bvc->bjc", {r, vertices}));
}

}  // namespace mshape::data

#include "demo/demo.h"

#include "core/torch_api.h"

#include <ATen/CPUGeneratorImpl.h>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <map>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/timer.h"
#include "demo/figures.h"
#include "geometry/projection.h"
#include "geometry/rotation.h"
#include "io/exif.h"
#include "io/image.h"
#include "io/json_file.h"
#include "io/mesh.h"
#include "model/combine.h"
#include "model/losses.h"

namespace mshape::demo {

namespace fs = std::filesystem;

void DemoOptions::check() const {
  images.check();
  refinement.check();
  viewer.check();
  MSHAPE_CHECK(uncertainty_samples >= 2 && uncertainty_samples <= 10000,
               "uncertainty_samples must be in [2, 10000], got ", uncertainty_samples);
  MSHAPE_CHECK(uncertainty_max_cm >= 0, "uncertainty_max_cm must be >= 0 (0 = automatic)");
  MSHAPE_CHECK(max_output_side >= 64, "max_output_side must be >= 64, got ", max_output_side);
  MSHAPE_CHECK(view_size >= 64 && view_size <= 4096, "view_size must be in [64, 4096]");
  MSHAPE_CHECK(overlay_opacity >= 0 && overlay_opacity <= 1,
               "overlay_opacity must be in [0, 1]");
  MSHAPE_CHECK(height_cm >= 0 && height_cm < 300, "height_cm must be in [0, 300) cm, got ",
               height_cm);
  MSHAPE_CHECK(std::isfinite(outlier_threshold) && outlier_threshold > 0,
               "outlier_threshold must be a chi-squared value > 0, got ", outlier_threshold);
  MSHAPE_CHECK(std::isfinite(focal_35mm) && focal_35mm >= 0,
               "focal_35mm must be >= 0 (0: weak perspective; a 35 mm-equivalent focal length in "
               "mm), got ", focal_35mm);
}

std::string DemoResult::timing_summary() const {
  const double t = times.total();
  return str_cat(
      usable, " image(s) in ", fmt::format("{:.2f}", wall_seconds), " s (",
      fmt::format("{:.2f}", wall_seconds > 0 ? usable / wall_seconds : 0.0), " images/s): decode ",
      fmt::format("{:.3f}", times.decode), " s, front end ", fmt::format("{:.3f}", times.front_end),
      " s, network ", fmt::format("{:.3f}", times.network), " s, ",
      times.refine > 0 ? fmt::format("refinement {:.3f} s, ", times.refine) : std::string(),
      "uncertainty ",
      fmt::format("{:.3f}", times.uncertainty), " s, outputs ",
      fmt::format("{:.3f}", times.outputs), " s (stages ", fmt::format("{:.2f}", t), " s)");
}

namespace {

// One answer for one image: the network's, or the refined one. The
// parameters stay tensors (one row each, CPU float32), as the network or the
// refinement gave them; they become numbers only in results.json.
struct Estimate {
  at::Tensor pose_mean, pose_var;    // [1,69] θ and σ²θ
  at::Tensor shape_mean, shape_var;  // [1,NB] β and σ²β
  at::Tensor orient, rotmat;         // [1,3] γ (body frame) and [1,3,3] its rotation
  at::Tensor cam;                    // [1,3] weak-perspective (s, tx, ty)
  // The pinhole the refinement fitted through (DemoOptions::focal_35mm):
  // [3] (1/f, cx, cy), crop-normalised (refine::Target); undefined: weak perspective.
  at::Tensor lens;
  std::vector<float> vertices;       // [V,3] mean-parameter posed mesh, body frame
  // With a lens: those vertices moved so that their weak projection through
  // cam is the pinhole's (through_lens), for the overlay; empty otherwise.
  std::vector<float> overlay_vertices;
  FitMeasure fit;                    // of that mesh to the proxy
  std::vector<float> uncertainty;    // [V] metres
  double unc_mean_cm = 0, unc_max_cm = 0;
};

// Where a photo's focal length for the refinement came from.
enum class FocalSource { kNone, kOption, kExif };
const char* focal_source_name(FocalSource s) {
  switch (s) {
    case FocalSource::kOption: return "option";
    case FocalSource::kExif: return "exif";
    case FocalSource::kNone: break;
  }
  return "none";
}

struct Record {
  std::string path, stem;
  int width = 0, height = 0;  // decoded photo
  // 35 mm-equivalent focal length the refinement projects through (0: weak
  // perspective): DemoOptions::focal_35mm, or the photo's EXIF one.
  double focal_35mm = 0;
  FocalSource focal_source = FocalSource::kNone;
  io::ExifCamera exif;        // as read from the file
  cv::Mat photo;              // downscaled for pictures
  double photo_scale = 1;     // picture pixels per photo pixel
  encoding::Proxy proxy;
  Estimate net;                // the network's answer
  Estimate ref;                // refined (options.refine; the network's where it was kept)
  refine::ImageReport report;  // how refinement went
  double chi2 = std::nan("");  // outlier test against the others (NaN: single image)
  bool outlier = false, fused = true;
};

std::vector<float> to_vec(const at::Tensor& t) {
  auto c = t.detach().to(torch::kCPU, torch::kFloat32).contiguous();
  return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
}

nlohmann::json json_array(const std::vector<float>& v) {
  std::vector<double> a;
  a.reserve(v.size());
  for (float x : v) a.push_back(std::isfinite(x) ? double(x) : 0.0);
  return nlohmann::json(std::move(a));
}

// Mean distance of each vertex from its mean over the samples: [S,V,3] -> [V].
at::Tensor per_vertex_uncertainty(const at::Tensor& samples) {
  const auto mean = samples.mean(0, true);
  return (samples - mean).norm(2, -1).mean(0);
}

at::Tensor row_tensor(const std::vector<float>& v) {
  return torch::from_blob(const_cast<float*>(v.data()), {1, int64_t(v.size())}, torch::kFloat32)
      .clone();
}

// Row i of a batch as a one-row CPU float32 tensor.
at::Tensor row_of(const at::Tensor& t, int64_t i) {
  return t.slice(0, i, i + 1).to(torch::kCPU, torch::kFloat32).contiguous();
}

// Row i of batched distributions and rotation matrices [N,3,3] as an estimate.
Estimate estimate_of(const model::Distributions& d, const at::Tensor& rotmat, int64_t i) {
  Estimate e;
  e.pose_mean = row_of(d.pose_mean, i);
  e.pose_var = row_of(d.pose_var, i);
  e.shape_mean = row_of(d.shape_mean, i);
  e.shape_var = row_of(d.shape_var, i);
  e.orient = row_of(d.global_orient, i);
  e.rotmat = row_of(rotmat, i);
  e.cam = row_of(d.cam, i);
  return e;
}

// Body-frame points [M,3] as the orthographic pictures and the fit measure
// must see them: unchanged for the weak-perspective camera, moved so that
// their weak projection through e.cam is e.lens's pinhole one
// (geometry::weak_equivalent_points) otherwise.
at::Tensor through_lens(const at::Tensor& points_body, const Estimate& e) {
  if (!e.lens.defined()) return points_body;
  const auto flip = torch::tensor({1.f, -1.f, -1.f});  // body <-> camera frame
  const auto q = geometry::weak_equivalent_points((points_body * flip).unsqueeze(0), e.cam,
                                                  e.lens.slice(0, 0, 1),
                                                  e.lens.slice(0, 1, 3).unsqueeze(0));
  return (q[0] * flip).contiguous();
}

// The mean-parameter mesh of `e`, its fit to the proxy (what a user reads to
// decide whether to trust the result), and the per-vertex uncertainty: S
// samples of (θ, β) through the body model, mean distance of each vertex from
// the sample mean (supplementary, "Uncertainty Visualisation").
void pose_estimate(Estimate& e, body::BodyModelImpl& body, const at::Tensor& faces,
                   const encoding::Proxy& proxy, int S, at::Generator& gen) {
  const auto mean_out = body.forward(e.shape_mean, e.pose_mean, e.orient);
  e.vertices = to_vec(mean_out.vertices[0]);
  const auto seen = through_lens(mean_out.vertices[0], e);
  if (e.lens.defined()) e.overlay_vertices = to_vec(seen);
  e.fit = fit_measure(mean_out.coco_joints.defined() ? through_lens(mean_out.coco_joints[0], e)
                                                    : at::Tensor(),
                      seen, faces, e.cam.view({3}), proxy);
  const auto pose_s = model::sample_gaussian(e.pose_mean, e.pose_var.log(), S, gen).view({S, -1});
  const auto shape_s =
      model::sample_gaussian(e.shape_mean, e.shape_var.log(), S, gen).view({S, -1});
  const auto vs = body.forward(shape_s, pose_s, e.orient.expand({S, 3}).contiguous()).vertices;
  const auto u = per_vertex_uncertainty(vs);
  e.uncertainty = to_vec(u);
  e.unc_mean_cm = 100 * u.mean().item<double>();
  e.unc_max_cm = 100 * u.max().item<double>();
}

nlohmann::json finite_or_null(double x) {
  return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr);
}

nlohmann::json fit_json(const FitMeasure& f) {
  nlohmann::json j;
  j["joint_distance"] = finite_or_null(f.joint_distance);
  j["joint_count"] = f.joint_count;
  j["silhouette_iou"] = finite_or_null(f.silhouette_iou);
  return j;
}

// One line for index.html; "n/a" where a figure is undefined.
std::string fit_text(const FitMeasure& f) {
  auto fmt3 = [](double x) { return std::isfinite(x) ? fmt::format("{:.3f}", x) : "n/a"; };
  return "joint distance " + fmt3(f.joint_distance) + " of the crop side (" +
         std::to_string(f.joint_count) + " detected joints), silhouette IoU " +
         fmt3(f.silhouette_iou);
}

std::string html_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else if (c == '"')
      o += "&quot;";
    else
      o += c;
  }
  return o;
}

std::string unique_stem(const std::string& path, std::map<std::string, int>& used) {
  std::string stem = fs::path(path).stem().string();
  for (char& c : stem)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.')) c = '_';
  if (stem.empty()) stem = "image";
  const int n = used[stem]++;
  return n == 0 ? stem : str_cat(stem, "_", n + 1);
}

// Two renders (front as the camera sees it, and the side) of one body-frame
// mesh with the same scale, each fitted and centred.
// A posed mesh is in the camera-aligned body frame, so its front view is the
// camera's view.
std::vector<cv::Mat> front_and_side(const std::vector<float>& vb, const std::vector<int32_t>& faces,
                                    int size, const MeshStyle& style) {
  const int64_t nv = int64_t(vb.size() / 3), nf = int64_t(faces.size() / 3);
  const auto front = body_to_camera(vb.data(), nv, 0), side = body_to_camera(vb.data(), nv, 90);
  auto fv = fit_view(front.data(), nv, size, size), sv = fit_view(side.data(), nv, size, size);
  const double k = std::min(fv.k, sv.k);
  auto rescale = [k](OrthoView v) {
    const double cu = (0.5 * v.width - v.u0) / v.k, cv = (0.5 * v.height - v.v0) / v.k;
    v.k = k;
    v.u0 = 0.5 * v.width - k * cu;
    v.v0 = 0.5 * v.height - k * cv;
    return v;
  };
  return {render_mesh(rescale(fv), front.data(), nv, faces.data(), nf, style),
          render_mesh(rescale(sv), side.data(), nv, faces.data(), nf, style)};
}

// A T-pose shape's files: out_dir/<mesh_stem>.obj|.ply and the front and side
// renders out_dir/<png_stem>_front.png, _side.png.
void write_shape(const std::string& out_dir, const std::string& mesh_stem,
                 const std::string& png_stem, const std::vector<float>& vertices,
                 const std::vector<int32_t>& faces, int view_size, const MeshStyle& skin,
                 const std::string& comment) {
  const io::MeshView mv{vertices.data(), int64_t(vertices.size() / 3), faces.data(),
                        int64_t(faces.size() / 3), nullptr};
  io::save_obj(out_dir + "/" + mesh_stem + ".obj", mv, comment);
  io::save_ply(out_dir + "/" + mesh_stem + ".ply", mv, comment);
  const auto views = front_and_side(vertices, faces, view_size, skin);
  io::save_png(out_dir + "/" + png_stem + "_front.png", views[0]);
  io::save_png(out_dir + "/" + png_stem + "_side.png", views[1]);
}

// What the per-image pictures and files need besides the estimate.
struct Pictures {
  std::string out_dir;
  const std::vector<int32_t>* faces = nullptr;
  int64_t nv = 0, nf = 0;
  MeshStyle skin;
  double overlay_opacity = 0.7, uncertainty_max_cm = 0;
};

// One estimate's pictures and mesh files, and its keys in `j`:
//   images/<stem><tag>_mesh.png         mean mesh over the photo (its camera)
//   images/<stem><tag>_uncertainty.png  per-vertex uncertainty, colour bar in cm
//   meshes/<stem><mesh>.obj|.ply        <mesh> = "_posed" for the network ("" tag),
//                                       "_refined" for the refined one
void write_estimate(const Record& r, const Estimate& e, const std::string& tag, const Pictures& p,
                    nlohmann::json& j) {
  const auto& faces = *p.faces;
  // Mean mesh over the photo through the estimate's camera (a pinhole's
  // image moved for the orthographic render, through_lens).
  const auto vc = camera_from_body(
      e.overlay_vertices.empty() ? e.vertices.data() : e.overlay_vertices.data(), p.nv);
  const auto cam = to_vec(e.cam);
  const auto view =
      weak_perspective_view(cam.data(), r.proxy.crop, r.photo_scale, r.photo.cols, r.photo.rows);
  MeshStyle over = p.skin;
  over.opacity = float(p.overlay_opacity);
  const cv::Mat photo = r.photo.isContinuous() ? r.photo : r.photo.clone();
  const std::string mesh_png = "images/" + r.stem + tag + "_mesh.png";
  const std::string unc_png = "images/" + r.stem + tag + "_uncertainty.png";
  const std::string mesh_stem = "meshes/" + r.stem + (tag.empty() ? "_posed" : tag);
  const std::string& root = p.out_dir;
  io::save_png(root + "/" + mesh_png,
               hconcat({photo, render_mesh(view, vc.data(), p.nv, faces.data(), p.nf, over, photo)}));
  // Uncertainty: the camera view and the side, coloured, with a colour bar in cm.
  std::vector<float> cm(e.uncertainty.size());
  for (size_t v = 0; v < cm.size(); ++v) cm[v] = 100 * e.uncertainty[v];
  const double vmax = p.uncertainty_max_cm > 0 ? p.uncertainty_max_cm : nice_ceiling(e.unc_max_cm);
  const auto colours = colour_map(cm, vmax);
  MeshStyle unc;
  unc.vertex_rgb = colours.data();
  const auto views = front_and_side(e.vertices, faces, 384, unc);
  io::save_png(root + "/" + unc_png, with_colour_bar(hconcat({views[0], views[1]}), vmax, "cm"));
  // Posed mesh files.
  const io::MeshView mv{e.vertices.data(), p.nv, faces.data(), p.nf, nullptr};
  const std::string comment = std::string("mshape demo: ") +
                              (tag.empty() ? "mean posed mesh of " : "refined posed mesh of ") +
                              r.path;
  io::save_obj(root + "/" + mesh_stem + ".obj", mv, comment);
  io::save_ply(root + "/" + mesh_stem + ".ply", mv, comment);

  j["pose_mean"] = json_array(to_vec(e.pose_mean));
  j["pose_var"] = json_array(to_vec(e.pose_var));
  j["shape_mean"] = json_array(to_vec(e.shape_mean));
  j["shape_var"] = json_array(to_vec(e.shape_var));
  j["global_orient"] = json_array(to_vec(e.orient));
  j["global_rotmat"] = json_array(to_vec(e.rotmat));
  j["camera"] = json_array(to_vec(e.cam));
  if (e.lens.defined()) {
    const auto l = to_vec(e.lens);
    j["pinhole"]["focal_crop"] = 1.0 / l[0];  // normalised crop coordinates, refine::Target
    j["pinhole"]["principal_crop"] = json_array({l[1], l[2]});
  }
  j["uncertainty_mean_cm"] = e.unc_mean_cm;
  j["uncertainty_max_cm"] = e.unc_max_cm;
  j["fit"] = fit_json(e.fit);
  j["files"]["mesh"] = mesh_png;
  j["files"]["uncertainty"] = unc_png;
  j["files"]["obj"] = mesh_stem + ".obj";
  j["files"]["ply"] = mesh_stem + ".ply";
}

// What the stages of run_demo hand on to each other.
struct Group {
  std::vector<Record> recs;  // the usable images, in input order
  int64_t nb = 0;            // shape coefficients
  // The network's answers for all of recs, CPU float32 ([N,...]).
  model::Distributions net;
  at::Tensor net_rotmat;  // [N,3,3]
  // The fused shape: both combinations of the fused images, the one chosen,
  // its T-pose mesh and per-vertex uncertainty.
  model::ShapeGaussian pc, mc;
  at::Tensor fused_tpose_vertices, fused_tpose_joints;  // [V,3], [J,3]
  std::vector<float> tpose_v, tpose_unc;
  // The refined fused shape (options.refine).
  std::vector<float> ref_tpose_v, ref_tpose_unc;
};

// 1-2. Decode and front end, one image at a time (photos are kept only as
// downscaled copies for the pictures). Skipped images go into res.skipped.
std::vector<Record> read_inputs(const std::vector<std::string>& inputs, const DemoOptions& opt,
                                const ProxyFn& front_end, DemoResult& res) {
  auto skip = [&](const std::string& path, const std::string& why) {
    spdlog::warn("skipping {}", why.rfind(path, 0) == 0 ? why : path + ": " + why);
    res.skipped.emplace_back(path, why);
  };
  std::vector<std::string> problems;
  const auto paths = list_inputs(inputs, &problems);
  for (const auto& p : problems) {
    spdlog::warn("skipping {}", p);
    res.skipped.emplace_back(p.substr(0, p.find(": ")), p);
  }
  res.inputs = int(paths.size());
  std::vector<Record> recs;
  std::map<std::string, int> stems;
  for (const auto& path : paths) {
    Timer t0;
    InputImage img;
    std::string why;
    const bool ok = load_input_image(path, opt.images, &img, &why);
    res.times.decode += t0.seconds();
    if (!ok) {
      skip(path, why);
      continue;
    }
    t0.reset();
    Record r;
    bool found = false;
    try {
      found = front_end(img.rgb, path, &r.proxy, &why);
      if (found && (r.proxy.resolution <= 0 ||
                    r.proxy.data.size() != size_t(encoding::kNumChannels) * r.proxy.resolution *
                                               r.proxy.resolution))
        fail("front end returned a malformed proxy");
      if (found && !recs.empty() && r.proxy.resolution != recs.front().proxy.resolution)
        fail("front end changed the proxy resolution");
    } catch (const std::exception& e) {
      found = false;
      why = e.what();
    }
    res.times.front_end += t0.seconds();
    if (!found) {
      skip(path, why.empty() ? "no person found" : why);
      continue;
    }
    t0.reset();
    r.path = path;
    r.stem = unique_stem(path, stems);
    r.width = img.rgb.cols;
    r.height = img.rgb.rows;
    r.exif = img.exif;
    if (opt.focal_from_exif && img.exif.focal_35mm > 0) {
      r.focal_35mm = img.exif.focal_35mm;
      r.focal_source = FocalSource::kExif;
    } else if (opt.focal_35mm > 0) {
      r.focal_35mm = opt.focal_35mm;
      r.focal_source = FocalSource::kOption;
    }
    if (opt.focal_from_exif && r.focal_source != FocalSource::kExif)
      spdlog::info("{}: no EXIF FocalLengthIn35mmFilm{}; refined through {}", path,
                   img.exif.focal_mm > 0
                       ? fmt::format(" (FocalLength {:.3g} mm, but the sensor size is unknown)",
                                     img.exif.focal_mm)
                       : std::string(),
                   r.focal_35mm > 0 ? fmt::format("focal_35mm {:g} mm", r.focal_35mm)
                                    : std::string("the weak-perspective camera"));
    r.photo_scale = std::min(1.0, double(opt.max_output_side) / std::max(r.width, r.height));
    if (r.photo_scale < 1)
      cv::resize(img.rgb, r.photo,
                 cv::Size(std::max(1, int(std::lround(r.width * r.photo_scale))),
                          std::max(1, int(std::lround(r.height * r.photo_scale)))),
                 0, 0, cv::INTER_AREA);
    else
      r.photo = img.rgb;
    res.times.decode += t0.seconds();
    recs.push_back(std::move(r));
  }
  return recs;
}

// 3. The network on every proxy (the predictor batches and averages its test-time views).
void run_network(Group& g, const PredictFn& predict, body::BodyModelImpl& body, DemoResult& res) {
  const Timer t0;
  std::vector<encoding::Proxy> proxies;
  for (const auto& r : g.recs) proxies.push_back(r.proxy);
  const int64_t N = int64_t(g.recs.size());
  const auto pred = predict(encoding::stack_proxies(proxies));
  MSHAPE_CHECK(pred.pose_mean.defined() && pred.pose_mean.size(0) == N,
               "demo: the predictor returned ", pred.pose_mean.defined() ? pred.pose_mean.size(0) : 0,
               " rows for ", N, " proxies");
  const auto cpu = [](const at::Tensor& t) { return t.to(torch::kCPU, torch::kFloat32); };
  g.net.pose_mean = cpu(pred.pose_mean);
  g.net.pose_var = cpu(pred.pose_var());
  g.net.shape_mean = cpu(pred.shape_mean);
  g.net.shape_var = cpu(pred.shape_var());
  g.net.global_orient = cpu(pred.global_orient());
  g.net.cam = cpu(pred.cam);
  g.net_rotmat = cpu(pred.global_rotmat);
  for (int64_t i = 0; i < N; ++i) g.recs[size_t(i)].net = estimate_of(g.net, g.net_rotmat, i);
  g.nb = g.net.shape_mean.size(1);
  MSHAPE_CHECK(g.nb == body.num_betas(), "demo: the network predicts ", g.nb,
               " shape coefficients but the body model uses ", body.num_betas());
  res.times.network += t0.seconds();
}

// Outlier views, before fusion: a different person or a bad detection in
// one photo would otherwise pull the product towards it with full weight.
// Returns the rows to fuse.
std::vector<int64_t> flag_outliers(Group& g, const DemoOptions& opt, DemoResult& res) {
  const int64_t N = int64_t(g.recs.size());
  const auto outl = model::flag_outliers(g.net.shape_mean, g.net.shape_var, opt.outlier_threshold);
  std::vector<int64_t> fuse_idx;
  for (int64_t i = 0; i < N; ++i) {
    auto& r = g.recs[size_t(i)];
    r.chi2 = outl.chi2[i].item<double>();
    r.outlier = outl.outlier[i].item<bool>();
    r.fused = !r.outlier || opt.keep_outliers;
    res.outlier_chi2.push_back(r.chi2);
    if (r.outlier) {
      res.outliers.push_back(r.path);
      spdlog::warn("{}: its shape disagrees with the rest of the group (chi2 {:.1f} > {:.1f}): {}",
                   r.path, r.chi2, opt.outlier_threshold,
                   opt.keep_outliers ? "kept in the fused shape (demo.keep_outliers)"
                                     : "left out of the fused shape");
    }
    if (r.fused) fuse_idx.push_back(i);
  }
  res.inconsistent = outl.inconsistent;
  if (outl.inconsistent)
    spdlog::warn("the shapes of the {} image(s) kept disagree (chi2 above {:.1f}){}",
                 N - outl.num_outliers(), opt.outlier_threshold,
                 N == 2 ? ": two images cannot say which one is odd, both are used" : "");
  res.fused = int(fuse_idx.size());
  return fuse_idx;
}

// Tape measurements on a zero-pose mesh (REFERENCE.md, Metrics); a mesh they
// cannot be taken on gives a warning and none.
body::TapeMeasurements measure(const at::Tensor& vertices, const at::Tensor& joints,
                               const std::vector<int32_t>& faces, double height_cm) {
  const int64_t nv = vertices.size(0), nf = int64_t(faces.size() / 3);
  const auto V64 = vertices.to(torch::kFloat64).contiguous();
  const auto J64 = joints.to(torch::kFloat64).contiguous();
  Eigen::MatrixXd V = Eigen::Map<const Eigen::Matrix<double, -1, 3, Eigen::RowMajor>>(
      V64.data_ptr<double>(), nv, 3);
  Eigen::MatrixXd J = Eigen::Map<const Eigen::Matrix<double, -1, 3, Eigen::RowMajor>>(
      J64.data_ptr<double>(), J64.size(0), 3);
  Eigen::MatrixXi F(nf, 3);
  for (int64_t i = 0; i < nf; ++i)
    for (int c = 0; c < 3; ++c) F(i, c) = faces[size_t(3 * i + c)];
  body::TapeOptions topt;
  topt.height_cm = height_cm;
  try {
    return body::tape_measurements(V, F, J, topt);
  } catch (const std::exception& e) {
    spdlog::warn("tape measurements not available: {}", e.what());
  }
  return {};
}

// 4. Meshes and uncertainty: S samples of (θ, β) per image through the body
// model, mean distance of each vertex from the sample mean (supplementary,
// "Uncertainty Visualisation"); then the group's shape (Eqn. 4, or the plain
// mean as the baseline) from the images the outlier test kept, its T-pose
// mesh, uncertainty and tape measurements.
void fuse_group(Group& g, const DemoOptions& opt, double shape_prior_var,
                body::BodyModelImpl& body, const at::Tensor& faces_t,
                const std::vector<int32_t>& faces, at::Generator& gen, DemoResult& res) {
  const Timer t0;
  const int S = opt.uncertainty_samples;
  for (auto& r : g.recs) {
    pose_estimate(r.net, body, faces_t, r.proxy, S, gen);
    res.fit.push_back(r.net.fit);
  }
  res.fit_mean = mean_fit(res.fit);
  const auto fidx = torch::tensor(flag_outliers(g, opt, res), torch::kInt64);
  const auto fmeans = g.net.shape_mean.index_select(0, fidx),
             fvars = g.net.shape_var.index_select(0, fidx);
  g.pc = model::combine_product_of_gaussians(fmeans, fvars);
  g.mc = model::combine_mean(fmeans, fvars);
  // pc_prior: the paper's derivation before its uniform-prior step (model/combine.h).
  const auto fused = model::combine_shapes(opt.combine, fmeans, fvars, shape_prior_var);
  res.fused_shape_mean = to_vec(fused.mean);
  res.fused_shape_var = to_vec(fused.var);
  const auto fused_m = fused.mean.to(torch::kFloat32).view({1, g.nb});
  const auto tp = body.tpose(fused_m);
  g.tpose_v = to_vec(tp.vertices[0]);
  const auto shape_samples =
      model::sample_gaussian(fused_m, fused.var.to(torch::kFloat32).view({1, g.nb}).log(), S, gen)
          .view({S, g.nb});
  g.tpose_unc = to_vec(per_vertex_uncertainty(body.tpose(shape_samples).vertices));
  res.measurements = measure(tp.vertices[0], tp.joints[0], faces, opt.height_cm);
  res.times.uncertainty += t0.seconds();
}

// 4b. Refinement (refine/refine.h): the fused images share one β, whose
// prior is fused by opt.combine as the network's answer was; an
// outlier (another person, a bad detection) is refined on its own. Its
// samples use a generator of their own, so the network's pictures are the
// same with refinement on or off.
void refine_group(Group& g, const DemoOptions& opt, double shape_prior_var,
                  body::BodyModelImpl& body, const at::Tensor& faces_t, DemoResult& res) {
  Timer t0;
  const int64_t N = int64_t(g.recs.size());
  const int S = opt.uncertainty_samples;
  std::vector<refine::Target> targets;
  std::vector<int64_t> group_of;
  for (int64_t i = 0; i < N; ++i) {
    const Record& r = g.recs[size_t(i)];
    refine::Target t = refine::target_from_proxy(r.proxy);
    if (r.focal_35mm > 0) {
      // The photo's pinhole in the crop's normalised frame (n = 2u'/R − 1,
      // u' = scale·u + offset): focal 2·f·scale/R, the photo's centre.
      const auto& c = r.proxy.crop;
      const double f_px = r.focal_35mm / 36.0 * std::max(r.width, r.height);
      t.focal = 2.0 * f_px * c.scale / c.resolution;
      t.principal = {2.0 * (0.5 * r.width * c.scale + c.offset_x) / c.resolution - 1.0,
                     2.0 * (0.5 * r.height * c.scale + c.offset_y) / c.resolution - 1.0};
    }
    targets.push_back(std::move(t));
    group_of.push_back(r.fused ? 0 : i + 1);
  }
  // The fused images' β prior is fused as the network's answer was (combine).
  const auto rr = refine::refine_group(body, g.net, targets, group_of, opt.refinement,
                                       opt.combine, shape_prior_var);
  res.refine_steps = rr.steps;
  res.times.refine += t0.seconds();
  t0.reset();
  auto gen_ref = at::make_generator<at::CPUGeneratorImpl>(uint64_t(opt.seed) + 1);
  const auto rot = geometry::axis_angle_to_matrix(rr.refined.global_orient);
  for (int64_t i = 0; i < N; ++i) {
    auto& r = g.recs[size_t(i)];
    r.report = rr.images[size_t(i)];
    if (r.report.status != refine::RefineStatus::kRefined) {
      r.ref = r.net;
      spdlog::info("{}: not refined ({}): {}", r.path, refine::status_name(r.report.status),
                   r.report.reason);
    } else {
      r.ref = estimate_of(rr.refined, rot, i);
      const auto& t = targets[size_t(i)];
      if (t.focal > 0)
        r.ref.lens = torch::tensor({float(1.0 / t.focal), float(t.principal[0]),
                                    float(t.principal[1])});
      pose_estimate(r.ref, body, faces_t, r.proxy, S, gen_ref);
    }
    res.refined_fit.push_back(r.ref.fit);
    res.refine_reports.push_back(r.report);
  }
  res.refined_fit_mean = mean_fit(res.refined_fit);
  // The refined fused shape: the fused images' shared β (every refined fused
  // image carries it); the network's fused shape when none was refined.
  res.refined_shape_mean = res.fused_shape_mean;
  res.refined_shape_var = res.fused_shape_var;
  for (const auto& r : g.recs)
    if (r.fused && r.report.status == refine::RefineStatus::kRefined) {
      res.refined_shape_mean = to_vec(r.ref.shape_mean);
      res.refined_shape_var = to_vec(r.ref.shape_var);
      break;
    }
  const auto rm = row_tensor(res.refined_shape_mean);
  g.ref_tpose_v = to_vec(body.tpose(rm).vertices[0]);
  const auto rs = model::sample_gaussian(rm, row_tensor(res.refined_shape_var).log(), S, gen_ref)
                      .view({S, g.nb});
  g.ref_tpose_unc = to_vec(per_vertex_uncertainty(body.tpose(rs).vertices));
  spdlog::info("refinement: {} step(s) in {:.2f} s; joint distance {:.3f} -> {:.3f}, IoU {:.3f} -> {:.3f}",
               rr.steps, rr.seconds, res.fit_mean.joint_distance,
               res.refined_fit_mean.joint_distance, res.fit_mean.silhouette_iou,
               res.refined_fit_mean.silhouette_iou);
  res.times.uncertainty += t0.seconds();
}

// 5a. Per image: the proxy picture, both estimates' pictures and meshes, and
// their entries of results.json "images".
nlohmann::json write_images(const Group& g, const DemoOptions& opt, const Pictures& pics) {
  nlohmann::json images_json = nlohmann::json::array();
  for (const auto& r : g.recs) {
    io::save_png(pics.out_dir + "/images/" + r.stem + "_proxy.png", proxy_picture(r.proxy, 256));
    nlohmann::json j;
    j["path"] = r.path;
    j["stem"] = r.stem;
    j["width"] = r.width;
    j["height"] = r.height;
    // The camera refinement assumed (DemoOptions::focal_35mm / focal_from_exif).
    j["focal_35mm"] = r.focal_35mm > 0 ? nlohmann::json(r.focal_35mm) : nlohmann::json(nullptr);
    j["focal_source"] = focal_source_name(r.focal_source);
    if (r.exif.focal_35mm > 0) j["exif"]["focal_35mm"] = r.exif.focal_35mm;
    if (r.exif.focal_mm > 0) j["exif"]["focal_mm"] = r.exif.focal_mm;
    j["crop"]["scale"] = r.proxy.crop.scale;
    j["crop"]["offset_x"] = r.proxy.crop.offset_x;
    j["crop"]["offset_y"] = r.proxy.crop.offset_y;
    j["crop"]["resolution"] = r.proxy.crop.resolution;
    j["joints2d_crop"] =
        json_array(std::vector<float>(r.proxy.joints.begin(), r.proxy.joints.end()));
    j["joint_confidence"] =
        json_array(std::vector<float>(r.proxy.confidence.begin(), r.proxy.confidence.end()));
    std::vector<float> vis(r.proxy.visible.begin(), r.proxy.visible.end());
    j["joint_visible"] = json_array(vis);
    write_estimate(r, r.net, "", pics, j);
    j["outlier"] = r.outlier;
    j["outlier_chi2"] = std::isfinite(r.chi2) ? nlohmann::json(r.chi2) : nlohmann::json(nullptr);
    j["fused"] = r.fused;
    j["files"]["proxy"] = "images/" + r.stem + "_proxy.png";
    if (opt.refine) {
      nlohmann::json rj;
      rj["status"] = refine::status_name(r.report.status);
      rj["reason"] = r.report.reason;
      rj["joints_used"] = r.report.joints_used;
      rj["energy_before"] = finite_or_null(r.report.energy_before);
      rj["energy_after"] = finite_or_null(r.report.energy_after);
      rj["temperature"] = r.report.temperature;  // > 1: a tempered second fit (refine.h)
      write_estimate(r, r.ref, "_refined", pics, rj);
      rj["fit_before"] = fit_json(r.net.fit);
      j["refined"] = rj;
    }
    images_json.push_back(j);
  }
  return images_json;
}

// 5b. The group shape's files and renders (and the refined one's).
void write_group_shapes(const Group& g, const DemoOptions& opt, const std::vector<int32_t>& faces,
                        const std::string& out_dir, const MeshStyle& skin) {
  write_shape(out_dir, "shape_tpose", "shape", g.tpose_v, faces, opt.view_size, skin,
              str_cat("mshape demo: fused shape (", enum_name(opt.combine), ") in the T-pose"));
  std::vector<float> cm(g.tpose_unc.size());
  double mx = 0;
  for (size_t v = 0; v < cm.size(); ++v) mx = std::max(mx, double(cm[v] = 100 * g.tpose_unc[v]));
  const double vmax = opt.uncertainty_max_cm > 0 ? opt.uncertainty_max_cm : nice_ceiling(mx);
  const auto colours = colour_map(cm, vmax);
  MeshStyle unc;
  unc.vertex_rgb = colours.data();
  const auto uviews = front_and_side(g.tpose_v, faces, opt.view_size, unc);
  io::save_png(out_dir + "/shape_uncertainty.png",
               with_colour_bar(hconcat({uviews[0], uviews[1]}), vmax, "cm"));
  if (opt.refine)
    write_shape(out_dir, "shape_tpose_refined", "shape_refined", g.ref_tpose_v, faces,
                opt.view_size, skin, "mshape demo: refined fused shape in the T-pose");
}

// 5c. results.json's group-level entries (the images, the timings' last
// figures and the header are added by the caller).
nlohmann::json group_json(const Group& g, const DemoOptions& opt, const DemoResult& res) {
  nlohmann::json root;
  nlohmann::json sk = nlohmann::json::array();
  for (const auto& [p, why] : res.skipped) {
    nlohmann::json s;
    s["path"] = p;
    s["reason"] = why;
    sk.push_back(s);
  }
  root["skipped"] = nlohmann::json(std::move(sk));
  root["shape"]["combination"] = std::string(enum_name(opt.combine));
  root["shape"]["mean"] = json_array(res.fused_shape_mean);
  root["shape"]["var"] = json_array(res.fused_shape_var);
  root["shape"]["pc_mean"] = json_array(to_vec(g.pc.mean));
  root["shape"]["pc_var"] = json_array(to_vec(g.pc.var));
  root["shape"]["mean_of_means"] = json_array(to_vec(g.mc.mean));
  root["shape"]["fused_images"] = res.fused;
  root["shape"]["files"]["obj"] = "shape_tpose.obj";
  root["shape"]["files"]["ply"] = "shape_tpose.ply";
  root["fit"] = fit_json(res.fit_mean);
  root["outlier_test"]["threshold"] = opt.outlier_threshold;
  root["outlier_test"]["dof"] = g.nb;
  root["outlier_test"]["keep_outliers"] = opt.keep_outliers;
  root["outlier_test"]["inconsistent"] = res.inconsistent;
  {
    nlohmann::json fl = nlohmann::json::array();
    for (const auto& p : res.outliers) fl.emplace_back(p);
    root["outlier_test"]["outliers"] = nlohmann::json(std::move(fl));
  }
  for (const auto& [k, v] : res.measurements.named()) root["measurements"][k] = v;
  root["measurements"]["mesh_height_cm"] = res.measurements.mesh_height_cm;
  root["measurements"]["scale"] = res.measurements.scale;
  root["measurements"]["scaled_to_height"] = opt.height_cm > 0;
  root["timings_s"]["decode"] = res.times.decode;
  root["timings_s"]["front_end"] = res.times.front_end;
  root["timings_s"]["network"] = res.times.network;
  root["timings_s"]["uncertainty"] = res.times.uncertainty;
  if (opt.refine) {
    root["timings_s"]["refine"] = res.times.refine;
    nlohmann::json rj;
    rj["fit"] = fit_json(res.refined_fit_mean);
    rj["fit_before"] = fit_json(res.fit_mean);
    rj["steps"] = res.refine_steps;
    rj["shape"]["mean"] = json_array(res.refined_shape_mean);
    rj["shape"]["var"] = json_array(res.refined_shape_var);
    rj["shape"]["files"]["obj"] = "shape_tpose_refined.obj";
    rj["shape"]["files"]["ply"] = "shape_tpose_refined.ply";
    std::map<std::string, int> counts;
    for (const auto& rep : res.refine_reports) ++counts[refine::status_name(rep.status)];
    for (const auto& [k, n] : counts) rj["status_counts"][k] = n;
    rj["posterior"] = "diagonal Laplace (Gauss-Newton curvature of the 2D joint term + prior)";
    root["refined"] = rj;
  }
  return root;
}

// 5d. The 3D viewer's files (demo/viewer.h): the fused shape and every posed
// mesh, network and refined, coloured by their uncertainty. Returns the
// index.html block (or the note saying why there is none).
std::string write_viewer_files(const Group& g, const DemoOptions& opt,
                               const std::vector<int32_t>& faces, const std::string& out_dir) {
  std::vector<ViewerMesh> meshes;
  meshes.push_back({"fused shape (T-pose)", MeshVariant::kNetwork, g.tpose_v, g.tpose_unc});
  for (const auto& r : g.recs)
    meshes.push_back({r.stem + " posed", MeshVariant::kNetwork, r.net.vertices, r.net.uncertainty});
  if (opt.refine) {
    meshes.push_back({"fused shape (T-pose)", MeshVariant::kRefined, g.ref_tpose_v, g.ref_tpose_unc});
    for (const auto& r : g.recs)
      meshes.push_back({r.stem + " posed", MeshVariant::kRefined, r.ref.vertices, r.ref.uncertainty});
  }
  std::string why;
  bool ok = false;
  try {
    ok = write_viewer(out_dir, meshes, faces, opt.viewer, &why);
  } catch (const std::exception& e) {
    why = e.what();
    spdlog::warn("3D viewer not written: {}", why);
  }
  return ok ? viewer_html_block() : viewer_missing_html(why);
}

// 5e. index.html's per-image section.
std::string image_html(const Record& r, const DemoOptions& opt) {
  std::string h = "<h3>" + html_escape(r.path) + "</h3>\n<div class=\"row\"><img src=\"images/" +
                  r.stem + "_proxy.png\"><img src=\"images/" + r.stem +
                  "_mesh.png\"><img src=\"images/" + r.stem +
                  "_uncertainty.png\"></div>\n<p>Posed mesh: <a href=\"meshes/" + r.stem +
                  "_posed.obj\">OBJ</a>, <a href=\"meshes/" + r.stem +
                  "_posed.ply\">PLY</a>; mean vertex " +
                  fmt::format("uncertainty {:.2f} cm (max {:.2f} cm)", r.net.unc_mean_cm,
                              r.net.unc_max_cm) +
                  "</p>\n<p>Fit: " + fit_text(r.net.fit) + "</p>\n";
  if (opt.refine)
    h += "<p><b>Refined</b> (" + std::string(refine::status_name(r.report.status)) +
         (r.report.reason.empty() ? std::string() : ": " + html_escape(r.report.reason)) +
         ")</p>\n<div class=\"row\"><img src=\"images/" + r.stem +
         "_refined_mesh.png\"><img src=\"images/" + r.stem +
         "_refined_uncertainty.png\"></div>\n<p>Refined mesh: <a href=\"meshes/" + r.stem +
         "_refined.obj\">OBJ</a>, <a href=\"meshes/" + r.stem + "_refined.ply\">PLY</a>; fit: " +
         fit_text(r.ref.fit) + "</p>\n";
  if (std::isfinite(r.chi2))
    h += fmt::format(
        "<p>Shape consistency with the other images: &chi;&sup2; = {:.1f} "
        "(outlier above {:.1f}){}</p>\n",
        r.chi2, opt.outlier_threshold,
        !r.outlier ? ""
        : r.fused  ? ": <b>outlier</b>, kept in the fused shape (demo.keep_outliers)"
                   : ": <b>outlier</b>, left out of the fused shape");
  return h;
}

// 5f. index.html: all of it on one page.
std::string index_html(const Group& g, const DemoOptions& opt, const DemoResult& res,
                       const std::string& header, const std::string& viewer_block) {
  const auto& recs = g.recs;
  std::string h =
      "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>mshape demo</title>\n"
      "<style>body{font-family:sans-serif;margin:20px}img{max-width:100%;height:auto}"
      "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px 8px}"
      ".row{display:flex;gap:12px;align-items:flex-start;margin-bottom:18px}"
      ".row img{max-height:420px}</style></head><body>\n"
      "<h1>Body shape and pose from " +
      std::to_string(recs.size()) + " image(s)</h1>\n<p>" + html_escape(header) + "</p>\n";
  h +=
      "<h2>Fused shape (" +
      std::string(model::describe(opt.combine)) +
      ", T-pose, " + std::to_string(res.fused) + " of " + std::to_string(recs.size()) +
      " image(s))</h2>\n" +
      "<div class=\"row\"><img src=\"shape_front.png\"><img src=\"shape_side.png\">"
      "<img src=\"shape_uncertainty.png\"></div>\n<p>Meshes: <a href=\"shape_tpose.obj\">OBJ</a>, "
      "<a href=\"shape_tpose.ply\">PLY</a>; all parameters: <a "
      "href=\"results.json\">results.json</a>"
      "</p>\n" +
      (opt.refine ? std::string("<h2>Refined fused shape</h2>\n<div class=\"row\"><img "
                                "src=\"shape_refined_front.png\"><img "
                                "src=\"shape_refined_side.png\"></div>\n<p>Meshes: <a "
                                "href=\"shape_tpose_refined.obj\">OBJ</a>, <a "
                                "href=\"shape_tpose_refined.ply\">PLY</a></p>\n")
                  : std::string()) +
      "<h2>3D view</h2>\n" + viewer_block +
      "<h2>Fit to the detections</h2>\n<p>Mean over the images: " + fit_text(res.fit_mean) +
      (opt.refine ? ".</p>\n<p>After refinement: " + fit_text(res.refined_fit_mean)
                  : std::string()) +
      ".</p>\n<p>Distance of the mesh's joints from the detected ones (fraction of the crop "
      "side, good: below about 0.02&ndash;0.04) and overlap of the mesh's silhouette with the "
      "detected one (IoU, good: above about 0.75); worse values mean the mesh does not sit on "
      "the person and its pose and shape should not be trusted.</p>\n"
      "<h2>Tape measurements</h2>\n<table><tr><th>measurement</th><th>cm</th></tr>\n";
  for (const auto& [k, v] : res.measurements.named())
    h += "<tr><td>" + k.substr(0, k.size() - 3) + "</td><td>" + fmt::format("{:.1f}", v) +
         "</td></tr>\n";
  h += std::string("</table>\n<p>") +
       (opt.height_cm > 0 ? fmt::format("Scaled so that the height is {:.1f} cm.", opt.height_cm)
                          : std::string("Not scaled (no --height-cm): the model's own metres.")) +
       "</p>\n<h2>Images</h2>\n";
  for (const auto& r : recs) h += image_html(r, opt);
  if (!res.skipped.empty()) {
    h += "<h2>Skipped</h2>\n<ul>\n";
    for (const auto& s : res.skipped) h += "<li>" + html_escape(s.second) + "</li>\n";
    h += "</ul>\n";
  }
  h += "<h2>Timing</h2>\n<p>" + html_escape(res.timing_summary()) + "</p>\n</body></html>\n";
  return h;
}

}  // namespace

// The stages above in order, each timed (demo.h). Every stage is a function
// of its own; this one only sequences them and keeps the clock.
DemoResult run_demo(const std::vector<std::string>& inputs, const std::string& out_dir,
                    const DemoOptions& opt, body::BodyModelImpl& body, const ProxyFn& front_end,
                    const PredictFn& predict, const std::string& header,
                    double shape_prior_var) {
  opt.check();
  MSHAPE_CHECK(opt.combine != Combine::kPcPrior ||
                   (shape_prior_var > 0 && std::isfinite(shape_prior_var)),
               "demo: combine=pc_prior needs the network's training prior on beta (the model "
               "file's shape_prior_var), got ",
               shape_prior_var);
  MSHAPE_CHECK(!out_dir.empty(), "demo: --out must name a folder");
  MSHAPE_CHECK(body.dtype() == torch::kFloat32 && body.device().is_cpu(),
               "demo: the body model must be float32 on the CPU");
  const Timer wall0;
  torch::NoGradGuard no_grad;
  DemoResult res;
  res.out_dir = out_dir;
  make_dirs(out_dir);
  const auto faces_t = body.faces().to(torch::kCPU, torch::kInt32).contiguous();
  const std::vector<int32_t> faces(faces_t.data_ptr<int32_t>(),
                                   faces_t.data_ptr<int32_t>() + faces_t.numel());

  Group g;
  g.recs = read_inputs(inputs, opt, front_end, res);
  res.usable = int(g.recs.size());
  if (g.recs.empty()) {
    spdlog::error("no usable image among {} input(s)", res.inputs);
    res.wall_seconds = wall0.seconds();
    return res;
  }
  run_network(g, predict, body, res);
  auto gen = at::make_generator<at::CPUGeneratorImpl>(uint64_t(opt.seed));
  fuse_group(g, opt, shape_prior_var, body, faces_t, faces, gen, res);
  if (opt.refine) refine_group(g, opt, shape_prior_var, body, faces_t, res);

  // 5. Outputs.
  const Timer t0;
  MeshStyle skin;
  skin.shade.colour = {0.72f, 0.76f, 0.86f};
  Pictures pics;
  pics.out_dir = out_dir;
  pics.faces = &faces;
  pics.nv = body.num_vertices();
  pics.nf = int64_t(faces.size() / 3);
  pics.skin = skin;
  pics.overlay_opacity = opt.overlay_opacity;
  pics.uncertainty_max_cm = opt.uncertainty_max_cm;
  nlohmann::json images_json = write_images(g, opt, pics);
  write_group_shapes(g, opt, faces, out_dir, skin);
  nlohmann::json root = group_json(g, opt, res);
  root["images"] = nlohmann::json(std::move(images_json));
  root["timings_s"]["outputs"] =
      res.times.outputs + t0.seconds();  // up to here (JSON, HTML excluded)
  root["timings_s"]["wall"] = wall0.seconds();
  root["header"] = header;
  root["uncertainty_samples"] = opt.uncertainty_samples;
  io::save_json_file(out_dir + "/results.json", root);
  const std::string viewer_block = write_viewer_files(g, opt, faces, out_dir);
  res.times.outputs += t0.seconds();
  res.wall_seconds = wall0.seconds();
  write_file_atomic(out_dir + "/index.html", index_html(g, opt, res, header, viewer_block));
  return res;
}

}  // namespace mshape::demo

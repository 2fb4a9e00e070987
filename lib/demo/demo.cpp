#include "demo/demo.h"

#include <torch/torch.h>

#include <ATen/CPUGeneratorImpl.h>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "demo/figures.h"
#include "geometry/rotation.h"
#include "io/image.h"
#include "io/json.h"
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
  MSHAPE_CHECK(batch_size >= 1, "batch_size must be >= 1");
  MSHAPE_CHECK(std::isfinite(outlier_threshold) && outlier_threshold > 0,
               "outlier_threshold must be a chi-squared value > 0, got ", outlier_threshold);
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

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// One answer for one image: the network's, or the refined one.
struct Estimate {
  std::vector<float> pose_mean, pose_var, shape_mean, shape_var, orient, rotmat, cam;
  std::vector<float> vertices;     // [V,3] mean-parameter posed mesh, body frame
  FitMeasure fit;                  // of that mesh to the proxy
  std::vector<float> uncertainty;  // [V] metres
  double unc_mean_cm = 0, unc_max_cm = 0;
};

struct Record {
  std::string path, stem;
  int width = 0, height = 0;  // decoded photo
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

io::Json json_array(const std::vector<float>& v) {
  io::Json::Array a;
  a.reserve(v.size());
  for (float x : v) a.emplace_back(std::isfinite(x) ? double(x) : 0.0);
  return io::Json(std::move(a));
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

// The mean-parameter mesh of `e`, its fit to the proxy (what a user reads to
// decide whether to trust the result), and the per-vertex uncertainty: S
// samples of (θ, β) through the body model, mean distance of each vertex from
// the sample mean (supplementary, "Uncertainty Visualisation").
void pose_estimate(Estimate& e, body::BodyModelImpl& body, const at::Tensor& faces,
                   const encoding::Proxy& proxy, int S, at::Generator& gen) {
  const auto pm = row_tensor(e.pose_mean), sm = row_tensor(e.shape_mean), go = row_tensor(e.orient);
  const auto mean_out = body.forward(sm, pm, go);
  e.vertices = to_vec(mean_out.vertices[0]);
  e.fit = fit_measure(mean_out.coco_joints.defined() ? mean_out.coco_joints[0] : at::Tensor(),
                      mean_out.vertices[0], faces, row_tensor(e.cam).view({3}), proxy);
  const auto pose_s = model::sample_gaussian(pm, row_tensor(e.pose_var).log(), S, gen).view({S, -1});
  const auto shape_s =
      model::sample_gaussian(sm, row_tensor(e.shape_var).log(), S, gen).view({S, -1});
  const auto vs = body.forward(shape_s, pose_s, go.expand({S, 3}).contiguous()).vertices;
  const auto u = per_vertex_uncertainty(vs);
  e.uncertainty = to_vec(u);
  e.unc_mean_cm = 100 * u.mean().item<double>();
  e.unc_max_cm = 100 * u.max().item<double>();
}

io::Json finite_or_null(double x) { return std::isfinite(x) ? io::Json(x) : io::Json(nullptr); }

io::Json fit_json(const FitMeasure& f) {
  io::Json j;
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
                    io::Json& j) {
  const auto& faces = *p.faces;
  // Mean mesh over the photo through the estimate's weak-perspective camera.
  const auto vc = camera_from_body(e.vertices.data(), p.nv);
  const auto view =
      weak_perspective_view(e.cam.data(), r.proxy.crop, r.photo_scale, r.photo.cols, r.photo.rows);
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

  j["pose_mean"] = json_array(e.pose_mean);
  j["pose_var"] = json_array(e.pose_var);
  j["shape_mean"] = json_array(e.shape_mean);
  j["shape_var"] = json_array(e.shape_var);
  j["global_orient"] = json_array(e.orient);
  j["global_rotmat"] = json_array(e.rotmat);
  j["camera"] = json_array(e.cam);
  j["uncertainty_mean_cm"] = e.unc_mean_cm;
  j["uncertainty_max_cm"] = e.unc_max_cm;
  j["fit"] = fit_json(e.fit);
  j["files"]["mesh"] = mesh_png;
  j["files"]["uncertainty"] = unc_png;
  j["files"]["obj"] = mesh_stem + ".obj";
  j["files"]["ply"] = mesh_stem + ".ply";
}

}  // namespace

DemoResult run_demo(const std::vector<std::string>& inputs, const std::string& out_dir,
                    const DemoOptions& opt, body::BodyModelImpl& body, const ProxyFn& front_end,
                    const PredictFn& predict, const std::string& header) {
  opt.check();
  MSHAPE_CHECK(!out_dir.empty(), "demo: --out must name a folder");
  MSHAPE_CHECK(body.dtype() == torch::kFloat32 && body.device().is_cpu(),
               "demo: the body model must be float32 on the CPU");
  const auto wall0 = Clock::now();
  torch::NoGradGuard no_grad;
  DemoResult res;
  res.out_dir = out_dir;
  make_dirs(out_dir);
  const int64_t nv = body.num_vertices();
  const auto faces_t = body.faces().to(torch::kCPU, torch::kInt32).contiguous();
  const std::vector<int32_t> faces(faces_t.data_ptr<int32_t>(),
                                   faces_t.data_ptr<int32_t>() + faces_t.numel());
  const int64_t nf = int64_t(faces.size() / 3);

  auto skip = [&](const std::string& path, const std::string& why) {
    spdlog::warn("skipping {}", why.rfind(path, 0) == 0 ? why : path + ": " + why);
    res.skipped.emplace_back(path, why);
  };

  // 1-2. Decode and front end, one image at a time (photos are kept only as
  // downscaled copies for the pictures).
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
    auto t0 = Clock::now();
    InputImage img;
    std::string why;
    const bool ok = load_input_image(path, opt.images, &img, &why);
    res.times.decode += since(t0);
    if (!ok) {
      skip(path, why);
      continue;
    }
    t0 = Clock::now();
    Record r;
    bool found = false;
    try {
      found = front_end(img.rgb, path, &r.proxy, &why);
      if (found && (r.proxy.resolution <= 0 ||
                    r.proxy.data.size() != size_t(18) * r.proxy.resolution * r.proxy.resolution))
        fail("front end returned a malformed proxy");
      if (found && !recs.empty() && r.proxy.resolution != recs.front().proxy.resolution)
        fail("front end changed the proxy resolution");
    } catch (const std::exception& e) {
      found = false;
      why = e.what();
    }
    res.times.front_end += since(t0);
    if (!found) {
      skip(path, why.empty() ? "no person found" : why);
      continue;
    }
    t0 = Clock::now();
    r.path = path;
    r.stem = unique_stem(path, stems);
    r.width = img.rgb.cols;
    r.height = img.rgb.rows;
    r.photo_scale = std::min(1.0, double(opt.max_output_side) / std::max(r.width, r.height));
    if (r.photo_scale < 1)
      cv::resize(img.rgb, r.photo,
                 cv::Size(std::max(1, int(std::lround(r.width * r.photo_scale))),
                          std::max(1, int(std::lround(r.height * r.photo_scale)))),
                 0, 0, cv::INTER_AREA);
    else
      r.photo = img.rgb;
    res.times.decode += since(t0);
    recs.push_back(std::move(r));
  }
  res.usable = int(recs.size());
  if (recs.empty()) {
    spdlog::error("no usable image among {} input(s)", res.inputs);
    res.wall_seconds = since(wall0);
    return res;
  }

  // 3. Network, batched.
  auto t0 = Clock::now();
  for (size_t b0 = 0; b0 < recs.size(); b0 += size_t(opt.batch_size)) {
    const size_t b1 = std::min(recs.size(), b0 + size_t(opt.batch_size));
    std::vector<encoding::Proxy> batch;
    for (size_t i = b0; i < b1; ++i) batch.push_back(recs[i].proxy);
    const auto pred = predict(encoding::stack_proxies(batch));
    MSHAPE_CHECK(pred.pose_mean.defined() && pred.pose_mean.size(0) == int64_t(b1 - b0),
                 "demo: the predictor returned ",
                 pred.pose_mean.defined() ? pred.pose_mean.size(0) : 0, " rows for ", b1 - b0,
                 " proxies");
    const auto pv = pred.pose_var(), sv = pred.shape_var(), go = pred.global_orient();
    for (size_t i = b0; i < b1; ++i) {
      const int64_t k = int64_t(i - b0);
      auto& e = recs[i].net;
      e.pose_mean = to_vec(pred.pose_mean[k]);
      e.pose_var = to_vec(pv[k]);
      e.shape_mean = to_vec(pred.shape_mean[k]);
      e.shape_var = to_vec(sv[k]);
      e.orient = to_vec(go[k]);
      e.rotmat = to_vec(pred.global_rotmat[k]);
      e.cam = to_vec(pred.cam[k]);
    }
  }
  const int64_t nb = int64_t(recs.front().net.shape_mean.size());
  MSHAPE_CHECK(nb == body.num_betas(), "demo: the network predicts ", nb,
               " shape coefficients but the body model uses ", body.num_betas());
  res.times.network += since(t0);

  // 4. Meshes and uncertainty: 100 samples of (θ, β) per image through the
  // body model, mean distance of each vertex from the sample mean
  // (supplementary, "Uncertainty Visualisation").
  t0 = Clock::now();
  auto gen = at::make_generator<at::CPUGeneratorImpl>(uint64_t(opt.seed));
  const int S = opt.uncertainty_samples;
  for (auto& r : recs) {
    pose_estimate(r.net, body, faces_t, r.proxy, S, gen);
    res.fit.push_back(r.net.fit);
  }
  res.fit_mean = mean_fit(res.fit);
  // Group shape (Eqn. 4, or the plain mean as the baseline).
  std::vector<float> all_m, all_v;
  for (const auto& r : recs) {
    all_m.insert(all_m.end(), r.net.shape_mean.begin(), r.net.shape_mean.end());
    all_v.insert(all_v.end(), r.net.shape_var.begin(), r.net.shape_var.end());
  }
  const int64_t N = int64_t(recs.size());
  const auto means = torch::from_blob(all_m.data(), {N, nb}, torch::kFloat32).clone();
  const auto vars = torch::from_blob(all_v.data(), {N, nb}, torch::kFloat32).clone();
  // Outlier views, before fusion: a different person or a bad detection in
  // one photo would otherwise pull the product towards it with full weight.
  const auto outl = model::flag_outliers(means, vars, opt.outlier_threshold);
  std::vector<int64_t> fuse_idx;
  for (int64_t i = 0; i < N; ++i) {
    auto& r = recs[size_t(i)];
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
  const auto fidx = torch::tensor(fuse_idx, torch::kInt64);
  const auto fmeans = means.index_select(0, fidx), fvars = vars.index_select(0, fidx);
  const auto pc = model::combine_product_of_gaussians(fmeans, fvars);
  const auto mc = model::combine_mean(fmeans, fvars);
  const auto& fused = opt.combine == Combine::kPc ? pc : mc;
  res.fused_shape_mean = to_vec(fused.mean);
  res.fused_shape_var = to_vec(fused.var);
  const auto fused_m = fused.mean.to(torch::kFloat32).view({1, nb});
  const auto tp = body.tpose(fused_m);
  const std::vector<float> tpose_v = to_vec(tp.vertices[0]);
  const auto shape_samples =
      model::sample_gaussian(fused_m, fused.var.to(torch::kFloat32).view({1, nb}).log(), S, gen)
          .view({S, nb});
  const auto tpose_u = per_vertex_uncertainty(body.tpose(shape_samples).vertices);
  const std::vector<float> tpose_unc = to_vec(tpose_u);
  // Tape measurements on the zero-pose mesh (REFERENCE.md, Metrics).
  {
    const auto V64 = tp.vertices[0].to(torch::kFloat64).contiguous();
    const auto J64 = tp.joints[0].to(torch::kFloat64).contiguous();
    Eigen::MatrixXd V = Eigen::Map<const Eigen::Matrix<double, -1, 3, Eigen::RowMajor>>(
        V64.data_ptr<double>(), nv, 3);
    Eigen::MatrixXd J = Eigen::Map<const Eigen::Matrix<double, -1, 3, Eigen::RowMajor>>(
        J64.data_ptr<double>(), J64.size(0), 3);
    Eigen::MatrixXi F(nf, 3);
    for (int64_t i = 0; i < nf; ++i)
      for (int c = 0; c < 3; ++c) F(i, c) = faces[3 * i + c];
    body::TapeOptions topt;
    topt.height_cm = opt.height_cm;
    try {
      res.measurements = body::tape_measurements(V, F, J, topt);
    } catch (const std::exception& e) {
      spdlog::warn("tape measurements not available: {}", e.what());
    }
  }
  res.times.uncertainty += since(t0);

  // 4b. Refinement (refine/refine.h): the fused images share one β; an
  // outlier (another person, a bad detection) is refined on its own. Its
  // samples use a generator of their own, so the network's pictures are the
  // same with refinement on or off.
  std::vector<float> ref_tpose_v, ref_tpose_unc;
  if (opt.refine) {
    t0 = Clock::now();
    auto stack = [&](std::vector<float> Estimate::*f) {
      std::vector<float> all;
      for (const auto& r : recs) all.insert(all.end(), (r.net.*f).begin(), (r.net.*f).end());
      return torch::from_blob(all.data(), {N, int64_t(all.size()) / N}, torch::kFloat32).clone();
    };
    model::Distributions prior;
    prior.pose_mean = stack(&Estimate::pose_mean);
    prior.pose_var = stack(&Estimate::pose_var);
    prior.shape_mean = stack(&Estimate::shape_mean);
    prior.shape_var = stack(&Estimate::shape_var);
    prior.global_orient = stack(&Estimate::orient);
    prior.cam = stack(&Estimate::cam);
    std::vector<refine::Target> targets;
    std::vector<int64_t> group_of;
    for (int64_t i = 0; i < N; ++i) {
      targets.push_back(refine::target_from_proxy(recs[size_t(i)].proxy));
      group_of.push_back(recs[size_t(i)].fused ? 0 : i + 1);
    }
    const auto rr = refine::refine_group(body, prior, targets, group_of, opt.refinement);
    res.refine_steps = rr.steps;
    res.times.refine += since(t0);
    t0 = Clock::now();
    auto gen_ref = at::make_generator<at::CPUGeneratorImpl>(uint64_t(opt.seed) + 1);
    const auto rot = geometry::axis_angle_to_matrix(rr.refined.global_orient);
    for (int64_t i = 0; i < N; ++i) {
      auto& r = recs[size_t(i)];
      r.report = rr.images[size_t(i)];
      if (r.report.status != refine::RefineStatus::kRefined) {
        r.ref = r.net;
        spdlog::info("{}: not refined ({}): {}", r.path, refine::status_name(r.report.status),
                     r.report.reason);
      } else {
        r.ref.pose_mean = to_vec(rr.refined.pose_mean[i]);
        r.ref.pose_var = to_vec(rr.refined.pose_var[i]);
        r.ref.shape_mean = to_vec(rr.refined.shape_mean[i]);
        r.ref.shape_var = to_vec(rr.refined.shape_var[i]);
        r.ref.orient = to_vec(rr.refined.global_orient[i]);
        r.ref.rotmat = to_vec(rot[i]);
        r.ref.cam = to_vec(rr.refined.cam[i]);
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
    for (const auto& r : recs)
      if (r.fused && r.report.status == refine::RefineStatus::kRefined) {
        res.refined_shape_mean = r.ref.shape_mean;
        res.refined_shape_var = r.ref.shape_var;
        break;
      }
    const auto rm = row_tensor(res.refined_shape_mean);
    ref_tpose_v = to_vec(body.tpose(rm).vertices[0]);
    const auto rs = model::sample_gaussian(rm, row_tensor(res.refined_shape_var).log(), S, gen_ref)
                        .view({S, nb});
    ref_tpose_unc = to_vec(per_vertex_uncertainty(body.tpose(rs).vertices));
    spdlog::info("refinement: {} step(s) in {:.2f} s; joint distance {:.3f} -> {:.3f}, IoU {:.3f} -> {:.3f}",
                 rr.steps, rr.seconds, res.fit_mean.joint_distance,
                 res.refined_fit_mean.joint_distance, res.fit_mean.silhouette_iou,
                 res.refined_fit_mean.silhouette_iou);
    res.times.uncertainty += since(t0);
  }

  // 5. Outputs.
  t0 = Clock::now();
  const std::string img_dir = out_dir + "/images";
  MeshStyle skin;
  skin.shade.colour = {0.72f, 0.76f, 0.86f};
  Pictures pics;
  pics.out_dir = out_dir;
  pics.faces = &faces;
  pics.nv = nv;
  pics.nf = nf;
  pics.skin = skin;
  pics.overlay_opacity = opt.overlay_opacity;
  pics.uncertainty_max_cm = opt.uncertainty_max_cm;
  io::Json::Array images_json;
  for (size_t i = 0; i < recs.size(); ++i) {
    const auto& r = recs[i];
    // Proxy.
    io::save_png(img_dir + "/" + r.stem + "_proxy.png", proxy_picture(r.proxy, 256));
    io::Json j;
    j["path"] = r.path;
    j["stem"] = r.stem;
    j["width"] = r.width;
    j["height"] = r.height;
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
    j["outlier_chi2"] = std::isfinite(r.chi2) ? io::Json(r.chi2) : io::Json(nullptr);
    j["fused"] = r.fused;
    j["files"]["proxy"] = "images/" + r.stem + "_proxy.png";
    if (opt.refine) {
      io::Json rj;
      rj["status"] = refine::status_name(r.report.status);
      rj["reason"] = r.report.reason;
      rj["joints_used"] = r.report.joints_used;
      rj["energy_before"] = finite_or_null(r.report.energy_before);
      rj["energy_after"] = finite_or_null(r.report.energy_after);
      write_estimate(r, r.ref, "_refined", pics, rj);
      rj["fit_before"] = fit_json(r.net.fit);
      j["refined"] = rj;
    }
    images_json.push_back(j);
  }
  // Group shape: files and renders.
  {
    write_shape(out_dir, "shape_tpose", "shape", tpose_v, faces, opt.view_size, skin,
                str_cat("mshape demo: fused shape (", enum_name(opt.combine), ") in the T-pose"));
    std::vector<float> cm(tpose_unc.size());
    double mx = 0;
    for (size_t v = 0; v < cm.size(); ++v) mx = std::max(mx, double(cm[v] = 100 * tpose_unc[v]));
    const double vmax = opt.uncertainty_max_cm > 0 ? opt.uncertainty_max_cm : nice_ceiling(mx);
    const auto colours = colour_map(cm, vmax);
    MeshStyle unc;
    unc.vertex_rgb = colours.data();
    const auto uviews = front_and_side(tpose_v, faces, opt.view_size, unc);
    io::save_png(out_dir + "/shape_uncertainty.png",
                 with_colour_bar(hconcat({uviews[0], uviews[1]}), vmax, "cm"));
  }
  if (opt.refine)
    write_shape(out_dir, "shape_tpose_refined", "shape_refined", ref_tpose_v, faces,
                opt.view_size, skin, "mshape demo: refined fused shape in the T-pose");
  io::Json root;
  root["images"] = io::Json(std::move(images_json));
  io::Json::Array sk;
  for (const auto& [p, why] : res.skipped) {
    io::Json s;
    s["path"] = p;
    s["reason"] = why;
    sk.push_back(s);
  }
  root["skipped"] = io::Json(std::move(sk));
  root["shape"]["combination"] = std::string(enum_name(opt.combine));
  root["shape"]["mean"] = json_array(res.fused_shape_mean);
  root["shape"]["var"] = json_array(res.fused_shape_var);
  root["shape"]["pc_mean"] = json_array(to_vec(pc.mean));
  root["shape"]["pc_var"] = json_array(to_vec(pc.var));
  root["shape"]["mean_of_means"] = json_array(to_vec(mc.mean));
  root["shape"]["fused_images"] = res.fused;
  root["shape"]["files"]["obj"] = "shape_tpose.obj";
  root["shape"]["files"]["ply"] = "shape_tpose.ply";
  root["fit"] = fit_json(res.fit_mean);
  root["outlier_test"]["threshold"] = opt.outlier_threshold;
  root["outlier_test"]["dof"] = nb;
  root["outlier_test"]["keep_outliers"] = opt.keep_outliers;
  root["outlier_test"]["inconsistent"] = res.inconsistent;
  {
    io::Json::Array fl;
    for (const auto& p : res.outliers) fl.emplace_back(p);
    root["outlier_test"]["outliers"] = io::Json(std::move(fl));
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
    io::Json rj;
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
  root["timings_s"]["outputs"] = res.times.outputs + since(t0);  // up to here (JSON, HTML excluded)
  root["timings_s"]["wall"] = since(wall0);
  root["header"] = header;
  root["uncertainty_samples"] = S;
  io::save_json(out_dir + "/results.json", root);

  // The 3D viewer's files (demo/viewer.h): the fused shape and every posed
  // mesh, network and refined, coloured by their uncertainty.
  std::string viewer_block;
  {
    std::vector<ViewerMesh> meshes;
    meshes.push_back({"fused shape (T-pose)", MeshVariant::kNetwork, tpose_v, tpose_unc});
    for (const auto& r : recs)
      meshes.push_back({r.stem + " posed", MeshVariant::kNetwork, r.net.vertices, r.net.uncertainty});
    if (opt.refine) {
      meshes.push_back({"fused shape (T-pose)", MeshVariant::kRefined, ref_tpose_v, ref_tpose_unc});
      for (const auto& r : recs)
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
    viewer_block = ok ? viewer_html_block() : viewer_missing_html(why);
  }
  res.times.outputs += since(t0);
  res.wall_seconds = since(wall0);

  // index.html.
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
      std::string(opt.combine == Combine::kPc ? "probabilistic combination" : "mean") + ", T-pose, " +
      std::to_string(res.fused) + " of " + std::to_string(recs.size()) + " image(s))</h2>\n" +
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
  for (const auto& r : recs) {
    h += "<h3>" + html_escape(r.path) + "</h3>\n<div class=\"row\"><img src=\"images/" + r.stem +
         "_proxy.png\"><img src=\"images/" + r.stem + "_mesh.png\"><img src=\"images/" + r.stem +
         "_uncertainty.png\"></div>\n<p>Posed mesh: <a href=\"meshes/" + r.stem +
         "_posed.obj\">OBJ</a>, <a href=\"meshes/" + r.stem + "_posed.ply\">PLY</a>; mean vertex " +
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
  }
  if (!res.skipped.empty()) {
    h += "<h2>Skipped</h2>\n<ul>\n";
    for (const auto& s : res.skipped) h += "<li>" + html_escape(s.second) + "</li>\n";
    h += "</ul>\n";
  }
  h += "<h2>Timing</h2>\n<p>" + html_escape(res.timing_summary()) + "</p>\n</body></html>\n";
  write_file_atomic(out_dir + "/index.html", h);
  return res;
}

}  // namespace mshape::demo

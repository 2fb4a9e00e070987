#include "proxy/front_end.h"

#include "core/torch_api.h"

#include <spdlog/spdlog.h>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "core/timer.h"
#include "encoding/framing.h"
#include "io/image.h"
#include "io/json_file.h"
#include "proxy/detectors.h"

namespace mshape::proxy {

namespace fs = std::filesystem;
using Keypoints17 = std::array<float, 17 * 3>;

void EmbeddedOptions::check() const {
  MSHAPE_CHECK(refine_margin >= 1, "refine_margin: must be >= 1, got ",
               refine_margin);
  MSHAPE_CHECK(segment_margin >= 1, "segment_margin: must be >= 1, got ",
               segment_margin);
  MSHAPE_CHECK(mask_threshold > 0 && mask_threshold < 1,
               "mask_threshold: expected 0..1, got ", mask_threshold);
  MSHAPE_CHECK(person_score >= 0 && person_score <= 1,
               "person_score: expected 0..1, got ", person_score);
  MSHAPE_CHECK(min_keypoints >= 1 && min_keypoints <= 17,
               "min_keypoints: expected 1..17, got ", min_keypoints);
  MSHAPE_CHECK(score_threshold >= 0 && score_threshold <= 1,
               "score_threshold: expected 0..1, got ", score_threshold);
  MSHAPE_CHECK(edge_margin >= 0 && edge_margin < 0.5, "edge_margin: expected 0..0.5, got ",
               edge_margin);
  MSHAPE_CHECK(presence_threshold >= 0 && presence_threshold <= 1,
               "presence_threshold: expected 0..1, got ", presence_threshold);
}

void FilesOptions::check() const {
  MSHAPE_CHECK(person_score >= 0 && person_score <= 1,
               "person_score: expected 0..1, got ", person_score);
}

void FrontEndOptions::check() const {
  proxy.check();
  embedded.check();
  files.check();
  if (type == FrontEndType::kFiles) {
    MSHAPE_CHECK(!files.keypoints.empty(), "files.keypoints: required for type files");
    MSHAPE_CHECK(!files.masks.empty(), "files.masks: required for type files");
  }
}

namespace {

bool confident(const Keypoints17& kp, int j, double score, int w, int h) {
  const float x = kp[3 * j], y = kp[3 * j + 1], s = kp[3 * j + 2];
  return std::isfinite(x) && std::isfinite(y) && s >= score && x >= 0 && y >= 0 && x < w && y < h;
}

// Box of the confident keypoints; false if fewer than `min_count`.
bool keypoint_box(const Keypoints17& kp, double score, int w, int h, int min_count, double* x0,
                  double* y0, double* x1, double* y1) {
  int n = 0;
  *x0 = *y0 = 1e300;
  *x1 = *y1 = -1e300;
  for (int j = 0; j < 17; ++j) {
    if (!confident(kp, j, score, w, h)) continue;
    ++n;
    *x0 = std::min<double>(*x0, kp[3 * j]);
    *y0 = std::min<double>(*y0, kp[3 * j + 1]);
    *x1 = std::max<double>(*x1, kp[3 * j]);
    *y1 = std::max<double>(*y1, kp[3 * j + 1]);
  }
  return n >= min_count;
}

int count_confident(const Keypoints17& kp, double score, int w, int h) {
  int n = 0;
  for (int j = 0; j < 17; ++j) n += confident(kp, j, score, w, h);
  return n;
}

// Keypoints found in the crop `c` (crop pixels) -> photo pixels.
Keypoints17 from_crop(const Keypoints17& k, const encoding::CropTransform& c) {
  Keypoints17 out = k;
  for (int j = 0; j < 17; ++j) {
    double u, v;
    c.invert(k[3 * j], k[3 * j + 1], &u, &v);
    out[3 * j] = float(u);
    out[3 * j + 1] = float(v);
  }
  return out;
}

// Square (centre, side) around a box, side = max(w, h) * margin, at least `min_side`.
void square_around(double x0, double y0, double x1, double y1, double margin, double min_side,
                   double* cx, double* cy, double* side) {
  *cx = 0.5 * (x0 + x1);
  *cy = 0.5 * (y0 + y1);
  *side = std::max(std::max(x1 - x0, y1 - y0) * margin, min_side);
}

std::string stem_of(const std::string& name) { return fs::path(name).stem().string(); }

}  // namespace

Keypoints17 openpose_to_coco17(const std::vector<double>& values, const std::string& name) {
  // COCO-17: nose, l/r eye, l/r ear, l/r shoulder, l/r elbow, l/r wrist, l/r hip, l/r knee, l/r
  // ankle.
  static const int kBody25[17] = {0, 16, 15, 18, 17, 5, 2, 6, 3, 7, 4, 12, 9, 13, 10, 14, 11};
  static const int kCoco18[17] = {0, 15, 14, 17, 16, 5, 2, 6, 3, 7, 4, 11, 8, 12, 9, 13, 10};
  const int* map = nullptr;
  if (values.size() == 75)
    map = kBody25;
  else if (values.size() == 54)
    map = kCoco18;
  else
    MSHAPE_CHECK(values.size() == 51, name, ": pose_keypoints_2d has ", values.size(),
                 " values; expected 75 (BODY_25), 54 (COCO-18) or 51 (COCO-17)");
  Keypoints17 kp;
  for (int j = 0; j < 17; ++j) {
    const int src = map ? map[j] : j;
    for (int k = 0; k < 3; ++k) kp[3 * j + k] = float(values[3 * src + k]);
    // OpenPose writes (0, 0, 0) for a joint it did not find.
    if (kp[3 * j + 2] <= 0) kp[3 * j + 2] = 0;
  }
  return kp;
}

FrontEndResult build_proxy(const cv::Mat& mask, double threshold, const Keypoints17& keypoints,
                           double person_score, int min_keypoints,
                           const encoding::ProxyEncoding& encoding,
                           const encoding::ProxyInputOptions& input, const std::string& name) {
  MSHAPE_CHECK(!mask.empty() && (mask.type() == CV_8UC1 || mask.type() == CV_32FC1), name,
               ": mask must be CV_8UC1 or CV_32FC1");
  const int W = mask.cols, H = mask.rows;
  const int n_conf = count_confident(keypoints, person_score, W, H);
  if (n_conf < min_keypoints)
    throw NoPersonError(str_cat(name, ": no person found (", n_conf, " keypoints with score >= ",
                                person_score, ", need ", min_keypoints, ")"));
  cv::Mat binary;
  if (mask.type() == CV_8UC1) {
    double maxv = 0;
    cv::minMaxLoc(mask, nullptr, &maxv);
    cv::compare(mask, std::max(1.0, maxv) * threshold, binary, cv::CMP_GT);
  } else {
    cv::compare(mask, threshold, binary, cv::CMP_GT);
  }
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(binary, labels, stats, centroids, 8, CV_32S);

  // Keypoints per component: the label at the keypoint, else the nearest
  // labelled pixel within a small radius (joints sit near silhouette edges).
  std::vector<int> hits(n, 0);
  const int r = std::max(2, int(0.02 * std::max(W, H)));
  for (int j = 0; j < 17; ++j) {
    if (!confident(keypoints, j, person_score, W, H)) continue;
    const int x = int(keypoints[3 * j]), y = int(keypoints[3 * j + 1]);
    int found = labels.at<int>(y, x);
    for (int rr = 1; !found && rr <= r; rr = rr * 2)
      for (int dy = -rr; !found && dy <= rr; dy += rr)
        for (int dx = -rr; !found && dx <= rr; dx += rr) {
          const int xx = x + dx, yy = y + dy;
          if (xx >= 0 && yy >= 0 && xx < W && yy < H) found = labels.at<int>(yy, xx);
        }
    if (found) ++hits[found];
  }
  // Best: most keypoints, then largest and most central.
  int best = -1;
  double best_score = -1;
  const double half_diag = 0.5 * std::hypot(W, H);
  for (int l = 1; l < n; ++l) {
    if (!hits[l]) continue;
    const double d =
        std::hypot(centroids.at<double>(l, 0) - 0.5 * W, centroids.at<double>(l, 1) - 0.5 * H);
    const double s =
        hits[l] * 1e12 + stats.at<int>(l, cv::CC_STAT_AREA) * (1 - 0.5 * d / half_diag);
    if (s > best_score) best = l, best_score = s;
  }
  if (best < 0)
    throw NoPersonError(
        str_cat(name, ": no person found (no silhouette at the ", n_conf, " detected keypoints)"));
  const int best_area = stats.at<int>(best, cv::CC_STAT_AREA);
  std::vector<uint8_t> keep(n, 0);
  for (int l = 1; l < n; ++l)
    keep[l] = l == best || (hits[l] && stats.at<int>(l, cv::CC_STAT_AREA) >= 0.02 * best_area);

  FrontEndResult res;
  res.width = W;
  res.height = H;
  res.keypoints = keypoints;
  res.mask = cv::Mat::zeros(H, W, CV_8UC1);
  for (int y = 0; y < H; ++y) {
    const int* lab = labels.ptr<int>(y);
    uint8_t* out = res.mask.ptr<uint8_t>(y);
    for (int x = 0; x < W; ++x)
      if (keep[lab[x]] && lab[x]) out[x] = 255;
  }
  // Step 5: the box of the selected mask and the confident keypoints x
  // bbox_scale, by encoding::person_crop, the rule the training generator's
  // framing uses too (synth.framing), so training and test framing agree.
  encoding::PersonBox box;
  MSHAPE_CHECK(encoding::person_box(res.mask.ptr<uint8_t>(0), W, H, res.mask.step[0],
                                    keypoints.data(), person_score, &box),
               name, ": empty person box");
  const encoding::CropTransform crop =
      encoding::person_crop(box, input.bbox_scale, encoding.resolution);
  res.proxy = encoding::make_proxy(res.mask, keypoints.data(), crop, encoding, input);
  return res;
}

std::vector<std::string> segmentation_model_files(SegmentationModel m) {
  switch (m) {
    case SegmentationModel::kBlazePose:
      return {"blazepose-full.json"};
    case SegmentationModel::kSelfie:
      return {"selfie.json"};
    case SegmentationModel::kBoth:
    case SegmentationModel::kAuto:
      return {"blazepose-full.json", "selfie.json"};
  }
  fail("internal: unknown segmentation model");
}

namespace {

class EmbeddedFrontEnd : public ProxyFrontEnd {
 public:
  EmbeddedFrontEnd(const FrontEndOptions& o, const encoding::ProxyEncoding& enc)
      : o_(o),
        enc_(enc),
        movenet_(model_path(o.embedded, str_cat("movenet-", enum_name(o.embedded.keypoint_model), ".json"))),
        segmenters_(load_segmenters(o.embedded)) {}

  std::string describe() const override {
    return str_cat("embedded front end: MoveNet ", enum_name(o_.embedded.keypoint_model), " (",
                   movenet_.resolution(), "²", o_.embedded.refine ? ", refined on a crop" : "",
                   ") + ", enum_name(o_.embedded.segmentation_model), " segmentation (",
                   segmenters_[0].resolution(), "²) from ",
                   o_.embedded.models_dir);
  }

  FrontEndResult process(const cv::Mat& rgb, const std::string& name) const override {
    const Timer t0;
    MSHAPE_CHECK(!rgb.empty() && rgb.type() == CV_8UC3, name, ": expected an 8-bit RGB picture");
    const auto& e = o_.embedded;
    const int W = rgb.cols, H = rgb.rows, S = std::max(W, H);
    const int Rk = movenet_.resolution();

    // 1. The whole photo, padded to a centred square.
    encoding::CropTransform c;
    Keypoints17 kp = from_crop(movenet_.detect(sample_square(rgb, 0.5 * W, 0.5 * H, S, Rk, &c)), c);
    // 2. Refined on the person.
    double x0, y0, x1, y1, cx, cy, side;
    if (e.refine && keypoint_box(kp, e.person_score, W, H, e.min_keypoints, &x0, &y0, &x1, &y1)) {
      square_around(x0, y0, x1, y1, e.refine_margin, 0.1 * S, &cx, &cy, &side);
      const Keypoints17 kp2 =
          from_crop(movenet_.detect(sample_square(rgb, cx, cy, side, Rk, &c)), c);
      if (count_confident(kp2, e.person_score, W, H) >= e.min_keypoints) kp = kp2;
    }
    const double keypoint_ms = t0.ms();
    if (!keypoint_box(kp, e.person_score, W, H, e.min_keypoints, &x0, &y0, &x1, &y1))
      throw NoPersonError(
          str_cat(name, ": no person found (", count_confident(kp, e.person_score, W, H),
                  " keypoints with score >= ", e.person_score, ", need ", e.min_keypoints, ")"));
    // The detections MoveNet's scores and the photo's edge let through (see
    // EmbeddedOptions) make the proxy (steps 4-5); the result keeps the raw
    // keypoints.
    Keypoints17 kp_proxy = kp;
    for (int j = 0; j < 17; ++j) {
      const float x = kp[3 * j], y = kp[3 * j + 1];
      const double edge = std::min({double(x), double(y), W - double(x), H - double(y)});
      if (kp[3 * j + 2] < e.score_threshold || (e.edge_margin > 0 && edge < e.edge_margin * S))
        kp_proxy[3 * j + 2] = 0.f;
    }
    // 3. Silhouette on a crop around the person, back in photo pixels.
    const Timer t1;
    square_around(x0, y0, x1, y1, e.segment_margin, 0.1 * S, &cx, &cy, &side);
    const cv::Mat square = sample_square(rgb, cx, cy, side, segmenters_[0].resolution(), &c);
    cv::Mat prob_crop;
    if (e.segmentation_model == SegmentationModel::kAuto) {
      // BlazePose is a whole-body model: where the photo cuts the legs off it
      // loses the body next to the cut (bench masks, docs/detectors.md), so
      // the selfie model segments those photos.
      bool legs_in = true;
      for (int j = 13; j <= 16; ++j) legs_in = legs_in && kp_proxy[3 * j + 2] > 0.f;
      float presence = -1.f;
      if (legs_in) prob_crop = segmenters_[0].segment(square, &presence);
      if (!legs_in || presence < e.presence_threshold) {
        spdlog::debug("{}: {}: selfie segmentation", name,
                      legs_in ? str_cat("BlazePose presence ", presence, " < ", e.presence_threshold)
                              : std::string("knees or ankles not in the photo"));
        prob_crop = segmenters_[1].segment(square);
      }
    } else {
      for (const PersonSegmenter& seg : segmenters_) {
        const cv::Mat p = seg.segment(square);
        prob_crop = prob_crop.empty() ? p : cv::max(prob_crop, p);
      }
    }
    const cv::Mat m = (cv::Mat_<double>(2, 3) << c.scale, 0.0, c.offset_x + 0.5 * c.scale - 0.5,
                       0.0, c.scale, c.offset_y + 0.5 * c.scale - 0.5);
    cv::Mat prob;
    cv::warpAffine(prob_crop, prob, m, cv::Size(W, H), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                   cv::BORDER_CONSTANT, cv::Scalar::all(0));
    const double segment_ms = t1.ms();
    // 4-5. Person selection and the proxy.
    FrontEndResult res = build_proxy(prob, e.mask_threshold, kp_proxy, e.person_score,
                                     e.min_keypoints, enc_, o_.proxy, name);
    res.keypoints = kp;
    res.probability = prob;
    res.keypoint_ms = keypoint_ms;
    res.segment_ms = segment_ms;
    res.total_ms = t0.ms();
    return res;
  }

 private:
  static std::vector<PersonSegmenter> load_segmenters(const EmbeddedOptions& e) {
    std::vector<PersonSegmenter> out;
    for (const std::string& f : segmentation_model_files(e.segmentation_model)) {
      out.emplace_back(model_path(e, f));
      MSHAPE_CHECK(out.back().resolution() == out[0].resolution(), model_path(e, f), ": input ",
                   out.back().resolution(), "² differs from the other segmentation model's ",
                   out[0].resolution(), "²");
    }
    return out;
  }
  static std::string model_path(const EmbeddedOptions& e, const std::string& file) {
    const std::string p = (fs::path(e.models_dir) / file).string();
    MSHAPE_CHECK(fs::exists(p), p, ": detector model missing (run scripts/fetch_models.sh)");
    return p;
  }

  FrontEndOptions o_;
  encoding::ProxyEncoding enc_;
  MoveNet movenet_;
  std::vector<PersonSegmenter> segmenters_;  // segmentation_model_files order: BlazePose first
};

class FilesFrontEnd : public ProxyFrontEnd {
 public:
  FilesFrontEnd(const FrontEndOptions& o, const encoding::ProxyEncoding& enc) : o_(o), enc_(enc) {
    const auto& f = o.files;
    MSHAPE_CHECK(fs::is_directory(f.masks), f.masks, ": mask folder not found");
    if (fs::is_directory(f.keypoints)) return;  // OpenPose: read per image
    MSHAPE_CHECK(fs::exists(f.keypoints), f.keypoints, ": keypoint file or folder not found");
    const nlohmann::json j = io::load_json_file(f.keypoints);
    MSHAPE_CHECK(j.is_object() && j.contains("images") && j.contains("annotations"), f.keypoints,
                 ": expected a COCO keypoint file with 'images' and 'annotations'");
    try {
      read_coco(j, f.keypoints);
    } catch (const nlohmann::json::exception& e) {
      io::json_error(f.keypoints, e);
    }
    spdlog::info("{}: keypoints of {} images", f.keypoints, coco_.size());
  }

  std::string describe() const override {
    return str_cat("files front end: keypoints ", o_.files.keypoints, ", masks ", o_.files.masks);
  }

  // COCO "images" (id, file_name) and "annotations" (image_id, 51 keypoint
  // values) into coco_. Type and key errors throw nlohmann's exceptions.
  void read_coco(const nlohmann::json& j, const std::string& file) {
    std::map<int64_t, std::string> names;
    for (const auto& im : io::json_array(j.at("images")))
      names[io::json_int(im.at("id"))] =
          fs::path(im.at("file_name").get<std::string>()).filename().string();
    for (const auto& a : io::json_array(j.at("annotations"))) {
      if (!a.contains("keypoints")) continue;
      const int64_t id = io::json_int(a.at("image_id"));
      const auto it = names.find(id);
      MSHAPE_CHECK(it != names.end(), file, ": annotation for unknown image_id ", id);
      const auto& v = io::json_array(a.at("keypoints"));
      MSHAPE_CHECK(v.size() == 51, file, ": annotation of ", it->second, " has ", v.size(),
                   " keypoint values, expected 51 (COCO-17)");
      Keypoints17 kp;
      bool flags = true;
      for (int k = 0; k < 51; ++k) {
        kp[k] = float(io::json_number(v[k]));
        if (k % 3 == 2) flags = flags && (kp[k] == 0 || kp[k] == 1 || kp[k] == 2);
      }
      coco_[it->second].push_back({kp, flags});
    }
  }

  FrontEndResult process(const cv::Mat& rgb, const std::string& name) const override {
    const Timer t0;
    MSHAPE_CHECK(!rgb.empty(), name, ": empty picture");
    const int W = rgb.cols, H = rgb.rows;
    const std::string base = fs::path(name).filename().string(), stem = stem_of(name);
    std::vector<Keypoints17> people;
    if (fs::is_directory(o_.files.keypoints)) {
      std::string file;
      for (const auto& cand : {stem + "_keypoints.json", stem + ".json"})
        if (fs::exists(fs::path(o_.files.keypoints) / cand))
          file = (fs::path(o_.files.keypoints) / cand).string();
      MSHAPE_CHECK(!file.empty(), name, ": no OpenPose file ", stem, "_keypoints.json in ",
                   o_.files.keypoints);
      const nlohmann::json j = io::load_json_file(file);
      MSHAPE_CHECK(j.is_object() && j.contains("people") && j.at("people").is_array(), file,
                   ": expected OpenPose 'people'");
      for (const auto& p : j.at("people")) {
        std::vector<double> v;
        try {
          for (const auto& x : io::json_array(p.at("pose_keypoints_2d")))
            v.push_back(io::json_number(x));
        } catch (const nlohmann::json::exception& e) {
          io::json_error(file, e);
        }
        people.push_back(openpose_to_coco17(v, file));
      }
    } else {
      const auto it = coco_.find(base);
      MSHAPE_CHECK(it != coco_.end(), name, ": no annotation for '", base, "' in ",
                   o_.files.keypoints);
      for (const auto& [kp, flags] : it->second) {
        Keypoints17 k = kp;
        if (flags)
          for (int j = 0; j < 17; ++j) k[3 * j + 2] = k[3 * j + 2] > 0 ? 1.0f : 0.0f;
        people.push_back(k);
      }
    }
    // Person selection: the largest confident-keypoint box, then the most central.
    const double score = o_.files.person_score;
    int best = -1;
    double best_val = -1;
    for (size_t i = 0; i < people.size(); ++i) {
      double x0, y0, x1, y1;
      if (!keypoint_box(people[i], score, W, H, 2, &x0, &y0, &x1, &y1)) continue;
      const double d = std::hypot(0.5 * (x0 + x1) - 0.5 * W, 0.5 * (y0 + y1) - 0.5 * H);
      const double v = (x1 - x0) * (y1 - y0) + 1e-3 * (1 - d / std::hypot(W, H));
      if (v > best_val) best = int(i), best_val = v;
    }
    if (best < 0)
      throw NoPersonError(str_cat(name, ": no person found (", people.size(),
                                  " people in the keypoint file, none with 2 keypoints >= ", score,
                                  ")"));
    const std::string mask_path = (fs::path(o_.files.masks) / (stem + ".png")).string();
    MSHAPE_CHECK(fs::exists(mask_path), name, ": mask ", mask_path, " not found");
    cv::Mat mask_rgb = io::load_image_rgb(mask_path), mask;
    cv::extractChannel(mask_rgb, mask, 0);
    MSHAPE_CHECK(mask.cols == W && mask.rows == H, name, ": mask ", mask_path, " is ", mask.cols,
                 "x", mask.rows, ", the picture ", W, "x", H);
    FrontEndResult res = build_proxy(mask, 0.5, people[best], score, 2, enc_, o_.proxy, name);
    res.total_ms = t0.ms();
    return res;
  }

 private:
  FrontEndOptions o_;
  encoding::ProxyEncoding enc_;
  std::map<std::string, std::vector<std::pair<Keypoints17, bool>>> coco_;
};

}  // namespace

std::unique_ptr<ProxyFrontEnd> make_front_end(const FrontEndOptions& options,
                                              const encoding::ProxyEncoding& encoding) {
  options.check();
  encoding.check();
  std::unique_ptr<ProxyFrontEnd> fe;
  if (options.type == FrontEndType::kFiles)
    fe = std::make_unique<FilesFrontEnd>(options, encoding);
  else
    fe = std::make_unique<EmbeddedFrontEnd>(options, encoding);
  spdlog::info("{}", fe->describe());
  return fe;
}

}  // namespace mshape::proxy

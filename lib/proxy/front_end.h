#pragma once
// The proxy front end: a photo in, the network's 18-channel proxy
// representation out (silhouette + 17 COCO joint heatmaps, encoding/proxy.h)
// in the network's encoding (given by the caller: the model file's),
// behind one interface with two implementations chosen in config:
//
//  - "embedded" (default): MoveNet (Thunder, or Lightning as the fast option)
//    for the keypoints and a person segmentation model for the silhouette
//    (BlazePose's or the selfie model's, EmbeddedOptions::segmentation_model),
//    run in-process by the TFJS executor (docs/detectors.md). Steps:
//      1. the photo padded to a centred square, resized to MoveNet's input;
//      2. optionally (refine, default on) a second MoveNet pass on a square
//         crop around the first pass's confident keypoints (the standard
//         MoveNet cropping: the person fills the input, so joints are more
//         accurate);
//      3. segmentation on a square crop around the keypoints (by the model
//         segmentation_model picks), probability mapped back to the photo,
//         thresholded;
//      4. person selection: the connected component of the mask holding the
//         most confident keypoints (ties: the largest, most central), plus
//         smaller components that also hold keypoints (a limb split off);
//      5. the square box around the selected mask and keypoints, times
//         proxy.bbox_scale (1.2), resized to the encoding's resolution;
//         joints below proxy.joint_threshold (0.025, the paper's t) are
//         dropped.
//  - "files": keypoints from a COCO-format keypoint JSON file (images +
//    annotations) or a folder of OpenPose JSON files (BODY_25, COCO-18 or
//    COCO-17 layouts), and silhouettes from a folder of mask PNGs named after
//    the images, for users with their own detector. Steps 4 and 5 as above.
//
// Errors: an image without a usable person throws NoPersonError (one line,
// naming the image), which callers can catch to skip that image; other
// per-image problems (missing mask or keypoints for an image, size mismatch)
// throw mshape::Error naming the image and file. Construction errors (missing
// model files, bad keypoint file) throw mshape::Error.

#include <array>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/error.h"
#include "core/options.h"
#include "encoding/proxy.h"

namespace mshape::proxy {

class NoPersonError : public mshape::Error {
 public:
  using mshape::Error::Error;
};

// MoveNet variant of the embedded front end.
enum class KeypointModel { kThunder, kLightning };
MSHAPE_ENUM_NAMES(KeypointModel, {KeypointModel::kThunder, "thunder"},
                  {KeypointModel::kLightning, "lightning"})

// Segmentation of the embedded front end (proxy/detectors.h), chosen by
// `bench masks` and the demo's fit on photos (docs/detectors.md, "Which
// segmentation"):
//  - blazepose: the segmentation output of BlazePose GHUM full
//    (blazepose-full.json), made for whole bodies;
//  - selfie: MediaPipe selfie segmentation (selfie.json), made for video
//    calls: it loses thin limbs held away from the body;
//  - both: their per-pixel maximum;
//  - auto (default): BlazePose where the legs are in the photo (both knees and
//    ankles pass score_threshold and edge_margin, below) and its
//    person-presence score reaches presence_threshold; the selfie model
//    otherwise (a body cut by the photo's edge, e.g. a half-length portrait,
//    where BlazePose loses the part next to the cut).
enum class SegmentationModel { kBlazePose, kSelfie, kBoth, kAuto };
MSHAPE_ENUM_NAMES(SegmentationModel, {SegmentationModel::kBlazePose, "blazepose"},
                  {SegmentationModel::kSelfie, "selfie"}, {SegmentationModel::kBoth, "both"},
                  {SegmentationModel::kAuto, "auto"})
// The model files in EmbeddedOptions::models_dir that `m` loads, BlazePose's
// first: {"blazepose-full.json"}, {"selfie.json"} or both.
std::vector<std::string> segmentation_model_files(SegmentationModel m);

// Where detections come from (FrontEndOptions::type).
enum class FrontEndType { kEmbedded, kFiles };
MSHAPE_ENUM_NAMES(FrontEndType, {FrontEndType::kEmbedded, "embedded"}, {FrontEndType::kFiles, "files"})

struct EmbeddedOptions {
  std::string models_dir = "data/models/detectors";  // scripts/fetch_models.sh
  KeypointModel keypoint_model = KeypointModel::kThunder;  // thunder (256²) or lightning (192²)
  SegmentationModel segmentation_model = SegmentationModel::kAuto;  // blazepose|selfie|both|auto
  double presence_threshold = 0.5;  // auto: BlazePose's presence score below this -> selfie
  bool refine = true;           // second MoveNet pass on a crop around the first pass's joints
  double refine_margin = 1.5;   // refine crop side = keypoint box side * this
  double segment_margin = 1.3;  // segmentation crop side = keypoint box side * this
  double mask_threshold = 0.4;  // person probability above this is silhouette
  double person_score = 0.2;    // keypoints at least this confident locate the person
  int min_keypoints = 4;        // fewer such keypoints: NoPersonError
  // Which detections reach the proxy (step 5). MoveNet scores are on their
  // own scale, not the paper's Keypoint R-CNN maxima that t = 0.025 was set
  // for: a joint scoring below score_threshold is left out of the proxy. And
  // MoveNet cannot place a joint outside its input, so a joint beyond the
  // photo's edge lands on the edge: a detection within edge_margin x
  // max(W, H) of the edge is left out too. Both chosen by `bench keypoints`
  // (docs/detectors.md, "Which joints reach the proxy"); 0 turns a rule off.
  // FrontEndResult::keypoints keeps the raw scores.
  double score_threshold = 0.3;
  double edge_margin = 0.01;
  void visit(OptionsVisitor& v) {
    v.field("models_dir", models_dir);
    v.field("keypoint_model", keypoint_model);
    v.field("segmentation_model", segmentation_model);
    v.field("presence_threshold", presence_threshold);
    v.field("refine", refine);
    v.field("refine_margin", refine_margin);
    v.field("segment_margin", segment_margin);
    v.field("mask_threshold", mask_threshold);
    v.field("person_score", person_score);
    v.field("min_keypoints", min_keypoints);
    v.field("score_threshold", score_threshold);
    v.field("edge_margin", edge_margin);
  }
  void check() const;
};

struct FilesOptions {
  // A COCO keypoint JSON file ({"images": [{id, file_name}], "annotations":
  // [{image_id, keypoints[51], ...}]}; a third value in {0,1,2} is COCO's
  // visibility flag (v > 0 -> confidence 1), anything else a score), or a
  // folder of OpenPose files "<stem>_keypoints.json" or "<stem>.json".
  std::string keypoints;
  std::string masks;          // folder of "<stem>.png" (person > half the mask's max)
  double person_score = 0.2;  // as EmbeddedOptions (person selection)
  void visit(OptionsVisitor& v) {
    v.field("keypoints", keypoints);
    v.field("masks", masks);
    v.field("person_score", person_score);
  }
  void check() const;
};

struct FrontEndOptions {
  FrontEndType type = FrontEndType::kEmbedded;  // embedded | files
  // How the detections are read (bbox_scale, joint_threshold,
  // drop_out_of_frame: front_end.proxy.*). The encoding (resolution, σ,
  // supersampling) is not a user key: it is the network's, passed to
  // make_front_end from the model file.
  encoding::ProxyInputOptions proxy;
  EmbeddedOptions embedded;
  FilesOptions files;
  void visit(OptionsVisitor& v) {
    v.field("type", type);
    v.field("proxy", proxy);
    v.field("embedded", embedded);
    v.field("files", files);
  }
  void check() const;
};

struct FrontEndResult {
  encoding::Proxy proxy;                  // [18,R,R] and the crop transform (photo -> crop pixels)
  std::array<float, 17 * 3> keypoints{};  // (x, y, score), photo pixels, COCO-17 order, raw
  cv::Mat mask;                           // [H,W] CV_8UC1 0/255: the selected person
  cv::Mat probability;        // [H,W] CV_32FC1 person probability (embedded), else empty
  int width = 0, height = 0;  // the photo's size
  double keypoint_ms = 0, segment_ms = 0, total_ms = 0;  // time spent (benchmark split)
};

class ProxyFrontEnd {
 public:
  virtual ~ProxyFrontEnd() = default;
  // `rgb`: CV_8UC3 RGB photo (io::load_image_rgb); `name`: its file name (the
  // files front end looks it up by name; messages name it). Thread-safe.
  virtual FrontEndResult process(const cv::Mat& rgb, const std::string& name) const = 0;
  virtual std::string describe() const = 0;  // one line for logs
};

// Checks `options` and `encoding` and loads the models / keypoint files. The
// proxies come out in `encoding` (the model's: ModelInfo::encoding).
std::unique_ptr<ProxyFrontEnd> make_front_end(const FrontEndOptions& options,
                                              const encoding::ProxyEncoding& encoding);

// Person selection and the proxy from a person-probability or 0/255 mask
// [H,W] (CV_8UC1 or CV_32FC1; person where > threshold * max for 8-bit, >
// threshold for float) and keypoints (x, y, score) in the same pixels; shared
// by both front ends. Throws NoPersonError naming `name` if fewer than
// `min_keypoints` keypoints reach `person_score` or no mask component is left.
FrontEndResult build_proxy(const cv::Mat& mask, double threshold,
                           const std::array<float, 17 * 3>& keypoints, double person_score,
                           int min_keypoints, const encoding::ProxyEncoding& encoding,
                           const encoding::ProxyInputOptions& input, const std::string& name);

// OpenPose pose_keypoints_2d (75 = BODY_25, 54 = COCO-18, 51 = COCO-17
// values) to COCO-17 (x, y, score). Throws on another length.
std::array<float, 17 * 3> openpose_to_coco17(const std::vector<double>& values,
                                             const std::string& name);

}  // namespace mshape::proxy

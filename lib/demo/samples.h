#pragma once
// The embedded sample group (data/samples/): photo-like renders of one open
// body model subject in four poses and views, coloured as a dressed person
// (skin, hair, shirt, trousers, shoes) on a wall-and-floor background and
// Lambert-shaded, so a person detector finds them. Each render also yields
// its exact silhouette and COCO-17 keypoints (sidecars for the files front
// end and for tests). Fully deterministic (no random numbers).
//
//   data/samples/<name>.jpg                      the photo (JPEG, quality 90)
//   data/samples/masks/<name>.png                silhouette, 0 / 255
//   data/samples/annotations/keypoints.json      COCO keypoint file: "images" [{id,
//                                                file_name, width, height}], "annotations"
//                                                [{image_id, category_id 1, keypoints [x, y,
//                                                v] x 17 (v = 2 in frame, 0 outside),
//                                                num_keypoints, bbox}]
// i.e. what the "files" front end reads (proxy/front_end.h):
//   --set front_end.type=files --set front_end.files.keypoints=<dir>/annotations/keypoints.json
//   --set front_end.files.masks=<dir>/masks
// (written by write_sample_group; `make_samples` regenerates the folder).

#include <array>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "body/body_model.h"

namespace mshape::demo {

struct SampleRender {
  std::string name;                  // file stem, e.g. "sample_1_front"
  cv::Mat rgb;                       // CV_8UC3 RGB
  cv::Mat mask;                      // CV_8UC1, 255 = person
  std::array<float, 17 * 3> joints;  // COCO-17 (x, y, visibility 2 = in frame / 0), pixels
  cv::Mat parts;                     // CV_32SC1 SMPL part label 0..23 of the surface seen, -1 = none
};

struct SampleOptions {
  int width = 360, height = 480;  // pixels (portrait, like a phone photo)
  std::array<float, 10> betas = {0.6f, -0.4f, 0.8f, 0.5f, 0, 0, 0, 0, 0, 0};  // the subject
};

// One photo-like render of `shot` (pose [72] axis-angle, root first, body
// frame; betas of the subject) with the sample group's camera (focal 1.4 x
// height, body 3.3 m away), clothes, lighting and background. Deterministic.
struct PhotoShot {
  std::string name;
  std::vector<float> pose;     // [72] radians
  std::array<float, 10> betas{};
};
SampleRender render_photo(body::BodyModelImpl& body, const PhotoShot& shot,
                          const SampleOptions& options = {});

// The four renders (front, walking three-quarter view, side with arms up, back
// three-quarter). `body` is the open body model (or any SMPL-format model with
// part labels), float32 CPU.
std::vector<SampleRender> render_sample_group(body::BodyModelImpl& body,
                                              const SampleOptions& options = {});

// Writes the group in the layout above (atomically, folders created) and
// returns the photo paths.
std::vector<std::string> write_sample_group(const std::string& out_dir,
                                            const std::vector<SampleRender>& renders);

}  // namespace mshape::demo

#pragma once
// SSP-3D (Sengupta et al., BMVC 2020; https://github.com/akashsengupta1997/SSP-3D):
// reader for the dataset as distributed, and the multi-image evaluation groups
// of the paper's supplementary ("SSP-3D Evaluation Groups").
//
// Layout under the root folder (REFERENCE.md "SSP-3D layout"):
//   labels.npz        fnames [N] strings, shapes [N,10], poses [N,72],
//                     cam_trans [N,3], joints2D [N,17,3], bbox_centres [N,2],
//                     bbox_whs [N], genders [N] ('m'/'f')   (N = 311 in the release)
//   images/<fname>       512x512 RGB
//   silhouettes/<fname>  512x512 silhouette (PNG, nonzero = person)
//
// Conventions, as in the dataset's own code (data/ssp3d_dataset.py,
// visualisation.py, utils/cam_utils.py):
//   - poses[:, 0:3] is the global orientation and already includes the
//     camera flip: vertices are put in the camera frame of render/camera.h by
//     p_cam = p_posed + cam_trans (no extra rotation); focal length 5000 px,
//     principal point at the image centre (kSsp3dFocalLength);
//   - joints2D[k] = (x, y, confidence): x = column, y = row, pixels; COCO-17
//     order (synth/augment.h);
//   - bbox_centres = (row, col) ("vertical, horizontal" in the successor's
//     batch_crop_opencv_affine), bbox_whs = side of the tight square box.
//     Ssp3dDataset keeps them as stored; proxy.h's crop takes (x, y).
//
// Subjects: the pseudo ground truth was fitted with one shape per subject
// ("multi-frame optimisation with shape consistency between frames"), so a
// subject's images share one `shapes` row and identical rows identify a
// subject (grouping = "shapes", the default). "fname_prefix" groups by the
// file name with its trailing "_<digits>.<ext>" removed instead (for copies of
// the data whose shapes were rounded or perturbed). See docs/data.md.

#include <cstdint>
#include <string>
#include <vector>

#include <ATen/core/Tensor.h>

#include "core/options.h"

namespace mshape::data {

constexpr const char* kSsp3dUrl = "https://github.com/akashsengupta1997/SSP-3D";
constexpr double kSsp3dFocalLength = 5000.0;  // pixels at kSsp3dImageSize
constexpr int kSsp3dImageSize = 512;
constexpr int kNumCoco = 17;

// How images are grouped into subjects (above).
enum class Ssp3dGrouping { kShapes, kFnamePrefix };
MSHAPE_ENUM_NAMES(Ssp3dGrouping, {Ssp3dGrouping::kShapes, "shapes"},
                  {Ssp3dGrouping::kFnamePrefix, "fname_prefix"})

struct Ssp3dOptions {
  std::string root;                 // folder holding labels.npz, images/, silhouettes/
  bool check_files = true;          // every images/<fname> and silhouettes/<fname> must exist
  Ssp3dGrouping grouping = Ssp3dGrouping::kShapes;  // subject grouping (above)
  void visit(OptionsVisitor& v) {
    v.field("root", root);
    v.field("check_files", check_files);
    v.field("grouping", grouping);
  }
  void check() const;
};

struct Ssp3dDataset {
  std::string root;
  std::vector<std::string> fnames;  // [N]
  at::Tensor shapes;                // [N,10] float32, SMPL betas
  at::Tensor poses;           // [N,72] float32 axis-angle (global orientation first, see above)
  at::Tensor cam_trans;       // [N,3] float32 metres, camera frame
  at::Tensor joints2d;        // [N,17,3] float32 (x, y, confidence), pixels of the 512² image
  at::Tensor bbox_centres;    // [N,2] float32 (row, col) pixels, as stored
  at::Tensor bbox_whs;        // [N] float32 pixels, side of the tight square box
  std::vector<char> genders;  // [N] 'm' or 'f'
  std::vector<int> subject;   // [N] subject id 0..num_subjects-1 (order of first appearance)
  int num_subjects = 0;

  int64_t size() const { return int64_t(fnames.size()); }
  std::string image_path(int64_t i) const;       // root/images/<fname>
  std::string silhouette_path(int64_t i) const;  // root/silhouettes/<fname>
};

// Loads and validates root/labels.npz (every key's presence, dtype class and
// shape, N consistent across keys; genders 'm'/'f'), and, with check_files,
// that every referenced image and silhouette exists. Errors are one line and
// name the file and key, e.g.
//   ".../labels.npz: key 'shapes': expected shape [N,10] with N=311 (from 'fnames'), got [311,9]"
// and a missing file or folder says where SSP-3D comes from (kSsp3dUrl) and
// that it must be placed at --data-root.
Ssp3dDataset load_ssp3d(const Ssp3dOptions& options);

// Subject ids per row: identical `shapes` rows (exact float equality) share a
// subject; ids in order of first appearance. shapes: [N,K] float32/float64.
std::vector<int> subjects_from_shapes(const at::Tensor& shapes);
// Subject ids from file names: the name without its extension and without a
// trailing "_<digits>" (or "-<digits>") suffix; ids in order of first appearance.
std::vector<int> subjects_from_fname_prefix(const std::vector<std::string>& fnames);

struct EvalGroup {
  int subject = 0;
  std::vector<int64_t> indices;  // dataset rows, at most max_group_size
};

// The paper's evaluation groups: for each subject, its images are shuffled
// with Rng(seed, stream_id("eval_groups"), subject) (Fisher-Yates with
// Rng::randint, identical on every platform, unlike std::shuffle) and split
// into consecutive groups of max_group_size, the last one holding the
// remainder (6 images, N = 4 -> 4 + 2). The shuffle does not depend on N, so
// for one seed the groups for N = 1..5 are cut from the same permutation.
// Groups are ordered by subject, then position. Every index appears in
// exactly one group. subject_of: [N] ids >= 0; max_group_size >= 1.
std::vector<EvalGroup> make_eval_groups(const std::vector<int>& subject_of, int max_group_size,
                                        uint64_t seed);

}  // namespace mshape::data

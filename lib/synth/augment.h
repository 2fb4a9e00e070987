#pragma once
// Proxy-representation augmentations of the paper (supplementary table
// "synthetic training data augmentations") and joint visibility, on one
// sample at a time (plain arrays); the proxy itself is drawn by
// encoding::draw_proxy (encoding/encoding.h) from proxy_planes().
//
// Conventions: images are row-major [H,W]; 2D joints are pixel coordinates
// in the continuous frame of render/camera.h (pixel (col,row) covers
// [col,col+1) x [row,row+1)), COCO-17 order: nose, l-eye, r-eye, l-ear,
// r-ear, l-shoulder, r-shoulder, l-elbow, r-elbow, l-wrist, r-wrist, l-hip,
// r-hip, l-knee, r-knee, l-ankle, r-ankle ("left" = the person's left).
// Pixel sizes in the options are given at the paper's 256 x 256 and scaled
// by (image size / 256) at use (areas by its square).
//
// Visibility rule (ω, documented in docs/synthetic_data.md): joint k is
// visible iff
//   (1) its projection lies inside the image (0 <= u < W, 0 <= v < H);
//   (2) it does not fall inside an occluder (occlusion box, half-image);
//   (3) at least `min_pixels` silhouette pixels remain, after all silhouette
//       occlusions, in the (2r+1) x (2r+1) window centred on its pixel
//       (the successor's "> 50 pixels of body around the joint" rule; this
//       catches joints whose body part was removed);
//   (4) it was not removed by 2D-joint removal.
// With visibility_own_part (issue #14 point 5; default off = the rule above),
// rule (3) counts only pixels whose part label is one of the joint's OWN
// parts (kCocoJointParts: e.g. the left elbow's are the left upper arm and
// forearm), so a joint hidden behind another part of the body (an elbow
// behind the torso, the far arm in a side view) is not visible.
// Input-side corruptions (noise, L/R swap) change only what is drawn into
// the heatmaps, never the targets (joints, ω).

#include <array>
#include <cstdint>
#include <vector>

#include "core/options.h"
#include "core/random.h"
#include "encoding/encoding.h"

namespace mshape::synth {

constexpr int kNumCoco = encoding::kNumJoints;
constexpr int kNumParts = 24;
// COCO pairs swapped by the L/R swap: shoulders, elbows, wrists, hips, knees, ankles.
constexpr std::array<std::array<int, 2>, 6> kLrSwapPairs = {
    {{5, 6}, {7, 8}, {9, 10}, {11, 12}, {13, 14}, {15, 16}}};

// The SMPL parts (part labels 0..23 = the skinning joints: 0 pelvis, 1/2
// left/right hip (thigh), 4/5 knee (shin), 7/8 ankle, 10/11 foot, 13/14
// collar, 15 head, 16/17 shoulder (upper arm), 18/19 elbow (forearm), 20/21
// wrist, 22/23 hand) that count as COCO joint k's own for the self-occlusion
// visibility rule; -1 pads. The limb's parts on either side of the joint; the
// torso and pelvis (parts 0, 3, 6, 9, 12) belong to no joint, since the same
// label covers both sides of the body.
// clang-format off
constexpr std::array<std::array<int, 3>, kNumCoco> kCocoJointParts = {{
    {15, -1, -1}, {15, -1, -1}, {15, -1, -1}, {15, -1, -1}, {15, -1, -1},  // face
    {13, 16, -1}, {14, 17, -1},                                            // shoulders
    {16, 18, -1}, {17, 19, -1},                                            // elbows
    {18, 20, 22}, {19, 21, 23},                                            // wrists
    {1, -1, -1},  {2, -1, -1},                                             // hips
    {1, 4, -1},   {2, 5, -1},                                              // knees
    {4, 7, 10},   {5, 8, 11},                                              // ankles
}};
// clang-format on

// Discs drawn on a mask (MaskErrorOptions' holes and blobs): with
// probability `prob`, 1..max_count discs of radius U(0.5, 1) * size * h.
struct MaskDiscOptions {
  double prob = 0;
  int max_count = 1;
  double size = 0.1;  // a fraction of the person's height h
  void visit(OptionsVisitor& v);
  void check() const;
};

// Segmentation errors of a real front end, reproduced on the exact
// silhouette (issue #14 point 6; measured by `bench masks`, docs/detectors.md
// "How the embedded masks differ from exact ones"). Input-side only: the
// targets (joints, ω) and the part map are unchanged. Sizes are fractions of
// the person's height h (the silhouette's bounding-box height before the
// occlusions), so they mean the same at every proxy resolution and framing.
// All probabilities 0 (the default) = off, and the chain draws no random
// number for this step: the generator's output is the same as without it.
// The other defaults are the embedded front end's errors on renders at 96²
// (`bench masks --resolution 96`); configs/cpu_masks.yaml turns them on with
// the measured probabilities (boundary 1, holes 0.07, blobs 0.03).
struct MaskErrorOptions {
  // Boundary: with probability boundary_prob the silhouette (its soft
  // coverage when supersampled) is blurred by a Gaussian of σ =
  // U(sigma_min, sigma_max) * h and re-thresholded at τ = U(threshold_min,
  // threshold_max): τ < 0.5 grows the mask by a smooth margin and fills
  // narrow gaps (between the legs, arm and torso), τ > 0.5 shrinks it and
  // thins or drops thin parts (wrists, hands, feet). threshold_noise > 0
  // adds to τ a smooth random field (std threshold_noise, correlation length
  // 0.03 h), so one edge goes out here and in there, as a segmenter's does.
  double boundary_prob = 0;
  double sigma_min = 0.005;
  double sigma_max = 0.009;
  double threshold_min = 0.42;
  double threshold_max = 0.55;
  double threshold_noise = 0.09;
  // Holes: discs centred on silhouette pixels, removed.
  MaskDiscOptions holes{0, 1, 0.1};
  // Blobs: discs centred on boundary pixels of the silhouette, added
  // (background merged into the person).
  MaskDiscOptions blobs{0, 1, 0.08};
  bool active() const { return boundary_prob > 0 || holes.prob > 0 || blobs.prob > 0; }
  void visit(OptionsVisitor& v);
  void check() const;
};

struct AugmentOptions {
  double part_occlusion_prob = 0.1;   // per part, each of the 24: remove its pixels
  double occlusion_box_prob = 0.5;    // one box per sample
  double occlusion_box_size = 48.0;   // side, pixels at 256^2
  double half_image_prob = 0.05;      // zero the top, bottom, left or right half
  double joint_removal_prob = 0.1;    // per joint
  double joint_noise = 8.0;           // uniform +-, pixels at 256^2, each coordinate
  double lr_swap_prob = 0.1;          // per pair (6 pairs), heatmaps only
  int visibility_radius = 8;          // r of the window, pixels at 256^2
  double visibility_min_pixels = 50;  // silhouette pixels in the window, at 256^2
  // Rule (3) counts only the joint's own parts' pixels (self-occlusion);
  // false = any silhouette pixel (the paper's generator, the checkpoint's data).
  bool visibility_own_part = false;
  // With visibility_own_part: a joint hidden behind the body itself (rule (3)
  // fails on its own parts but holds on the whole silhouette) is still drawn
  // into the input heatmaps with this probability, at its true position plus
  // the joint noise, as the front end's detector guesses such joints
  // (`bench keypoints`: 87.5 % of them kept at its default rule, median error
  // 0.028 of the height); its target ω stays 0. 0 = never (draws nothing).
  double self_hidden_input_prob = 0;
  MaskErrorOptions mask;  // segmentation errors (default off)
  void visit(OptionsVisitor& v);
  void check() const;
};

struct Rect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // pixel columns [x0,x1), rows [y0,y1), clipped
  bool contains(double u, double v) const { return u >= x0 && u < x1 && v >= y0 && v < y1; }
};

// One sample while it is being corrupted.
struct SampleFrame {
  int width = 0, height = 0;
  std::vector<uint8_t> silhouette;  // [H*W] 0/1
  // [H*W] fraction of the pixel covered by the body, 0..1, when rendered
  // supersampled (synth.supersample > 1); empty otherwise. Augmentations
  // zero it wherever they zero the silhouette; the proxy's channel 0 is then
  // this soft coverage instead of the 0/1 silhouette.
  std::vector<float> coverage;
  std::vector<int32_t> parts;                      // [H*W] part label 0..23, -1 background
  std::array<float, kNumCoco * 2> joints{};        // targets, pixels (u, v)
  std::array<uint8_t, kNumCoco> visible{};         // ω targets
  std::array<float, kNumCoco * 2> input_joints{};  // drawn into heatmaps
  std::array<uint8_t, kNumCoco> input_visible{};
  // Joints that rule (3) hides on their own parts only (visibility_own_part):
  // behind another part of the body, not behind an occluder.
  std::array<uint8_t, kNumCoco> self_hidden{};
  std::vector<Rect> occluders;  // rectangles zeroed so far
  std::array<uint8_t, kNumParts> removed_parts{};
  std::array<uint8_t, kNumCoco> removed_joints{};
  std::array<uint8_t, 6> swapped_pairs{};
  double scale() const { return width / 256.0; }  // pixel-size scale vs the paper
};

// Each augmentation draws its random numbers from `rng` whether or not it
// fires (a Bernoulli first, then its parameters only if it fires), so the
// streams of later steps shift only with the augmentation's own outcome.

// Body-part occlusion: each of the 24 parts with probability p; removes its
// pixels from the silhouette (and the part map).
void occlude_parts(SampleFrame& s, double prob, Rng& rng);
// Occlusion box: with probability p a square of side size*scale() (clipped to
// the image), its centre uniform over the silhouette's bounding box (the whole
// image if the silhouette is empty), zeroed; recorded in s.occluders.
void occlusion_box(SampleFrame& s, double prob, double size256, Rng& rng);
// Half-image occlusion: with probability p the top, bottom, left or right half
// (uniformly) is zeroed; recorded in s.occluders.
void half_image_occlusion(SampleFrame& s, double prob, Rng& rng);
// Zeroes a rectangle and records it (used by the two above; public for tests).
void apply_occluder(SampleFrame& s, const Rect& r);

// ω from rules (1)-(3) above (rule (3) on the joint's own parts, s.parts,
// when own_part); sets s.visible (and copies joints/visibility to the input
// side).
void compute_visibility(SampleFrame& s, int radius256, double min_pixels256, bool own_part = false);
// 2D joint removal: each joint with probability p becomes invisible (rule 4).
void remove_joints(SampleFrame& s, double prob, Rng& rng);
// Self-hidden joints in the input: each joint with s.self_hidden set (and
// not removed by joint removal) gets input_visible = 1 with probability p;
// targets unchanged. Draws nothing when p <= 0.
void draw_self_hidden(SampleFrame& s, double prob, Rng& rng);
// Joint noise: input joints += U(-a, a) * scale() per coordinate.
void joint_noise(SampleFrame& s, double amplitude256, Rng& rng);
// L/R swap: each pair with probability p exchanges its input joints and input
// visibilities; targets unchanged.
void lr_swap(SampleFrame& s, double prob, Rng& rng);

// Segmentation errors (MaskErrorOptions above) on the silhouette and its
// coverage; `person_height` is h in pixels (≤ 0 or an empty silhouette: no
// change). Draws nothing from `rng` when !o.active(); otherwise one Bernoulli
// per kind, then that kind's parameters only if it fires.
void mask_errors(SampleFrame& s, const MaskErrorOptions& o, double person_height, Rng& rng);
// Height in pixels of the silhouette's bounding box (0 if empty).
int silhouette_height(const SampleFrame& s);

// Runs the whole chain in the paper's order: part occlusion, occlusion box,
// half-image occlusion, visibility, joint removal, (self-hidden joints drawn,
// beyond the paper), joint noise, L/R swap;
// then, beyond the paper, the segmentation errors (last, so that the other
// steps' random streams do not depend on them).
void augment(SampleFrame& s, const AugmentOptions& opt, Rng& rng);

// The proxy of a corrupted sample (its silhouette or coverage, input joints
// and input visibility) for encoding::draw_proxy (encoding/encoding.h).
encoding::ProxyPlanes proxy_planes(const SampleFrame& s);

}  // namespace mshape::synth

#pragma once
// Pose sources for synthetic training data (torch-free header).
//
// A pose is SMPL's 72 axis-angle values: [0,3) global orientation (root, in
// the body frame: y up, facing +z, left at +x), [3,72) the 23 body joints in
// SMPL order (L hip, R hip, spine1, L knee, R knee, spine2, L ankle, R ankle,
// spine3, L foot, R foot, neck, L collar, R collar, head, L shoulder,
// R shoulder, L elbow, R elbow, L wrist, R wrist, L hand, R hand), radians.
//
// Two sources:
//  * NpzPoseSource: a dataset of SMPL poses, `poses` [N,72] (optional
//    `fnames` [N]) in an .npz file, e.g. exported from AMASS, UP-3D or 3DPW;
//  * PoseSampler: a built-in sampler of plausible poses (per-joint
//    anatomical limits, families standing / walking / sitting / reaching /
//    crouching with random amplitudes; optional in-the-wild families,
//    left/right mirroring and a per-dimension spread floor), so that
//    training needs no dataset.
// Both draw everything from the caller's Rng, so a pose is a pure function of
// the generator state (deterministic for a (seed, sample index) pair).

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "core/options.h"
#include "core/random.h"

namespace mshape::synth {

constexpr int kPoseDim = 72;      // global orientation + 23 joints, axis-angle
constexpr int kBodyPoseDim = 69;  // 23 joints
constexpr int kSmplJoints = 24;

// Global orientation sampling (applied by both sources unless the dataset's
// own orientation is kept): R = R_y(yaw) R_x(pitch) R_z(roll), body frame.
struct GlobalOrientOptions {
  double yaw_min = -3.14159265358979323846;  // radians, uniform over the full circle
  double yaw_max = 3.14159265358979323846;
  double pitch_std = 0.15;  // radians, N(0, std^2): lean forward/back
  double roll_std = 0.10;   // radians, N(0, std^2): lean sideways
  void visit(OptionsVisitor& v);
  void check() const;
};

// Families of the built-in sampler. The first five are the original ones;
// the rest cover in-the-wild photos and have weight 0 by default, so that the
// default sampler draws exactly what it drew before they existed.
enum class PoseFamily {
  kStanding = 0,
  kWalking,
  kSitting,
  kReaching,
  kCrouching,
  kRunning,       // running stride: deep hip/knee swing, bent elbows, forward lean
  kLunge,         // one leg forward and bent, the other back
  kKick,          // front or side kick on one leg
  kSquat,         // deep squat, knees apart, torso upright-ish, arms forward
  kSittingFloor,  // sitting on the ground: legs forward or crossed
  kTwisting,      // torso twisted and bent sideways through the spine and neck
  kArmsFree,      // each arm anywhere in its joint-limit box ("every sector")
  kOneLeg,        // one-leg stance: the other knee up, leg back, to the side or tree pose
};
constexpr int kNumPoseFamilies = 13;
constexpr int kNumLegacyPoseFamilies = 5;  // standing .. crouching
const char* pose_family_name(PoseFamily f);

struct PoseSamplerOptions {
  // Relative weights of the families in PoseFamily order (standing, walking,
  // sitting, reaching, crouching, running, lunge, kick, squat, sitting_floor,
  // twisting, arms_free, one_leg). Either all 13 or the first 5 (older
  // configs; the rest are then 0). The new families default to 0.
  std::vector<double> family_weights = {0.25, 0.25, 0.15, 0.20, 0.15, 0, 0, 0, 0, 0, 0, 0, 0};
  // Amplitude of the per-joint random deviation added to each family's base
  // pose (radians, std of a Gaussian, scaled per joint by its range); 0 gives
  // the family templates with only their own randomised parameters.
  double jitter = 0.12;
  // Probability that a sample is replaced by its left/right mirror image
  // (mirror_body_euler). 0 (default) draws nothing extra; > 0 draws one
  // Bernoulli per sample after the body joints, before the orientation.
  double mirror_probability = 0.0;
  // Floor on the spread of every body-joint dimension (radians; 0 = off, the
  // default). With f > 0: each limit interval narrower than 5f is widened to
  // 5f about its centre (pose_limits), and the per-joint deviation has std at
  // least 1.25f, so that every dimension of the axis-angle output has a std
  // >= f (docs/synthetic_data.md "Spread floor"). Must be <= 0.2.
  double min_std = 0.0;
  GlobalOrientOptions global_orient;
  void visit(OptionsVisitor& v);
  void check() const;
};

// Interface: fills pose[72] for one sample.
class PoseSource {
 public:
  virtual ~PoseSource() = default;
  virtual void sample(Rng& rng, float* pose72) const = 0;
  virtual std::string describe() const = 0;
};

// Anatomical limits per SMPL joint as Euler angles (radians) in the joint's
// rest frame: the joint rotation is R = R_x(ax) R_y(ay) R_z(az). Sign
// conventions (body frame): hip flexion (thigh forward) ax < 0, knee flexion
// ax > 0, spine/neck flexion forward ax > 0, left shoulder lowering az < 0
// (right: az > 0), left elbow flexion ay < 0 (right: ay > 0); right-side
// joints mirror the left as (ax, -ay, -az).
struct JointLimits {
  std::array<double, 3> lo{};  // ax, ay, az
  std::array<double, 3> hi{};
};
// Limits for joints 0..23 (entry 0, the root, is unbounded and unused).
const std::array<JointLimits, kSmplJoints>& joint_limits();
// The limits the sampler clamps to under a spread floor `min_std`: the
// joint_limits() with every interval narrower than 5·min_std widened to that
// width about its centre (min_std = 0: joint_limits() unchanged). Mirror
// symmetric like joint_limits().
std::array<JointLimits, kSmplJoints> pose_limits(double min_std);

// SMPL left/right partner of joint j (itself for the centre joints).
int mirror_joint(int j);
// Left/right mirror image (reflection x -> -x of the body frame) of Euler
// angles [24][3] in place: joint j takes its partner's (ax, -ay, -az). The
// root entry is mirrored in place.
void mirror_body_euler(double euler[kSmplJoints][3]);
// Mirror image of an axis-angle pose[72] (global orientation included): the
// reflection conjugates every rotation, axis (x, y, z) -> (x, -y, -z), and
// joint j takes its partner's rotation. out may not alias in.
void mirror_pose(const float* in72, float* out72);
// That reflection as a signed permutation of the 72 entries (joint-major,
// root first): mirror_pose(in)[c] = sign[c] · in[source[c]]. The one home of
// the rule for callers that mirror whole tensors (pipeline::mirror_prediction).
struct PoseMirror {
  std::array<int, 3 * kSmplJoints> source{};
  std::array<float, 3 * kSmplJoints> sign{};
};
const PoseMirror& pose_mirror();

// Axis-angle of R_x(ax) R_y(ay) R_z(az); out[3].
void euler_xyz_to_axis_angle(double ax, double ay, double az, float* out);
// Axis-angle of R_y(yaw) R_x(pitch) R_z(roll); out[3].
void yaw_pitch_roll_to_axis_angle(double yaw, double pitch, double roll, float* out);
// Draws a global orientation (axis-angle, out[3]).
void sample_global_orient(const GlobalOrientOptions& opt, Rng& rng, float* out);

class PoseSampler : public PoseSource {
 public:
  explicit PoseSampler(PoseSamplerOptions opt = {});
  void sample(Rng& rng, float* pose72) const override;
  // Same, with a given family; body joints only are family-dependent.
  void sample_family(PoseFamily family, Rng& rng, float* pose72) const;
  // Euler angles [24][3] before conversion (for tests: all within limits()),
  // the mirror draw included.
  void sample_euler(PoseFamily family, Rng& rng, double euler[kSmplJoints][3]) const;
  PoseFamily sample_family_id(Rng& rng) const;
  std::string describe() const override;
  // The limits this sampler clamps to (pose_limits(options.min_std)).
  const std::array<JointLimits, kSmplJoints>& limits() const { return limits_; }
  const PoseSamplerOptions& options() const { return opt_; }

 private:
  PoseSamplerOptions opt_;
  std::vector<double> cum_weights_;
  std::array<JointLimits, kSmplJoints> limits_;
};

// Axis-angle of R_x(π)·R(aa), in double: R_x(π) = diag(1,−1,−1) is the fixed
// camera_from_body rotation of render/camera.h and its own inverse, so this
// maps a body-frame global orientation γ to the camera frame (R_cam =
// R_x(π)·R_body, the frame SSP-3D and SPIN's npz files store) and a
// camera-frame γ back to the body frame. Angle of the result in [0, π].
void flip_global_orient_frame(const double aa[3], double out[3]);

// Frame of an npz file's global orientation (NpzPoseOptions).
enum class OrientFrame { kCamera, kBody };
MSHAPE_ENUM_NAMES(OrientFrame, {OrientFrame::kCamera, "camera"}, {OrientFrame::kBody, "body"})

struct NpzPoseOptions {
  std::string path;                 // .npz with `poses` [N,72] (float32/64), optional `fnames`
  bool keep_global_orient = false;  // use the dataset's root rotation instead of sampling one
  // Frame of the file's γ = poses[:, 0:3], used with keep_global_orient:
  // "camera" — the camera frame of render/camera.h (x right, y down, z
  // forward): R_file = R_x(π)·R_body, as SPIN-style npz files (3DPW, H36M,
  // MPI-INF-3DHP, ...) and SSP-3D hold it; "body" — the SMPL body frame (y up,
  // facing +z) the generator uses. Converted to the body frame at load time
  // (docs/synthetic_data.md "Poses").
  OrientFrame global_orient_frame = OrientFrame::kCamera;
  GlobalOrientOptions global_orient;
  void visit(OptionsVisitor& v);
  void check() const;
};

class NpzPoseSource : public PoseSource {
 public:
  // Loads and validates the file (throws mshape::Error naming file and key);
  // γ is converted from opt.global_orient_frame to the body frame.
  explicit NpzPoseSource(NpzPoseOptions opt);
  // In-memory poses [N*72] (e.g. for tests), γ in opt.global_orient_frame
  // (converted like the file's).
  NpzPoseSource(std::vector<float> poses, NpzPoseOptions opt);
  void sample(Rng& rng, float* pose72) const override;
  std::string describe() const override;
  int64_t size() const { return int64_t(poses_.size() / kPoseDim); }
  const std::vector<std::string>& fnames() const { return fnames_; }

 private:
  NpzPoseOptions opt_;
  std::vector<float> poses_;
  std::vector<std::string> fnames_;
};

}  // namespace mshape::synth

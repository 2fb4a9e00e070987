#include "synth/pose.h"

#include "core/torch_api.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "io/npy.h"

namespace mshape::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;

// SMPL joint ids.
enum J {
  kPelvis = 0,
  kLHip,
  kRHip,
  kSpine1,
  kLKnee,
  kRKnee,
  kSpine2,
  kLAnkle,
  kRAnkle,
  kSpine3,
  kLFoot,
  kRFoot,
  kNeck,
  kLCollar,
  kRCollar,
  kHead,
  kLShoulder,
  kRShoulder,
  kLElbow,
  kRElbow,
  kLWrist,
  kRWrist,
  kLHand,
  kRHand
};

// Left joint → its right counterpart (and vice versa); -1 for centre joints.
int mirror_of(int j) {
  switch (j) {
    case kLHip:
      return kRHip;
    case kRHip:
      return kLHip;
    case kLKnee:
      return kRKnee;
    case kRKnee:
      return kLKnee;
    case kLAnkle:
      return kRAnkle;
    case kRAnkle:
      return kLAnkle;
    case kLFoot:
      return kRFoot;
    case kRFoot:
      return kLFoot;
    case kLCollar:
      return kRCollar;
    case kRCollar:
      return kLCollar;
    case kLShoulder:
      return kRShoulder;
    case kRShoulder:
      return kLShoulder;
    case kLElbow:
      return kRElbow;
    case kRElbow:
      return kLElbow;
    case kLWrist:
      return kRWrist;
    case kRWrist:
      return kLWrist;
    case kLHand:
      return kRHand;
    case kRHand:
      return kLHand;
    default:
      return -1;
  }
}

bool is_right(int j) {
  return j == kRHip || j == kRKnee || j == kRAnkle || j == kRFoot || j == kRCollar ||
         j == kRShoulder || j == kRElbow || j == kRWrist || j == kRHand;
}

// Limits in left-side / centre terms (ax, ay, az), radians; right side mirrored.
std::array<JointLimits, kSmplJoints> make_limits() {
  std::array<JointLimits, kSmplJoints> L{};
  auto set = [&](int j, double x0, double x1, double y0, double y1, double z0, double z1) {
    L[j].lo = {x0, y0, z0};
    L[j].hi = {x1, y1, z1};
  };
  set(kPelvis, -kPi, kPi, -kPi, kPi, -kPi, kPi);
  set(kLHip, -2.2, 0.6, -0.6, 0.6, -0.4, 1.0);  // flexion is ax < 0; abduction az > 0
  set(kLKnee, 0.0, 2.4, -0.05, 0.05, -0.05, 0.05);
  set(kLAnkle, -0.5, 0.7, -0.3, 0.3, -0.3, 0.3);
  set(kLFoot, -0.3, 0.3, -0.1, 0.1, -0.1, 0.1);
  set(kSpine1, -0.3, 0.6, -0.35, 0.35, -0.3, 0.3);
  set(kSpine2, -0.2, 0.4, -0.3, 0.3, -0.2, 0.2);
  set(kSpine3, -0.2, 0.4, -0.3, 0.3, -0.2, 0.2);
  set(kNeck, -0.4, 0.6, -0.5, 0.5, -0.35, 0.35);
  set(kHead, -0.3, 0.4, -0.5, 0.5, -0.3, 0.3);
  set(kLCollar, -0.15, 0.15, -0.2, 0.2, -0.3, 0.4);
  set(kLShoulder, -1.8, 1.0, -1.5, 0.6, -1.45, 1.4);  // lowering az < 0, forward ay < 0
  set(kLElbow, -0.1, 0.1, -2.5, 0.05, -0.2, 0.2);     // flexion ay < 0
  set(kLWrist, -0.5, 0.5, -0.8, 0.8, -0.5, 0.5);
  set(kLHand, -0.2, 0.2, -0.2, 0.2, -0.2, 0.2);
  for (int j = 0; j < kSmplJoints; ++j) {
    if (!is_right(j)) continue;
    const JointLimits& l = L[mirror_of(j)];
    // (ax, ay, az) → (ax, -ay, -az): the interval bounds swap and negate.
    L[j].lo = {l.lo[0], -l.hi[1], -l.hi[2]};
    L[j].hi = {l.hi[0], -l.lo[1], -l.lo[2]};
  }
  return L;
}

struct Quat {
  double w, x, y, z;
};
Quat qmul(const Quat& a, const Quat& b) {
  return {
      a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
      a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}
Quat qaxis(int axis, double angle) {
  const double s = std::sin(0.5 * angle), c = std::cos(0.5 * angle);
  Quat q{c, 0, 0, 0};
  (axis == 0 ? q.x : axis == 1 ? q.y : q.z) = s;
  return q;
}
// Unit quaternion -> axis-angle with the angle in [0, pi]. Exact down to
// tiny angles: q.x / s * angle -> 2 q.x / w as s -> 0, so only s == 0 (the
// identity) needs its own branch.
void quat_to_axis_angle(Quat q, double* out) {
  if (q.w < 0) q = {-q.w, -q.x, -q.y, -q.z};
  const double s = std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z);
  if (s < 1e-300) {
    out[0] = out[1] = out[2] = 0.0;
    return;
  }
  const double angle = 2.0 * std::atan2(s, q.w);
  out[0] = q.x / s * angle;
  out[1] = q.y / s * angle;
  out[2] = q.z / s * angle;
}
void quat_to_axis_angle(Quat q, float* out) {
  double d[3];
  quat_to_axis_angle(q, d);
  for (int k = 0; k < 3; ++k) out[k] = float(d[k]);
}

void check_finite(double v, const char* key) {
  MSHAPE_CHECK(std::isfinite(v), key, ": must be finite, got ", v);
}

}  // namespace

const char* pose_family_name(PoseFamily f) {
  switch (f) {
    case PoseFamily::kStanding:
      return "standing";
    case PoseFamily::kWalking:
      return "walking";
    case PoseFamily::kSitting:
      return "sitting";
    case PoseFamily::kReaching:
      return "reaching";
    case PoseFamily::kCrouching:
      return "crouching";
    case PoseFamily::kRunning:
      return "running";
    case PoseFamily::kLunge:
      return "lunge";
    case PoseFamily::kKick:
      return "kick";
    case PoseFamily::kSquat:
      return "squat";
    case PoseFamily::kSittingFloor:
      return "sitting_floor";
    case PoseFamily::kTwisting:
      return "twisting";
    case PoseFamily::kArmsFree:
      return "arms_free";
    case PoseFamily::kOneLeg:
      return "one_leg";
  }
  return "?";
}

int mirror_joint(int j) {
  MSHAPE_CHECK(j >= 0 && j < kSmplJoints, "synth::mirror_joint: joint ", j, " out of range");
  const int m = mirror_of(j);
  return m < 0 ? j : m;
}

// Reflection x -> -x: M R M = R(-M n, θ) for M = diag(-1, 1, 1), so both the
// Euler angles of R_x R_y R_z and the axis-angle vector map as
// (x, y, z) -> (x, -y, -z); the left and right joints swap.
const PoseMirror& pose_mirror() {
  static const PoseMirror m = [] {
    PoseMirror p;
    for (int j = 0; j < kSmplJoints; ++j)
      for (int k = 0; k < 3; ++k) {
        p.source[size_t(3 * j + k)] = 3 * mirror_joint(j) + k;
        p.sign[size_t(3 * j + k)] = k == 0 ? 1.0f : -1.0f;
      }
    return p;
  }();
  return m;
}

void mirror_body_euler(double e[kSmplJoints][3]) {
  const PoseMirror& pm = pose_mirror();
  double m[kSmplJoints][3];
  for (int c = 0; c < 3 * kSmplJoints; ++c) {
    const int s = pm.source[size_t(c)];
    m[c / 3][c % 3] = pm.sign[size_t(c)] * e[s / 3][s % 3];
  }
  for (int j = 0; j < kSmplJoints; ++j)
    for (int k = 0; k < 3; ++k) e[j][k] = m[j][k];
}

void mirror_pose(const float* in, float* out) {
  const PoseMirror& pm = pose_mirror();
  for (int c = 0; c < 3 * kSmplJoints; ++c) out[c] = pm.sign[size_t(c)] * in[pm.source[size_t(c)]];
}

std::array<JointLimits, kSmplJoints> pose_limits(double min_std) {
  std::array<JointLimits, kSmplJoints> L = joint_limits();
  if (!(min_std > 0)) return L;
  // ±2.5 floor std: a Gaussian of std 1.25·f clamped at ±2σ keeps a std of
  // ~1.2·f. Widening about the centre keeps the right side the left's mirror
  // and the centre joints' ay, az intervals symmetric.
  const double width = 5.0 * min_std;
  for (int j = 1; j < kSmplJoints; ++j)
    for (int k = 0; k < 3; ++k) {
      if (L[j].hi[k] - L[j].lo[k] >= width) continue;
      const double c = 0.5 * (L[j].lo[k] + L[j].hi[k]);
      L[j].lo[k] = c - 0.5 * width;
      L[j].hi[k] = c + 0.5 * width;
    }
  return L;
}

const std::array<JointLimits, kSmplJoints>& joint_limits() {
  static const std::array<JointLimits, kSmplJoints> limits = make_limits();
  return limits;
}

void euler_xyz_to_axis_angle(double ax, double ay, double az, float* out) {
  quat_to_axis_angle(qmul(qmul(qaxis(0, ax), qaxis(1, ay)), qaxis(2, az)), out);
}

void yaw_pitch_roll_to_axis_angle(double yaw, double pitch, double roll, float* out) {
  quat_to_axis_angle(qmul(qmul(qaxis(1, yaw), qaxis(0, pitch)), qaxis(2, roll)), out);
}

void GlobalOrientOptions::visit(OptionsVisitor& v) {
  v.field("yaw_min", yaw_min);
  v.field("yaw_max", yaw_max);
  v.field("pitch_std", pitch_std);
  v.field("roll_std", roll_std);
}

void GlobalOrientOptions::check() const {
  check_finite(yaw_min, "yaw_min");
  check_finite(yaw_max, "yaw_max");
  MSHAPE_CHECK(yaw_min <= yaw_max, "yaw_min ", yaw_min, " > yaw_max ",
               yaw_max);
  MSHAPE_CHECK(pitch_std >= 0 && roll_std >= 0,
               "pitch_std and roll_std must be >= 0");
}

void sample_global_orient(const GlobalOrientOptions& opt, Rng& rng, float* out) {
  const double yaw =
      opt.yaw_min == opt.yaw_max ? opt.yaw_min : rng.uniform(opt.yaw_min, opt.yaw_max);
  const double pitch = rng.normal(0.0, 1.0) * opt.pitch_std;
  const double roll = rng.normal(0.0, 1.0) * opt.roll_std;
  yaw_pitch_roll_to_axis_angle(yaw, pitch, roll, out);
}

void PoseSamplerOptions::visit(OptionsVisitor& v) {
  v.field("family_weights", family_weights);
  v.field("jitter", jitter);
  v.field("mirror_probability", mirror_probability);
  v.field("min_std", min_std);
  v.field("global_orient", global_orient);
}

void PoseSamplerOptions::check() const {
  const int n = int(family_weights.size());
  MSHAPE_CHECK(n == kNumPoseFamilies || n == kNumLegacyPoseFamilies,
               "family_weights: expected ", kNumPoseFamilies,
               " weights (standing, walking, sitting, reaching, crouching, running, lunge, "
               "kick, squat, sitting_floor, twisting, arms_free, one_leg) or the first ",
               kNumLegacyPoseFamilies, ", got ", n);
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    const double w = family_weights[i];
    MSHAPE_CHECK(w >= 0 && std::isfinite(w), "family_weights[", i, "] (",
                 pose_family_name(PoseFamily(i)), "): must be finite and >= 0, got ", w);
    sum += w;
  }
  MSHAPE_CHECK(sum > 0, "family_weights: all weights are zero");
  MSHAPE_CHECK(jitter >= 0 && std::isfinite(jitter), "jitter: must be >= 0");
  MSHAPE_CHECK(mirror_probability >= 0 && mirror_probability <= 1,
               "mirror_probability: must be in [0, 1], got ",
               mirror_probability);
  MSHAPE_CHECK(min_std >= 0 && min_std <= 0.2,
               "min_std: must be in [0, 0.2] radians, got ", min_std);
  global_orient.check();
}

PoseSampler::PoseSampler(PoseSamplerOptions opt)
    : opt_(std::move(opt)), limits_(pose_limits(opt_.min_std)) {
  opt_.check();
  opt_.family_weights.resize(kNumPoseFamilies, 0.0);  // older 5-weight configs
  double acc = 0;
  for (double w : opt_.family_weights) cum_weights_.push_back(acc += w);
}

std::string PoseSampler::describe() const { return "built-in pose sampler"; }

PoseFamily PoseSampler::sample_family_id(Rng& rng) const {
  const double u = rng.uniform() * cum_weights_.back();
  for (int i = 0; i < kNumPoseFamilies; ++i)
    if (u < cum_weights_[i]) return PoseFamily(i);
  // u rounded up to the total: the last family with a weight (crouching for
  // the defaults, as before the new families existed).
  int last = kNumPoseFamilies - 1;
  while (last > 0 && opt_.family_weights[last] == 0) --last;
  return PoseFamily(last);
}

void PoseSampler::sample_euler(PoseFamily family, Rng& rng, double e[kSmplJoints][3]) const {
  for (int j = 0; j < kSmplJoints; ++j) e[j][0] = e[j][1] = e[j][2] = 0.0;
  auto U = [&](double a, double b) { return rng.uniform(a, b); };
  // Writes a left-side value and its mirror on the right: (ax, ay, az) on the
  // left becomes (ax, -ay, -az) on the right.
  auto both = [&](int left, double ax, double ay, double az) {
    e[left][0] = ax;
    e[left][1] = ay;
    e[left][2] = az;
    const int r = mirror_of(left);
    e[r][0] = ax;
    e[r][1] = -ay;
    e[r][2] = -az;
  };
  auto set_right = [&](int left, double ax, double ay, double az) {
    const int r = mirror_of(left);
    e[r][0] = ax;
    e[r][1] = -ay;
    e[r][2] = -az;
  };
  auto set_left = [&](int left, double ax, double ay, double az) {
    e[left][0] = ax;
    e[left][1] = ay;
    e[left][2] = az;
  };
  auto set_side = [&](int side, int left, double ax, double ay, double az) {
    if (side == 0) {
      set_left(left, ax, ay, az);
    } else {
      set_right(left, ax, ay, az);
    }
  };
  // Arms hanging, elbows slightly bent (left-side terms); `side` 0 left, 1 right.
  auto arm_down = [&](int side) {
    set_side(side, kLShoulder, U(-0.35, 0.35), U(-0.3, 0.3), U(-1.45, -0.85));
    set_side(side, kLElbow, 0.0, -U(0.0, 0.7), 0.0);
  };
  auto arm_reach = [&](int side) {
    set_side(side, kLShoulder, U(-0.6, 0.3), U(-1.45, 0.2), U(-0.6, 1.35));
    set_side(side, kLElbow, 0.0, -U(0.0, 0.5), 0.0);
    set_side(side, kLCollar, 0.0, U(-0.1, 0.1), U(0.0, 0.3));
  };
  // The new families below are written with the left side leading (left leg
  // forward, left kick, ...); mirror_probability gives the right-side ones.
  // Arm anywhere in its limit box: every sector around the shoulder, any
  // elbow bend (left-side terms).
  auto arm_free = [&](int side) {
    set_side(side, kLShoulder, U(-1.2, 0.8), U(-1.5, 0.6), U(-1.45, 1.4));
    set_side(side, kLElbow, U(-0.1, 0.1), -U(0.0, 2.4), U(-0.2, 0.2));
    set_side(side, kLCollar, 0.0, U(-0.15, 0.15), U(-0.2, 0.4));
    set_side(side, kLWrist, U(-0.4, 0.4), U(-0.6, 0.6), U(-0.4, 0.4));
  };
  // Arms out for balance: roughly horizontal, forward or sideways, elbows
  // a little bent.
  auto arm_balance = [&](int side) {
    set_side(side, kLShoulder, U(-0.5, 0.5), U(-1.2, 0.3), U(-0.8, 0.4));
    set_side(side, kLElbow, 0.0, -U(0.1, 1.0), 0.0);
  };
  // One of: hanging, balance, free (used by the leg-driven families).
  auto arm_any = [&](int side) {
    const double u = U(0.0, 1.0);
    if (u < 0.3)
      arm_down(side);
    else if (u < 0.6)
      arm_balance(side);
    else
      arm_free(side);
  };
  // Near-straight supporting leg.
  auto leg_support = [&](int side) {
    set_side(side, kLHip, U(-0.25, 0.15), U(-0.2, 0.2), U(0.0, 0.2));
    set_side(side, kLKnee, U(0.0, 0.35), 0, 0);
    set_side(side, kLAnkle, U(-0.2, 0.2), 0, 0);
  };

  switch (family) {
    case PoseFamily::kStanding: {
      arm_down(0);
      arm_down(1);
      both(kLHip, U(-0.15, 0.1), U(-0.15, 0.15), U(0.0, 0.15));
      set_right(kLHip, U(-0.15, 0.1), U(-0.15, 0.15), U(0.0, 0.15));
      both(kLKnee, U(0.0, 0.15), 0, 0);
      set_right(kLKnee, U(0.0, 0.15), 0, 0);
      break;
    }
    case PoseFamily::kWalking: {
      const double phase = U(0.0, 2.0 * kPi), a = U(0.3, 1.0), s = std::sin(phase),
                   c = std::cos(phase);
      set_left(kLHip, -0.55 * a * s, 0.0, U(0.0, 0.1));
      set_right(kLHip, 0.55 * a * s, 0.0, U(0.0, 0.1));
      set_left(kLKnee, 0.1 + 0.8 * a * std::max(0.0, -c), 0, 0);
      set_right(kLKnee, 0.1 + 0.8 * a * std::max(0.0, c), 0, 0);
      set_left(kLAnkle, 0.2 * a * s, 0, 0);
      set_right(kLAnkle, -0.2 * a * s, 0, 0);
      // Arms swing opposite to the leg on the same side.
      set_left(kLShoulder, 0.5 * a * s, U(-0.2, 0.2), U(-1.4, -1.05));
      set_right(kLShoulder, -0.5 * a * s, U(-0.2, 0.2), U(-1.4, -1.05));
      set_left(kLElbow, 0, -U(0.2, 0.8), 0);
      set_right(kLElbow, 0, -U(0.2, 0.8), 0);
      e[kSpine1][1] = 0.1 * a * s;  // counter-rotation of the torso
      break;
    }
    case PoseFamily::kSitting: {
      set_left(kLHip, U(-1.8, -1.2), U(-0.2, 0.2), U(0.0, 0.4));
      set_right(kLHip, U(-1.8, -1.2), U(-0.2, 0.2), U(0.0, 0.4));
      set_left(kLKnee, U(1.2, 1.9), 0, 0);
      set_right(kLKnee, U(1.2, 1.9), 0, 0);
      for (int side = 0; side < 2; ++side) {
        if (rng.bernoulli(0.6)) {
          arm_down(side);
        } else {  // forearms forward, resting on the thighs or a table
          set_side(side, kLShoulder, U(-0.9, -0.1), U(-0.3, 0.2), U(-1.4, -0.9));
          set_side(side, kLElbow, 0, -U(0.6, 1.6), 0);
        }
      }
      e[kSpine1][0] = U(-0.1, 0.35);
      break;
    }
    case PoseFamily::kReaching: {
      const int mode = int(rng.randint(0, 3));  // 0 left arm, 1 right arm, 2 both
      if (mode == 0 || mode == 2)
        arm_reach(0);
      else
        arm_down(0);
      if (mode == 1 || mode == 2)
        arm_reach(1);
      else
        arm_down(1);
      e[kSpine1][0] = U(-0.1, 0.5);
      e[kSpine1][1] = U(-0.3, 0.3);
      e[kSpine2][0] = U(-0.1, 0.3);
      if (rng.bernoulli(0.3)) {  // lunge
        set_left(kLHip, U(-1.0, -0.4), 0, U(0.0, 0.2));
        set_left(kLKnee, U(0.4, 1.1), 0, 0);
        set_right(kLHip, U(0.0, 0.4), 0, U(0.0, 0.2));
        set_right(kLKnee, U(0.0, 0.3), 0, 0);
        if (rng.bernoulli(0.5)) {  // same lunge with the other leg forward
          std::swap(e[kLHip][0], e[kRHip][0]);
          std::swap(e[kLKnee][0], e[kRKnee][0]);
        }
      } else {
        set_left(kLHip, U(-0.2, 0.1), 0, U(0.0, 0.2));
        set_right(kLHip, U(-0.2, 0.1), 0, U(0.0, 0.2));
        set_left(kLKnee, U(0.0, 0.2), 0, 0);
        set_right(kLKnee, U(0.0, 0.2), 0, 0);
      }
      break;
    }
    case PoseFamily::kCrouching: {
      set_left(kLHip, U(-2.1, -1.5), U(-0.3, 0.3), U(0.0, 0.5));
      set_right(kLHip, U(-2.1, -1.5), U(-0.3, 0.3), U(0.0, 0.5));
      set_left(kLKnee, U(1.8, 2.4), 0, 0);
      set_right(kLKnee, U(1.8, 2.4), 0, 0);
      set_left(kLAnkle, U(-0.5, -0.15), 0, 0);
      set_right(kLAnkle, U(-0.5, -0.15), 0, 0);
      e[kSpine1][0] = U(0.2, 0.6);
      e[kSpine2][0] = U(0.0, 0.3);
      e[kNeck][0] = U(-0.4, 0.0);  // look up a little
      for (int side = 0; side < 2; ++side) {
        if (rng.bernoulli(0.5)) {
          arm_down(side);
        } else {
          set_side(side, kLShoulder, U(-1.0, -0.2), U(-0.4, 0.2), U(-1.3, -0.6));
          set_side(side, kLElbow, 0, -U(0.3, 1.4), 0);
        }
      }
      break;
    }
    case PoseFamily::kRunning: {
      // Left leg forward at phase π/2; the swing leg's knee folds most as it
      // passes under the body (cos < 0 for the left leg).
      const double phase = U(0.0, 2.0 * kPi), s = std::sin(phase), c = std::cos(phase);
      const double flex = U(0.8, 1.5), ext = U(0.2, 0.55), fold = U(0.8, 1.8);
      set_left(kLHip, s > 0 ? -flex * s : -ext * s, U(-0.1, 0.1), U(0.0, 0.15));
      set_right(kLHip, s < 0 ? flex * s : ext * s, U(-0.1, 0.1), U(0.0, 0.15));
      set_left(kLKnee, 0.3 + fold * std::max(0.0, -c), 0, 0);
      set_right(kLKnee, 0.3 + fold * std::max(0.0, c), 0, 0);
      set_left(kLAnkle, 0.3 * s, 0, 0);
      set_right(kLAnkle, -0.3 * s, 0, 0);
      // Arms swing opposite to the leg (forward is ay < 0), elbows ~90°.
      set_left(kLShoulder, U(-0.3, 0.3), 0.7 * s, U(-1.35, -0.9));
      set_right(kLShoulder, U(-0.3, 0.3), -0.7 * s, U(-1.35, -0.9));
      set_left(kLElbow, 0, -U(1.0, 1.9), 0);
      set_right(kLElbow, 0, -U(1.0, 1.9), 0);
      e[kSpine1][0] = U(0.05, 0.4);  // forward lean
      e[kSpine1][1] = 0.2 * s;       // counter-rotation
      e[kNeck][0] = U(-0.3, 0.0);    // eyes ahead despite the lean
      break;
    }
    case PoseFamily::kLunge: {
      set_left(kLHip, U(-1.5, -0.7), U(-0.2, 0.2), U(0.0, 0.3));
      set_left(kLKnee, U(0.8, 1.7), 0, 0);
      set_left(kLAnkle, U(-0.4, 0.1), 0, 0);
      set_right(kLHip, U(0.1, 0.6), U(-0.2, 0.2), U(0.0, 0.2));
      set_right(kLKnee, U(0.1, 1.6), 0, 0);  // back knee up to near the floor
      set_right(kLAnkle, U(0.0, 0.6), 0, 0);
      e[kSpine1][0] = U(-0.2, 0.4);
      e[kSpine1][1] = U(-0.3, 0.3);
      arm_any(0);
      arm_any(1);
      break;
    }
    case PoseFamily::kKick: {
      if (rng.bernoulli(0.6)) {  // front kick: leg up in front, torso back
        set_left(kLHip, U(-2.1, -0.9), U(-0.3, 0.3), U(0.0, 0.3));
        set_left(kLKnee, U(0.0, 1.3), 0, 0);
        e[kSpine1][0] = U(-0.3, 0.15);
      } else {  // side kick: leg out to the side, torso leans away (az > 0)
        set_left(kLHip, U(-0.8, 0.1), U(-0.4, 0.4), U(0.5, 1.0));
        set_left(kLKnee, U(0.0, 1.0), 0, 0);
        e[kSpine1][2] = U(0.0, 0.3);
      }
      set_left(kLAnkle, U(0.0, 0.7), 0, 0);  // toes pointed
      leg_support(1);
      arm_balance(0);
      arm_balance(1);
      break;
    }
    case PoseFamily::kSquat: {
      set_left(kLHip, U(-2.2, -1.3), U(-0.4, 0.2), U(0.2, 0.7));
      set_right(kLHip, U(-2.2, -1.3), U(-0.4, 0.2), U(0.2, 0.7));
      set_left(kLKnee, U(1.4, 2.4), 0, 0);
      set_right(kLKnee, U(1.4, 2.4), 0, 0);
      set_left(kLAnkle, U(-0.5, -0.1), 0, 0);
      set_right(kLAnkle, U(-0.5, -0.1), 0, 0);
      e[kSpine1][0] = U(0.0, 0.6);
      e[kSpine2][0] = U(-0.1, 0.3);
      for (int side = 0; side < 2; ++side) {
        if (rng.bernoulli(0.5)) {  // arms forward for balance
          set_side(side, kLShoulder, U(-0.4, 0.4), U(-1.5, -0.9), U(-0.6, 0.2));
          set_side(side, kLElbow, 0, -U(0.0, 1.2), 0);
        } else {
          arm_any(side);
        }
      }
      break;
    }
    case PoseFamily::kSittingFloor: {
      if (rng.bernoulli(0.5)) {  // legs forward, knees straight or up
        set_left(kLHip, U(-1.8, -1.1), U(-0.2, 0.2), U(0.0, 0.4));
        set_right(kLHip, U(-1.8, -1.1), U(-0.2, 0.2), U(0.0, 0.4));
        set_left(kLKnee, U(0.0, 2.2), 0, 0);
        set_right(kLKnee, U(0.0, 2.2), 0, 0);
      } else {  // cross-legged: thighs out and rotated, knees folded
        set_left(kLHip, U(-1.6, -0.9), U(-0.6, 0.6), U(0.6, 1.0));
        set_right(kLHip, U(-1.6, -0.9), U(-0.6, 0.6), U(0.6, 1.0));
        set_left(kLKnee, U(1.8, 2.4), 0, 0);
        set_right(kLKnee, U(1.8, 2.4), 0, 0);
      }
      set_left(kLAnkle, U(-0.3, 0.6), 0, 0);
      set_right(kLAnkle, U(-0.3, 0.6), 0, 0);
      e[kSpine1][0] = U(-0.1, 0.5);
      e[kSpine2][0] = U(0.0, 0.3);
      for (int side = 0; side < 2; ++side) {
        if (rng.bernoulli(0.4)) {  // hand on the floor behind: arm back and down
          set_side(side, kLShoulder, U(-0.4, 0.4), U(0.1, 0.6), U(-1.45, -1.0));
          set_side(side, kLElbow, 0, -U(0.0, 0.3), 0);
        } else {
          arm_any(side);
        }
      }
      break;
    }
    case PoseFamily::kTwisting: {
      // Twist (ay) and side bend (az) shared over the spine and neck, so the
      // total reaches ~70° and ~40° within each joint's limits.
      const double twist = U(0.4, 1.0), bend = U(-0.6, 0.6);
      e[kSpine1][1] = 0.35 * twist;
      e[kSpine2][1] = 0.3 * twist;
      e[kSpine3][1] = 0.3 * twist;
      e[kNeck][1] = U(-0.5, 0.5);
      e[kSpine1][2] = 0.3 * bend;
      e[kSpine2][2] = 0.2 * bend;
      e[kSpine3][2] = 0.2 * bend;
      e[kSpine1][0] = U(-0.2, 0.5);
      leg_support(0);
      leg_support(1);
      arm_any(0);
      arm_any(1);
      break;
    }
    case PoseFamily::kArmsFree: {
      leg_support(0);
      leg_support(1);
      arm_free(0);
      arm_free(1);
      e[kSpine1][0] = U(-0.2, 0.3);
      e[kSpine1][1] = U(-0.2, 0.2);
      e[kNeck][0] = U(-0.4, 0.4);
      break;
    }
    case PoseFamily::kOneLeg: {
      // Standing on the right leg; the left one is lifted.
      leg_support(1);
      const int mode = int(rng.randint(0, 4));
      if (mode == 0) {  // knee up in front
        set_left(kLHip, U(-1.9, -0.8), U(-0.3, 0.3), U(0.0, 0.4));
        set_left(kLKnee, U(1.0, 2.4), 0, 0);
      } else if (mode == 1) {  // foot up behind (quad stretch, skater)
        set_left(kLHip, U(0.0, 0.6), U(-0.3, 0.3), U(0.0, 0.3));
        set_left(kLKnee, U(1.2, 2.4), 0, 0);
      } else if (mode == 2) {  // leg out to the side
        set_left(kLHip, U(-0.5, 0.2), U(-0.3, 0.3), U(0.4, 1.0));
        set_left(kLKnee, U(0.0, 0.8), 0, 0);
      } else {  // tree pose: thigh out and rotated, foot at the other knee
        set_left(kLHip, U(-0.8, -0.2), U(-0.6, 0.0), U(0.6, 1.0));
        set_left(kLKnee, U(1.8, 2.4), 0, 0);
      }
      set_left(kLAnkle, U(-0.2, 0.7), 0, 0);
      e[kSpine1][2] = U(-0.2, 0.1);  // weight over the right leg
      arm_any(0);
      arm_any(1);
      break;
    }
  }

  // Random deviation on every body joint (scaled by its range), then clamp to
  // the anatomical limits. The spread floor raises the deviation's std to
  // 1.25·min_std where the range-scaled jitter is smaller (narrow joints:
  // knee off-axis, feet, hands, collars); with min_std = 0 the arithmetic is
  // the original's, bit for bit.
  const auto& lim = limits_;
  const double floor_std = 1.25 * opt_.min_std;
  for (int j = 1; j < kSmplJoints; ++j) {
    for (int k = 0; k < 3; ++k) {
      const double range = lim[j].hi[k] - lim[j].lo[k];
      const double n = rng.normal(0.0, 1.0);
      double dev = n * opt_.jitter * std::min(1.0, range / 2.0);
      if (opt_.jitter * std::min(1.0, range / 2.0) < floor_std) dev = n * floor_std;
      e[j][k] = std::clamp(e[j][k] + dev, lim[j].lo[k], lim[j].hi[k]);
    }
  }
  // Drawn only when enabled, so that the default stream is unchanged. The
  // limits are mirror symmetric, so the mirror image is within them too.
  if (opt_.mirror_probability > 0 && rng.bernoulli(opt_.mirror_probability)) mirror_body_euler(e);
}

void PoseSampler::sample_family(PoseFamily family, Rng& rng, float* pose72) const {
  double e[kSmplJoints][3];
  sample_euler(family, rng, e);
  sample_global_orient(opt_.global_orient, rng, pose72);
  for (int j = 1; j < kSmplJoints; ++j)
    euler_xyz_to_axis_angle(e[j][0], e[j][1], e[j][2], pose72 + 3 * j);
}

void PoseSampler::sample(Rng& rng, float* pose72) const {
  sample_family(sample_family_id(rng), rng, pose72);
}

void flip_global_orient_frame(const double aa[3], double out[3]) {
  const double angle = std::sqrt(aa[0] * aa[0] + aa[1] * aa[1] + aa[2] * aa[2]);
  // Quaternion of R(aa); sin(a/2)/a -> 1/2 at a = 0 (exact to double rounding
  // below 1e-4, where the next term a²/48 is < 1e-9).
  const double k = angle < 1e-4 ? 0.5 - angle * angle / 48.0 : std::sin(0.5 * angle) / angle;
  const Quat q{std::cos(0.5 * angle), aa[0] * k, aa[1] * k, aa[2] * k};
  quat_to_axis_angle(qmul(qaxis(0, kPi), q), out);
}

void NpzPoseOptions::visit(OptionsVisitor& v) {
  v.field("path", path);
  v.field("keep_global_orient", keep_global_orient);
  v.field("global_orient_frame", global_orient_frame);
  v.field("global_orient", global_orient);
}

void NpzPoseOptions::check() const {
  global_orient.check();
}

namespace {
// poses [N*72] in `frame` -> body-frame γ in place (double in, float out).
void to_body_frame(OrientFrame frame, const double* in, std::vector<float>& poses) {
  if (frame != OrientFrame::kCamera) return;
  const size_t n = poses.size() / kPoseDim;
  for (size_t r = 0; r < n; ++r) {
    double go[3];
    flip_global_orient_frame(in + r * kPoseDim, go);
    for (int k = 0; k < 3; ++k) poses[r * kPoseDim + k] = float(go[k]);
  }
}
}  // namespace

NpzPoseSource::NpzPoseSource(NpzPoseOptions opt) : opt_(std::move(opt)) {
  opt_.check();
  MSHAPE_CHECK(!opt_.path.empty(), "synth.pose_npz.path: empty");
  const io::Npz npz = io::load_npz(opt_.path);
  const at::Tensor poses = io::npz_tensor(npz, "poses", opt_.path);
  MSHAPE_CHECK(poses.dim() == 2 && poses.size(1) == kPoseDim && poses.size(0) > 0, opt_.path,
               ": key 'poses': expected shape [N,72] with N > 0, got ", poses.sizes());
  MSHAPE_CHECK(poses.is_floating_point(), opt_.path, ": key 'poses': expected float32/float64");
  const at::Tensor p = poses.to(at::kFloat).contiguous();
  MSHAPE_CHECK(at::isfinite(p).all().item<bool>(), opt_.path,
               ": key 'poses': contains non-finite values");
  poses_.assign(p.data_ptr<float>(), p.data_ptr<float>() + p.numel());
  // γ converted from the file's values in double (float64 files keep their
  // precision; the result is rounded to float32 once).
  const at::Tensor pd = poses.to(at::kDouble).contiguous();
  to_body_frame(opt_.global_orient_frame, pd.data_ptr<double>(), poses_);
  auto it = npz.find("fnames");
  if (it != npz.end()) {
    MSHAPE_CHECK(it->second.is_string(), opt_.path, ": key 'fnames': expected strings");
    fnames_ = it->second.strings();
    MSHAPE_CHECK(int64_t(fnames_.size()) == size(), opt_.path, ": key 'fnames': has ",
                 fnames_.size(), " entries, 'poses' has ", size());
  }
}

NpzPoseSource::NpzPoseSource(std::vector<float> poses, NpzPoseOptions opt)
    : opt_(std::move(opt)), poses_(std::move(poses)) {
  opt_.check();
  MSHAPE_CHECK(!poses_.empty() && poses_.size() % kPoseDim == 0,
               "synth::NpzPoseSource: poses must be [N,72] with N > 0");
  const std::vector<double> pd(poses_.begin(), poses_.end());
  to_body_frame(opt_.global_orient_frame, pd.data(), poses_);
}

void NpzPoseSource::sample(Rng& rng, float* pose72) const {
  const int64_t row = rng.randint(0, size());
  std::copy(poses_.begin() + row * kPoseDim, poses_.begin() + (row + 1) * kPoseDim, pose72);
  // Draw the orientation even when the dataset's is kept, so that the rest of
  // the sample's random stream does not depend on that switch.
  float go[3];
  sample_global_orient(opt_.global_orient, rng, go);
  if (!opt_.keep_global_orient) std::copy(go, go + 3, pose72);
}

std::string NpzPoseSource::describe() const {
  return str_cat(opt_.path.empty() ? std::string("in-memory poses") : opt_.path, " (", size(),
                 " poses",
                 opt_.keep_global_orient ? str_cat(", γ kept, ", enum_name(opt_.global_orient_frame), " frame")
                                         : std::string(),
                 ")");
}

}  // namespace mshape::synth

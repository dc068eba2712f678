#include "feeler/estimation/batch_smoother.h"

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <sstream>
#include <utility>

#include "estimation/batch_init.h"
#include "estimation/calibration_factors.h"
#include "estimation/check.h"
#include "estimation/factors.h"
#include "estimation/line_patch_manifold.h"
#include "feeler/common/so3.h"
#include "feeler/contact/log_localiser.h"
#include "feeler/io/log_source.h"

namespace feeler::estimation {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// A keyframe's parameter blocks, laid out as the factors expect.
struct KeyframeBlocks {
  int64_t stamp_ns = 0;
  double q[4] = {0, 0, 0, 1};  // x, y, z, w
  double p[3] = {0, 0, 0};
  double v[3] = {0, 0, 0};
  double b[6] = {0, 0, 0, 0, 0, 0};
};

ImuBias BiasOf(const double* b) {
  ImuBias out;
  out.gyro_rad_s = Eigen::Vector3d(b[0], b[1], b[2]);
  out.accel_m_s2 = Eigen::Vector3d(b[3], b[4], b[5]);
  return out;
}

// The body pose from the motion capture at true instant t_ns (interpolated:
// slerp and linear), held outside the samples. `mocap` sorted by true instant.
void MocapBodyPoseAt(const std::vector<std::pair<int64_t, const MocapSample*>>& mocap,
                     const Eigen::Vector3d& p_BM, int64_t t_ns, Eigen::Quaterniond* q_WB,
                     Eigen::Vector3d* p_WB) {
  auto it = std::lower_bound(mocap.begin(), mocap.end(), t_ns,
                             [](const std::pair<int64_t, const MocapSample*>& m,
                                int64_t t) { return m.first < t; });
  Eigen::Quaterniond q;
  Eigen::Vector3d p;
  if (it == mocap.begin()) {
    q = it->second->q_WM;
    p = it->second->p_WM;
  } else if (it == mocap.end()) {
    q = mocap.back().second->q_WM;
    p = mocap.back().second->p_WM;
  } else {
    const auto& a = *(it - 1);
    const auto& b = *it;
    const double s =
        static_cast<double>(t_ns - a.first) / static_cast<double>(b.first - a.first);
    q = a.second->q_WM.slerp(s, b.second->q_WM);
    p = a.second->p_WM + s * (b.second->p_WM - a.second->p_WM);
  }
  *q_WB = q.normalized();
  *p_WB = p - (*q_WB * p_BM);  // R_BM = I
}

// Options::stop_on_predicted_decrease: after a successful step k, stops
// when the next step's cost decrease, predicted from the last two as
// ΔF_k² / ΔF_{k−1} (Gauss–Newton's steady contraction near the minimum),
// is below the function tolerance's share of the cost by kSafety.
// With `small_step` (calibrating solves) the step itself must also be within
// kSafety of the tolerance: after a large first step the one-ratio
// prediction can call a tail converged that contracts by only ≈ 7 % per step
// (the line patches' turn, docs/calibration.md), and a state's σ comes from
// the point the solve stops at.
class PredictedDecreaseStop : public ceres::IterationCallback {
 public:
  PredictedDecreaseStop(double function_tolerance, bool small_step)
      : tolerance_(function_tolerance), small_step_(small_step) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& it) override {
    if (it.iteration == 0 || !it.step_is_successful || !(it.cost_change > 0))
      return ceres::SOLVER_CONTINUE;
    const double last = previous_;
    previous_ = it.cost_change;
    if (!(last > it.cost_change)) return ceres::SOLVER_CONTINUE;
    if (small_step_ && it.cost_change > kSafety * tolerance_ * it.cost)
      return ceres::SOLVER_CONTINUE;
    const double next = it.cost_change * (it.cost_change / last);
    return kSafety * next <= tolerance_ * it.cost ? ceres::SOLVER_TERMINATE_SUCCESSFULLY
                                                  : ceres::SOLVER_CONTINUE;
  }

 private:
  static constexpr double kSafety = 10.0;
  double tolerance_;
  bool small_step_;
  double previous_ = 0.0;
};

// Options::calibration_stop_sigma: the stop of a calibrating solve in σ
// units. Ceres' model decrease of a step δ (cost_change / relative_decrease)
// is m = −gᵀδ − ½δᵀHδ with H = JᵀJ of the Jacobian it solves with (the robust
// losses' corrected rows: for the Huber loss ρ′JᵀJ, its ρ″ ≤ 0 dropped). The
// Levenberg–Marquardt step solves (H + μD)δ = −g, so −gᵀδ = δᵀHδ + μδᵀDδ
// and m = ½δᵀHδ + μδᵀDδ ≥ ½δᵀHδ whatever the damping; by Cauchy–Schwarz
// δᵢ² ≤ σᵢ² δᵀHδ for every state i (σᵢ² = (H⁻¹)ᵢᵢ, the marginal posterior
// variance of the cost ½χ²; the calibration's reported σ, the larger of that
// and the tap-clustered sandwich's, is no smaller). So the step moved every
// state, each calibration state included, by at most √(2m) of its σ. What
// is left to the minimum is not that step but the next ones: Gauss–Newton on
// a residual that is not small contracts its steps linearly, δ_{k+1} ≈ c δ_k,
// and the rest of the geometric series is √(2m_k) c / (1 − c). c is the
// larger of the last two ratios √(m_k / m_{k−1}) of successful steps: the
// first steps (from the motion capture's poses) shrink by 10³ and say nothing
// of a slow tail along a weakly observed direction, which one ratio alone
// would miss. Stops when the rest is at most `sigma` (quadratic convergence
// shrinks c further: conservative there), never while the steps do not
// shrink; a tail slower than both ratios is not caught.
class SigmaStepStop : public ceres::IterationCallback {
 public:
  explicit SigmaStepStop(double sigma) : sigma_(sigma) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& it) override {
    if (it.iteration == 0 || !it.step_is_successful || !(it.cost_change > 0) ||
        !(it.relative_decrease > 0))
      return ceres::SOLVER_CONTINUE;
    const double m = it.cost_change / it.relative_decrease;
    const double last = previous_;
    previous_ = m;
    step_sigma_ = std::sqrt(2.0 * m);
    const double ratio = last > m ? std::sqrt(m / last) : 1.0;
    const double c = std::max(ratio, previous_ratio_);
    previous_ratio_ = last > 0 ? ratio : 1.0;
    if (!(c < 1.0)) return ceres::SOLVER_CONTINUE;
    contraction_ = c;
    rest_sigma_ = step_sigma_ * c / (1.0 - c);
    // Off (σ 0): it only measures, never stops a solve.
    return sigma_ > 0.0 && rest_sigma_ <= sigma_ ? ceres::SOLVER_TERMINATE_SUCCESSFULLY
                                                 : ceres::SOLVER_CONTINUE;
  }
  double step_sigma() const { return step_sigma_; }
  double contraction() const { return contraction_; }
  double rest_sigma() const { return rest_sigma_; }

 private:
  double sigma_;
  double previous_ = 0.0;
  double previous_ratio_ = 1.0;
  double step_sigma_ = -1.0, contraction_ = -1.0, rest_sigma_ = -1.0;
};

// Tangent columns per keyframe in the problem's Jacobian: q (3), p, v, b (6).
constexpr int kKeyframeTangent = 15;
using Matrix15d = Eigen::Matrix<double, kKeyframeTangent, kKeyframeTangent>;

// The blocks of H = JᵀJ over the keyframes' tangent states (q, p, v, b; in
// time order) for the residual blocks `ids` of `problem`, each touching one
// keyframe or two consecutive ones: the diagonal blocks D_k and
// B_k = H(k, k+1). Evaluated residual block by residual block (tangent
// Jacobians, robust losses applied as in the solve). False when a residual
// fails or touches a block that is not a keyframe's, or two keyframes that
// are not consecutive.
bool KeyframeInformation(const ceres::Problem& problem,
                         const std::vector<ceres::ResidualBlockId>& ids,
                         const std::vector<KeyframeBlocks>& kf, std::vector<Matrix15d>* D,
                         std::vector<Matrix15d>* B) {
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const size_t n = kf.size();
  D->assign(n, Matrix15d::Zero());
  B->assign(n, Matrix15d::Zero());
  const char* base = reinterpret_cast<const char*>(kf.data());
  const std::ptrdiff_t span = static_cast<std::ptrdiff_t>(n * sizeof(KeyframeBlocks));
  // The keyframe of a parameter block and its tangent offset and size.
  auto locate = [&](const double* x, size_t* k, int* offset, int* size) {
    const std::ptrdiff_t at = reinterpret_cast<const char*>(x) - base;
    if (at < 0 || at >= span) return false;
    *k = static_cast<size_t>(at) / sizeof(KeyframeBlocks);
    const KeyframeBlocks& b = kf[*k];
    *size = x == b.b ? 6 : 3;
    if (x == b.q) {
      *offset = 0;
    } else if (x == b.p) {
      *offset = 3;
    } else if (x == b.v) {
      *offset = 6;
    } else if (x == b.b) {
      *offset = 9;
    } else {
      return false;
    }
    return true;
  };
  std::vector<double*> blocks;
  std::vector<RowMajor> J;
  std::vector<double*> jacobians;
  std::vector<size_t> key;
  std::vector<int> offset, size;
  Eigen::VectorXd r;
  for (ceres::ResidualBlockId id : ids) {
    problem.GetParameterBlocksForResidualBlock(id, &blocks);
    const int m = problem.GetCostFunctionForResidualBlock(id)->num_residuals();
    const size_t nb = blocks.size();
    J.resize(nb);
    jacobians.resize(nb);
    key.resize(nb);
    offset.resize(nb);
    size.resize(nb);
    // A block of no keyframe (a self-calibration state) is held: the
    // covariances are the poses' given the calibration. A residual on such
    // blocks alone (their priors) adds nothing.
    bool any_keyframe = false;
    for (size_t j = 0; j < nb; ++j) {
      if (!locate(blocks[j], &key[j], &offset[j], &size[j])) {
        key[j] = n;
        jacobians[j] = nullptr;
        continue;
      }
      any_keyframe = true;
      J[j].resize(m, size[j]);
      jacobians[j] = J[j].data();
    }
    if (!any_keyframe) continue;
    r.resize(m);
    double cost = 0;
    if (!problem.EvaluateResidualBlock(id, true, &cost, r.data(), jacobians.data()))
      return false;
    for (size_t a = 0; a < nb; ++a) {
      if (key[a] == n) continue;
      for (size_t c = 0; c < nb; ++c) {
        if (key[c] == n) continue;
        if (key[c] == key[a]) {
          (*D)[key[a]].block(offset[a], offset[c], size[a], size[c]).noalias() +=
              J[a].transpose() * J[c];
        } else if (key[c] == key[a] + 1) {
          (*B)[key[a]].block(offset[a], offset[c], size[a], size[c]).noalias() +=
              J[a].transpose() * J[c];
        } else if (key[a] != key[c] + 1) {
          return false;
        }
      }
    }
  }
  return true;
}

// The marginal covariances of the keyframes' poses (the tangent q, p block of
// each 15 × 15 (q, p, v, b) marginal) from the blocks of a block-tridiagonal
// H (KeyframeInformation): diagonal blocks D_k and H(k, k+1) = B_k.
// Forward, D̃_0 = D_0, D̃_k = D_k − B_{k−1}ᵀ D̃_{k−1}⁻¹ B_{k−1}; backward,
// Σ_{N−1} = D̃_{N−1}⁻¹ and Σ_k = D̃_k⁻¹ + G_k Σ_{k+1} G_kᵀ with G_k = D̃_k⁻¹ B_k
// (the Rauch–Tung–Striebel recursion). In place: D becomes D̃⁻¹ and B
// becomes G, and only Σ_{k+1} is held (the 1 h log has 72 000 keyframes:
// 1.8 KB each per array). False when a D̃_k is not positive definite (a
// rank-deficient problem).
bool BlockTridiagonalMarginals(std::vector<Matrix15d>* D, std::vector<Matrix15d>* B,
                               std::vector<Eigen::Matrix<double, 6, 6>>* pose_sigma) {
  const size_t n = D->size();
  std::vector<Matrix15d>& Dt_inv = *D;
  std::vector<Matrix15d>& G = *B;
  for (size_t k = 0; k < n; ++k) {
    Eigen::LLT<Matrix15d> llt(Dt_inv[k]);
    if (llt.info() != Eigen::Success) return false;
    Dt_inv[k] = llt.solve(Matrix15d::Identity());
    // D̃_{k+1} = D_{k+1} − B_kᵀ D̃_k⁻¹ B_k, then B_k → G_k.
    if (k + 1 < n) {
      const Matrix15d Bk = G[k];
      Dt_inv[k + 1] -= Bk.transpose() * Dt_inv[k] * Bk;
      G[k] = Dt_inv[k] * Bk;
    }
  }
  pose_sigma->assign(n, Eigen::Matrix<double, 6, 6>::Zero());
  Matrix15d sigma = Dt_inv[n - 1];
  (*pose_sigma)[n - 1] = sigma.topLeftCorner<6, 6>();
  if (!sigma.allFinite()) return false;
  for (size_t k = n - 1; k-- > 0;) {
    sigma = Dt_inv[k] + G[k] * sigma * G[k].transpose();
    if (!sigma.allFinite()) return false;
    (*pose_sigma)[k] = sigma.topLeftCorner<6, 6>();
  }
  return true;
}

}  // namespace

bool ContactFromFrame(const contact::FrameResult& f, ContactMeasurement* c) {
  if (!f.in_contact || !f.pose_valid || (f.point.flags & contact::kShaftContact))
    return false;
  c->t_ns = f.sample_time_ns;
  c->theta_rad = f.theta;
  c->psi_rad = f.point.psi;
  c->tap = f.point.tap;
  c->p_WC = f.point.p_WC;
  c->cov_W = f.point.cov_W;
  c->normal_W = f.point.normal_W;
  return true;
}

bool ReadSmootherInput(const std::string& log_path, SmootherInput* input,
                       std::string* error) {
  return ReadSmootherInput(log_path, io::BagTopics(), input, error);
}

bool ReadSmootherInput(const std::string& log_path, const io::BagTopics& topics,
                       SmootherInput* input, std::string* error) {
  *input = SmootherInput();
  std::unique_ptr<io::LogSource> log = io::OpenLog(log_path, topics, error);
  if (!log) return false;
  io::LogEvent e;
  while (log->Next(&e)) {
    switch (e.stream) {
      case io::LogStreamId::kImu: {
        ImuSample s;
        s.stamp_ns = e.stamp_ns;
        s.w_B_rad_s = e.imu.w_B;
        s.f_B_m_s2 = e.imu.a_B;
        input->imu.push_back(s);
        break;
      }
      case io::LogStreamId::kMocap: {
        MocapSample s;
        s.stamp_ns = e.stamp_ns;
        s.p_WM = e.mocap.p_WM;
        s.q_WM = e.mocap.q_WM;
        input->mocap.push_back(s);
        break;
      }
      case io::LogStreamId::kDepth: {
        DepthSample s;
        s.stamp_ns = e.stamp_ns;
        s.depth_m = e.depth.depth_m;
        input->depth.push_back(s);
        break;
      }
      default:
        break;
    }
  }
  return true;
}

BatchSmoother::Options BatchSmoother::Options::FromConfig(
    const config::SystemConfig& system) {
  Options o;
  static_cast<MeasurementNoise&>(o) = MeasurementNoise::FromConfig(system);
  // Keyframes every 0.1 s: on pool_wall (seeds 1–3), corner and pillar the
  // trajectory, contact and map RMS stay within 0.1, 0.4 and 2.5 µm of those
  // at 0.05 s, with half the states and 3–4 iterations instead of 4–6.
  o.keyframe_interval_s = 0.1;
  o.contact.rod =
      std::make_shared<const model::RodStatics>(system.rod, system.tip, system.model);
  o.contact.p_BA_m = Eigen::Vector3d(system.joint.offset_m, 0.0, system.joint.height_m);
  // As the contact localiser's (contact_estimator.cc).
  const double tick = 2.0 * M_PI / system.motor.ticks_per_rev;
  o.contact.theta_var_rad2 = tick * tick / 12.0;
  if (system.model.motor_backlash.enabled)
    o.contact.theta_var_rad2 +=
        system.model.motor_backlash.value * system.model.motor_backlash.value / 12.0;
  const double psi_std = system.sensors.ft.noise_std[5] / o.contact.rod->stiffness();
  o.contact.psi_var_rad2 = psi_std * psi_std;
  o.contact.stiffness_rel_var =
      system.contact.stiffness_rel_std * system.contact.stiffness_rel_std;
  o.contact.time_offset_var_s2 =
      system.contact.time_offset_std_s * system.contact.time_offset_std_s;
  o.calibration = CalibrationOptions::FromConfig(system);
  return o;
}

void BatchSmoother::Options::ApplyCalibrationSolveSettings() {
  // A patch touched along one line turns freely about it and so absorbs a
  // tip error that grows along the line, as a deflection error (stiffness)
  // does as the sweep loads the rod: with the stiffness its normal is held
  // at its contacts' force direction. Not with the encoder zero: δθ turns
  // the chord about the motor axis, moving a tip at lever l (the chord's
  // reach along the wall) by δθ·l along the normal, which on one tap is
  // affine along the line (a patch's own turn and shift), and the force
  // direction is turned by the same δθ (the force in A rotated by the
  // encoder's θ), so a held normal is the wall turned with the error: it
  // ties δθ̂ to the configured zero while its σ counts the normal as exact
  // (calib_yaw 80 s, 4.6 mrad, seeds 1–3: −3.1, 2.3, 5.5 ± 1.8 mrad
  // "observed"; free: 5.5, 4.6, 5.3 ± 2.1–2.3). Free, δθ is seen only where
  // one patch is touched with different levers.
  if (calibration.stiffness_scale && !calibration.encoder_offset)
    contact.hold_line_patch_normals = true;
  // A point-like patch's normal stays held with the encoder zero too: its
  // contacts lie within ≈ 3.5 mm of its centre, so a normal turned by δθ
  // moves them by δθ × spread (4.6 mrad × 3.5 mm ≈ 16 µm against σ ≈ 0.7 mm)
  // and ties δθ̂ to nothing, while a freed one, held by its 0.1 rad prior
  // only, turned 23–58° off the wall on the 1 h station-keeping log.
  // Every other line patch keeps the turn of its normal about its line of
  // contacts at the start's (hold_line_patch_turn): the turn moves a contact
  // by its offset across the line, within the tips' scatter along the
  // normal, so the true cost along it is nearly flat (curvature var(b) −
  // var(e)) while Gauss–Newton's model keeps var(b): the steps contracted by
  // ≈ 7 % per iteration, and a tolerance that stopped early left the lever
  // arm about its σ short (docs/calibration.md). Held, a solve converges in
  // 2–4 iterations to 1e-12. The encoder zero does not need the turn: δθ·l
  // is affine along the line (the slope the patch keeps free), and across
  // it the tips of one tap differ in l by their spread b, not by the lever.
  if (calibration.Any()) contact.hold_line_patch_turn = true;
}

bool BatchSmoother::Options::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(keyframe_interval_s >= 0.005 && keyframe_interval_s <= 1.0))
    return fail("keyframe_interval_s: must be in [0.005, 1] s");
  if (!MeasurementNoise::IsValid(error)) return false;
  if (max_iterations < 1) return fail("max_iterations: must be >= 1");
  if (!(function_tolerance > 0 && function_tolerance < 1))
    return fail("function_tolerance: must be in (0, 1)");
  if (!(calibration_stop_sigma >= 0 && calibration_stop_sigma < 1))
    return fail("calibration_stop_sigma: must be in [0, 1)");
  if (!(initial_trust_region_radius > 0 && std::isfinite(initial_trust_region_radius)))
    return fail("initial_trust_region_radius: must be finite and > 0");
  if (num_threads < 1) return fail("num_threads: must be >= 1");
  if (!(contact.theta_var_rad2 >= 0 && contact.psi_var_rad2 >= 0 &&
        contact.stiffness_rel_var >= 0 && contact.time_offset_var_s2 >= 0))
    return fail("contact: variances must be >= 0");
  if (!(contact.huber_scale >= 0)) return fail("contact.huber_scale: must be >= 0");
  if (!contact.patches.IsValid(error)) return false;
  if (!calibration.IsValid(error)) return false;
  return true;
}

std::string BatchSmoother::Summary::BriefReport() const {
  std::ostringstream s;
  s << "batch smoother: " << keyframes << " keyframes, " << imu_samples << " imu, "
    << mocap_factors << " mocap, " << depth_factors << " depth, " << contact_factors
    << " contact factors on " << patches << " patches; " << iterations
    << " iterations, cost " << initial_cost << " -> " << final_cost << " ("
    << (converged ? "converged" : "not converged") << "); build " << build_time_s
    << " s, solve " << solve_time_s << " s, covariance " << covariance_time_s << " s"
    << (covariance_ok ? "" : " (no covariance)");
  if (!message.empty()) s << "; " << message;
  return s.str();
}

struct BatchSmoother::Impl {
  Options options;
  std::vector<ImuSample> imu;
  std::vector<KeyframeEstimate> keyframes;
  std::vector<WallPatch> patches;
  std::vector<int> contact_patches;
};

BatchSmoother::BatchSmoother(const Options& options) : impl_(std::make_unique<Impl>()) {
  std::string error;
  FEELER_ESTIMATION_CHECK(options.IsValid(&error), error.c_str());
  impl_->options = options;
}

BatchSmoother::~BatchSmoother() = default;

const std::vector<BatchSmoother::KeyframeEstimate>& BatchSmoother::keyframes() const {
  return impl_->keyframes;
}

bool BatchSmoother::SetKeyframes(std::vector<ImuSample> imu,
                                 std::vector<KeyframeEstimate> keyframes) {
  impl_->keyframes.clear();
  impl_->imu.clear();
  impl_->patches.clear();
  impl_->contact_patches.clear();
  if (keyframes.empty() || imu.size() < 2) return false;
  for (size_t k = 1; k < keyframes.size(); ++k)
    if (keyframes[k].state.stamp_ns <= keyframes[k - 1].state.stamp_ns) return false;
  for (size_t k = 1; k < imu.size(); ++k)
    if (imu[k].stamp_ns < imu[k - 1].stamp_ns) return false;
  impl_->imu = std::move(imu);
  impl_->keyframes = std::move(keyframes);
  return true;
}

const std::vector<WallPatch>& BatchSmoother::patches() const { return impl_->patches; }

const std::vector<int>& BatchSmoother::contact_patches() const {
  return impl_->contact_patches;
}

bool BatchSmoother::Solve(const SmootherInput& input, Summary* summary) {
  *summary = Summary();
  impl_->keyframes.clear();
  impl_->imu.clear();
  impl_->patches.clear();
  impl_->contact_patches.assign(input.contacts.size(), -1);
  const Options& o = impl_->options;
  // The contacts, or those still being produced (taken once the IMU,
  // motion-capture and depth factors are built).
  std::vector<ContactMeasurement> pending;
  const std::vector<ContactMeasurement>* contacts = &input.contacts;
  bool contacts_taken = !input.pending_contacts;
  auto take_contacts = [&] {
    if (contacts_taken) return;
    contacts_taken = true;
    pending = input.pending_contacts();
    contacts = &pending;
    impl_->contact_patches.assign(pending.size(), -1);
  };
  // Every return takes the pending contacts first, so that their producer
  // is done (a failure of the producer is its caller's to report).
  struct TakeOnExit {
    std::function<void()> take;
    ~TakeOnExit() {
      try {
        take();
      } catch (...) {
      }
    }
  } const take_on_exit{take_contacts};
  const auto t_build = Clock::now();

  // ---- inputs
  if (input.imu.size() < 2) {
    summary->message = "fewer than two IMU samples";
    return false;
  }
  for (const ImuSample& s : input.imu) {
    if (!(s.w_B_rad_s.allFinite() && s.f_B_m_s2.allFinite())) {
      summary->message =
          "non-finite IMU sample at stamp_ns " + std::to_string(s.stamp_ns);
      return false;
    }
  }
  std::vector<ImuSample>& imu = impl_->imu;
  imu = input.imu;
  std::stable_sort(imu.begin(), imu.end(), [](const ImuSample& a, const ImuSample& b) {
    return a.stamp_ns < b.stamp_ns;
  });
  const int64_t latency_ns = std::llround(o.mocap_latency_s * 1e9);
  // Motion capture by true instant.
  std::vector<std::pair<int64_t, const MocapSample*>> mocap;
  mocap.reserve(input.mocap.size());
  for (const MocapSample& m : input.mocap) {
    if (!(m.p_WM.allFinite() && m.q_WM.coeffs().allFinite())) {
      summary->message =
          "non-finite mocap sample at stamp_ns " + std::to_string(m.stamp_ns);
      return false;
    }
    mocap.emplace_back(m.stamp_ns - latency_ns, &m);
  }
  std::stable_sort(mocap.begin(), mocap.end(),
                   [](const auto& a, const auto& b) { return a.first < b.first; });
  const int64_t imu_begin = imu.front().stamp_ns, imu_end = imu.back().stamp_ns;
  auto first_in = std::lower_bound(mocap.begin(), mocap.end(), imu_begin,
                                   [](const auto& m, int64_t t) { return m.first < t; });
  if (first_in == mocap.end() || first_in->first > imu_end) {
    summary->message = "no motion-capture sample inside the IMU's time span";
    return false;
  }

  // ---- keyframes: IMU instants from the first mocap sample on, one per
  // interval (a sample counts when it is at least 0.5 of a sample period short
  // of the interval, so jitter does not skip one).
  const int64_t interval_ns = std::llround(o.keyframe_interval_s * 1e9);
  const int64_t period_ns = (imu_end - imu_begin) / static_cast<int64_t>(imu.size() - 1);
  std::vector<KeyframeBlocks> kf;
  std::vector<size_t> kf_imu_index;
  for (size_t k = 0; k < imu.size(); ++k) {
    const int64_t t = imu[k].stamp_ns;
    if (t < first_in->first) continue;
    if (kf.empty() || t - kf.back().stamp_ns >= interval_ns - period_ns / 2) {
      KeyframeBlocks b;
      b.stamp_ns = t;
      kf.push_back(b);
      kf_imu_index.push_back(k);
    }
  }
  if (kf.size() < 2) {
    summary->message = "the log is shorter than two keyframes";
    return false;
  }
  // Initial states from the motion capture; velocity by central differences.
  std::vector<Eigen::Vector3d> p0(kf.size());
  for (size_t k = 0; k < kf.size(); ++k) {
    Eigen::Quaterniond q;
    MocapBodyPoseAt(mocap, o.p_BM_m, kf[k].stamp_ns, &q, &p0[k]);
    kf[k].q[0] = q.x();
    kf[k].q[1] = q.y();
    kf[k].q[2] = q.z();
    kf[k].q[3] = q.w();
    for (int a = 0; a < 3; ++a) kf[k].p[a] = p0[k][a];
  }
  for (size_t k = 0; k < kf.size(); ++k) {
    const size_t a = k == 0 ? 0 : k - 1, b = k + 1 == kf.size() ? k : k + 1;
    const Eigen::Vector3d v =
        (p0[b] - p0[a]) / (static_cast<double>(kf[b].stamp_ns - kf[a].stamp_ns) * 1e-9);
    for (int c = 0; c < 3; ++c) kf[k].v[c] = v[c];
  }

  // ---- problem
  // The manifold and the loss outlive the problem, which does not own them.
  ceres::EigenQuaternionManifold quaternion_manifold;
  std::unique_ptr<ceres::LossFunction> mocap_loss;
  if (o.mocap_huber_scale > 0)
    mocap_loss = std::make_unique<ceres::HuberLoss>(o.mocap_huber_scale);
  ceres::SphereManifold<3> sphere_manifold;
  std::vector<std::unique_ptr<internal::LinePatchNormalManifold>> line_manifolds;
  std::unique_ptr<ceres::LossFunction> contact_loss;
  if (o.contact.huber_scale > 0)
    contact_loss = std::make_unique<ceres::HuberLoss>(o.contact.huber_scale);
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  for (KeyframeBlocks& b : kf) {
    problem.AddParameterBlock(b.q, 4, &quaternion_manifold);
    problem.AddParameterBlock(b.p, 3);
    problem.AddParameterBlock(b.v, 3);
    problem.AddParameterBlock(b.b, 6);
  }
  const ImuBias zero_bias;
  for (size_t k = 0; k + 1 < kf.size(); ++k) {
    ImuPreintegration pre(o.imu_noise, zero_bias);
    pre.IntegrateSamples(imu, kf[k].stamp_ns, kf[k + 1].stamp_ns);
    problem.AddResidualBlock(internal::ImuFactor::Create(pre), nullptr, kf[k].q, kf[k].p,
                             kf[k].v, kf[k].b, kf[k + 1].q, kf[k + 1].p, kf[k + 1].v);
    problem.AddResidualBlock(internal::BiasWalkFactor::Create(pre.dt_s(), o.imu_noise),
                             nullptr, kf[k].b, kf[k + 1].b);
  }
  // The keyframe at or before t_ns (t_ns within [first keyframe, IMU end]).
  auto keyframe_before = [&](int64_t t_ns) -> size_t {
    auto it = std::upper_bound(
        kf.begin(), kf.end(), t_ns,
        [](int64_t t, const KeyframeBlocks& b) { return t < b.stamp_ns; });
    return static_cast<size_t>(it - kf.begin()) - 1;
  };
  const int64_t kf_begin = kf.front().stamp_ns;
  internal::PreintegrationToSample to_sample_of(imu, o.imu_noise);
  std::unique_ptr<internal::CalibrationProblem> calibration;
  if (o.calibration.Any()) {
    calibration = std::make_unique<internal::CalibrationProblem>(o.calibration);
    calibration->AddTo(&problem, kf_begin, imu_end);
  }
  // The motion-capture and depth samples of each keyframe, stacked into one
  // residual block per keyframe (KeyframeMeasurementsFactor); with the lever
  // arm calibrated, with it (LeverArmKeyframeFactor; one block per sample
  // without compress_keyframe_measurements).
  const bool stack = !(calibration && o.calibration.lever_arm);
  std::vector<std::unique_ptr<internal::KeyframeMeasurementsFactor>> stacked(
      stack ? kf.size() : 0);
  auto stacked_at = [&](size_t k) {
    if (!stacked[k])
      stacked[k] = std::make_unique<internal::KeyframeMeasurementsFactor>();
    return stacked[k].get();
  };
  // With the lever arm: one compressed block per keyframe on q, p, v, b and
  // p_BM (internal::LeverArmKeyframeFactor, calibration_factors.h).
  const bool lever_stack = !stack && o.compress_keyframe_measurements;
  std::vector<std::unique_ptr<internal::LeverArmKeyframeFactor>> lever_stacked(
      lever_stack ? kf.size() : 0);
  auto lever_stacked_at = [&](size_t k) {
    if (!lever_stacked[k])
      lever_stacked[k] = std::make_unique<internal::LeverArmKeyframeFactor>();
    return lever_stacked[k].get();
  };
  for (const auto& [t_ns, m] : mocap) {
    if (t_ns < kf_begin || t_ns > imu_end) {
      ++summary->mocap_unused;
      continue;
    }
    const size_t k = keyframe_before(t_ns);
    const ImuPreintegration& to_sample = to_sample_of.To(k, kf[k].stamp_ns, t_ns);
    if (lever_stack)
      lever_stacked_at(k)->Add(internal::MocapFactor::WithLeverArmBlock(
                                   to_sample, m->q_WM, m->p_WM, o.mocap_position_std_m,
                                   o.mocap_attitude_std_rad),
                               o.mocap_huber_scale);
    else if (calibration && o.calibration.lever_arm)
      problem.AddResidualBlock(internal::MocapFactor::WithLeverArmBlock(
                                   to_sample, m->q_WM, m->p_WM, o.mocap_position_std_m,
                                   o.mocap_attitude_std_rad),
                               mocap_loss.get(), kf[k].q, kf[k].p, kf[k].v, kf[k].b,
                               calibration->lever_block());
    else if (stack)
      stacked_at(k)->Add(
          internal::MocapFactor::Create(to_sample, m->q_WM, m->p_WM, o.p_BM_m,
                                        o.mocap_position_std_m, o.mocap_attitude_std_rad),
          o.mocap_huber_scale);
    else
      problem.AddResidualBlock(
          internal::MocapFactor::Create(to_sample, m->q_WM, m->p_WM, o.p_BM_m,
                                        o.mocap_position_std_m, o.mocap_attitude_std_rad),
          mocap_loss.get(), kf[k].q, kf[k].p, kf[k].v, kf[k].b);
    ++summary->mocap_factors;
  }
  if (o.depth_std_m > 0) {
    for (const DepthSample& d : input.depth) {
      if (!std::isfinite(d.depth_m) || d.stamp_ns < kf_begin || d.stamp_ns > imu_end) {
        ++summary->depth_unused;
        continue;
      }
      const size_t k = keyframe_before(d.stamp_ns);
      const ImuPreintegration& to_sample = to_sample_of.To(k, kf[k].stamp_ns, d.stamp_ns);
      ceres::CostFunction* depth =
          internal::DepthFactor::Create(to_sample, d.depth_m, o.depth_std_m);
      if (stack)
        stacked_at(k)->Add(depth, 0.0);
      else if (lever_stack)
        lever_stacked_at(k)->Add(depth, 0.0);
      else
        problem.AddResidualBlock(depth, nullptr, kf[k].q, kf[k].p, kf[k].v, kf[k].b);
      ++summary->depth_factors;
    }
  }
  // Each stack as its Gauss–Newton square root (CompressedKeyframeFactor):
  // the same solve with 16 residuals per keyframe in place of ~62 (on the
  // 70 s pool_wall the solver's linear algebra and Jacobian handling run on
  // 22 000 residuals instead of 55 000).
  for (size_t k = 0; k < stacked.size(); ++k) {
    if (!stacked[k]) continue;
    ceres::CostFunction* cost =
        o.compress_keyframe_measurements
            ? new internal::CompressedKeyframeFactor(std::move(stacked[k]))
            : static_cast<ceres::CostFunction*>(stacked[k].release());
    problem.AddResidualBlock(cost, nullptr, kf[k].q, kf[k].p, kf[k].v, kf[k].b);
  }
  for (size_t k = 0; k < lever_stacked.size(); ++k)
    if (lever_stacked[k])
      problem.AddResidualBlock(lever_stacked[k].release(), nullptr, kf[k].q, kf[k].p,
                               kf[k].v, kf[k].b, calibration->lever_block());
  // ---- wall patches and contact factors
  std::vector<std::array<double, 4>> patch_blocks;  // n (3), d
  std::vector<char> held_point_like;                // per patch: held by IsPointLike
  std::vector<ceres::ResidualBlockId> contact_residuals, patch_prior_residuals;
  take_contacts();
  if (!contacts->empty() && o.contact.rod) {
    WallPatchMap patch_map(o.contact.patches);
    std::vector<size_t> used;
    int last_tap = contacts->front().tap;
    for (size_t i = 0; i < contacts->size(); ++i) {
      const ContactMeasurement& c = (*contacts)[i];
      if (c.t_ns < kf_begin || c.t_ns > imu_end || !c.p_WC.allFinite() ||
          !c.cov_W.allFinite() || !c.normal_W.allFinite() || !std::isfinite(c.psi_rad) ||
          !std::isfinite(c.theta_rad)) {
        ++summary->contacts_unused;
        continue;
      }
      if (c.tap != last_tap) summary->patch_merges += patch_map.MergeConsistent();
      last_tap = c.tap;
      patch_map.Add(c.p_WC, c.cov_W, c.normal_W);
      used.push_back(i);
    }
    summary->patch_merges += patch_map.MergeConsistent();
    const std::vector<WallPatch>& patches = patch_map.patches();
    patch_blocks.resize(patches.size());
    held_point_like.assign(patches.size(), 0);
    // A patch's offset block is the plane's offset at the patch's centre
    // (PlaneContactFactor's and CalibratedContactInputs' patch_centre_W),
    // read out at W's origin after the solve: about its centre a patch
    // touched along one line turns at its offset fixed, not along the curved
    // valley d = n(φ)ᵀ o.
    for (size_t j = 0; j < patches.size(); ++j) {
      std::array<double, 4>& b = patch_blocks[j];
      // A point-like patch (many contacts on one spot: the ROV holding
      // station) does not set its normal however many contacts it has: their
      // errors along n are shared (TiltFloorStd), so the fit's σ / (s √N)
      // overstates the tilt information N-fold and the solve turns the
      // normal by what pose and model errors pull (the 1 h pool_wall's last
      // 8 patches, spread 1.3 mm RMS, 1 900-12 500 contacts: 23-58° off the
      // wall, 3 rejected steps). Held at its contact normals' mean (the force
      // direction) when IsPointLike: on pool_wall those patches' contacts add
      // 0.04 of the prior's tilt information, one tap's sweep 0.6-1.6 (free).
      const bool point_like =
          o.contact.hold_point_patch_normals &&
          IsPointLike(patches[j], o.contact.patches.normal_prior_std_rad);
      // A patch whose contacts do not span it in two directions (one tap's
      // sweep: the fit's tilt σ above kSpannedTiltStd) is free to turn about
      // that line up to what pose and model errors pull; with
      // hold_line_patch_normals its normal is held at the contact normals'
      // mean (the force direction), only its offset estimated.
      constexpr double kSpannedTiltStd = 0.03;  // rad; the prior alone: 0.1
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> tilt(
          patches[j].covariance.topLeftCorner<2, 2>());
      const bool spanned = !point_like && (!o.contact.hold_line_patch_normals ||
                                           tilt.eigenvalues().maxCoeff() <=
                                               kSpannedTiltStd * kSpannedTiltStd);
      const Eigen::Vector3d n =
          spanned ? patches[j].n_W : patch_map.PriorNormal(static_cast<int>(j));
      for (int a = 0; a < 3; ++a) b[a] = n[a];
      b[3] = 0.0;  // nᵀ (centroid_W − centroid_W)
      // hold_line_patch_turn: a patch not spanned in two directions (as
      // above) and not point-like turns only about the axis across its line
      // of contacts (LinePatchNormalManifold), the line the larger axis of
      // its contacts' in-plane spread.
      const bool line_turn_held =
          !point_like && o.contact.hold_line_patch_turn && spanned &&
          tilt.eigenvalues().maxCoeff() > kSpannedTiltStd * kSpannedTiltStd;
      if (line_turn_held) {
        Eigen::Vector3d t1, t2;
        TangentBasis(patches[j].n_W, &t1, &t2);
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> spread(
            0.5 * (patches[j].spread_m2 + patches[j].spread_m2.transpose()));
        const Eigen::Vector2d e = spread.eigenvectors().col(1);  // the larger
        const Eigen::Vector3d u = e[0] * t1 + e[1] * t2;
        line_manifolds.push_back(
            std::make_unique<internal::LinePatchNormalManifold>(patches[j].n_W.cross(u)));
        problem.AddParameterBlock(b.data(), 3, line_manifolds.back().get());
        ++summary->patch_turns_held;
      } else {
        problem.AddParameterBlock(b.data(), 3, &sphere_manifold);
      }
      problem.AddParameterBlock(b.data() + 3, 1);
      if (!spanned) {
        problem.SetParameterBlockConstant(b.data());
        ++summary->patches_held;
      }
      if (point_like) held_point_like[j] = 1;
      patch_prior_residuals.push_back(problem.AddResidualBlock(
          internal::PatchNormalPrior::Create(patch_map.PriorNormal(static_cast<int>(j)),
                                             o.contact.patches.normal_prior_std_rad),
          nullptr, b.data()));
    }
    const model::MeasurementModel& model = o.contact.rod->model();
    const double radius = o.contact.rod->tip_radius();
    const double model_var =
        o.contact.patches.model_std_m * o.contact.patches.model_std_m;
    for (size_t u = 0; u < used.size(); ++u) {
      const ContactMeasurement& c = (*contacts)[used[u]];
      const int j = patch_map.assignment()[u];
      impl_->contact_patches[used[u]] = j;
      const size_t k = keyframe_before(c.t_ns);
      // σ_c along the patch normal at the initial attitude and velocity.
      const Eigen::Quaterniond q_k(kf[k].q[3], kf[k].q[0], kf[k].q[1], kf[k].q[2]);
      const double sigma_m = internal::ContactSigma(
          model, q_k, Eigen::Vector3d(kf[k].v[0], kf[k].v[1], kf[k].v[2]),
          o.contact.p_BA_m, c.theta_rad, c.psi_rad, patches[j].n_W,
          o.contact.theta_var_rad2, o.contact.psi_var_rad2, o.contact.stiffness_rel_var,
          o.contact.time_offset_var_s2, model_var);
      const ImuPreintegration& to_sample = to_sample_of.To(k, kf[k].stamp_ns, c.t_ns);
      if (calibration && o.calibration.AnyContact()) {
        double *b_a = nullptr, *b_b = nullptr, w = 0.0;
        calibration->KnotsAt(c.t_ns, &b_a, &b_b, &w);
        internal::CalibratedContactInputs in{&to_sample,
                                             &model,
                                             o.contact.p_BA_m,
                                             internal::GyroAt(imu, c.t_ns),
                                             c.theta_rad,
                                             c.psi_rad,
                                             o.contact.rod->stiffness(),
                                             w,
                                             radius,
                                             sigma_m};
        in.patch_centre_W = patches[j].centroid_W;
        contact_residuals.push_back(problem.AddResidualBlock(
            internal::CalibratedContactFactor::Create(in), contact_loss.get(), kf[k].q,
            kf[k].p, kf[k].v, kf[k].b, patch_blocks[static_cast<size_t>(j)].data(),
            patch_blocks[static_cast<size_t>(j)].data() + 3, calibration->contact_block(),
            b_a, b_b));
        calibration->NoteContact(contact_residuals.back(), c.tap);
        ++summary->contact_factors;
        continue;
      }
      contact_residuals.push_back(problem.AddResidualBlock(
          internal::PlaneContactFactor::Create(to_sample, model, o.contact.p_BA_m,
                                               c.theta_rad, c.psi_rad, radius, sigma_m,
                                               patches[j].centroid_W),
          contact_loss.get(), kf[k].q, kf[k].p, kf[k].v, kf[k].b,
          patch_blocks[static_cast<size_t>(j)].data(),
          patch_blocks[static_cast<size_t>(j)].data() + 3));
      ++summary->contact_factors;
    }
    impl_->patches = patches;
    summary->patches = static_cast<int>(patches.size());
  }
  summary->keyframes = static_cast<int>(kf.size());
  summary->imu_samples = static_cast<int>(imu.size());
  summary->build_time_s = SecondsSince(t_build);

  // ---- solve
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  // Levenberg–Marquardt damps with diag(JᵀJ) of the Jacobian it solves
  // with, so the Jacobi column scaling (1 / (1 + ‖column‖), every column's
  // norm ≫ 1 here) leaves the steps as they are: without it the same
  // iterations and estimates (pool_wall seeds 1–3 and corner: the same
  // trajectory.tum, final costs within 2e-15 relative) without the column norms
  // and the scaling of the Jacobian at every iteration. With calibration
  // states too (their columns in seconds, metres, a scale): the same
  // estimates and σ to the printed digits on clean calib_wall 25 s (all),
  // calib_yaw 80 s (lever arm), calib_encoder_mirror (seed 1), and
  // BM_BatchSmootherCalibration/1 57.1 -> 47.1 ms (loaded, medians of 10).
  solver_options.jacobi_scaling = false;
  solver_options.max_num_iterations = o.max_iterations;
  solver_options.function_tolerance = o.function_tolerance;
  solver_options.initial_trust_region_radius = o.initial_trust_region_radius;
  solver_options.num_threads = o.num_threads;
  solver_options.logging_type = ceres::SILENT;
  // With self-calibration states too, unless they stop in σ units
  // (calibration_stop_sigma). With the line patches' turn free, only on a
  // step already within kSafety of the tolerance (PredictedDecreaseStop's
  // small_step): the one-ratio prediction ended the encoder zero's last pass
  // 1–2 iterations early along that turn's slow tail (calib_encoder_mirror
  // seed 1: σ 0.140 → 0.114 mrad). With the turn held
  // (hold_line_patch_turn) there is no such tail: the same estimates with
  // and without small_step on calib_encoder_mirror seeds 1–3 (4.532 ± 0.103,
  // 4.658 ± 0.194, 4.639 ± 0.109 mrad), and 2 linear solves instead of 3.
  //
  // With calibration states the σ bounds of the steps are kept (Summary::
  // last_step_sigma); with calibration_stop_sigma they stop the solve, and
  // Ceres' relative tolerance is out of the way. That callback goes first:
  // Ceres calls none after one that ends the solve, and it must see the last
  // step (it only measures unless calibration_stop_sigma is set).
  SigmaStepStop sigma_stop(o.calibration_stop_sigma);
  if (o.calibration.Any()) solver_options.callbacks.push_back(&sigma_stop);
  PredictedDecreaseStop predicted_stop(
      o.function_tolerance, o.calibration.Any() && !o.contact.hold_line_patch_turn);
  if (o.stop_on_predicted_decrease &&
      !(o.calibration.Any() && o.calibration_stop_sigma > 0))
    solver_options.callbacks.push_back(&predicted_stop);
  if (o.calibration.Any() && o.calibration_stop_sigma > 0)
    solver_options.function_tolerance = 1e-12;
  ceres::Solver::Summary solver_summary;
  const auto t_solve = Clock::now();
  ceres::Solve(solver_options, &problem, &solver_summary);
  summary->solve_time_s = SecondsSince(t_solve);
  summary->iterations = static_cast<int>(solver_summary.iterations.size()) - 1;
  summary->preprocess_time_s = solver_summary.preprocessor_time_in_seconds +
                               solver_summary.postprocessor_time_in_seconds;
  summary->evaluation_time_s = solver_summary.residual_evaluation_time_in_seconds +
                               solver_summary.jacobian_evaluation_time_in_seconds;
  summary->jacobian_time_s = solver_summary.jacobian_evaluation_time_in_seconds;
  summary->linear_solver_time_s = solver_summary.linear_solver_time_in_seconds;
  summary->linear_solves = solver_summary.num_linear_solves;
  summary->jacobian_evaluations = solver_summary.num_jacobian_evaluations;
  summary->initial_cost = solver_summary.initial_cost;
  summary->final_cost = solver_summary.final_cost;
  // USER_SUCCESS: stopped by PredictedDecreaseStop.
  summary->converged = solver_summary.termination_type == ceres::CONVERGENCE ||
                       solver_summary.termination_type == ceres::USER_SUCCESS;
  summary->message = solver_summary.message;
  summary->last_step_sigma = sigma_stop.step_sigma();
  summary->step_contraction = sigma_stop.contraction();
  summary->rest_sigma = sigma_stop.rest_sigma();
  if (solver_summary.termination_type == ceres::FAILURE) return false;
  if (calibration) {
    std::vector<std::vector<double*>> chain;
    chain.reserve(kf.size());
    for (KeyframeBlocks& b : kf) chain.push_back({b.q, b.p, b.v, b.b});
    calibration->Finish(&problem, chain, &summary->calibration);
  }
  for (size_t j = 0; j < patch_blocks.size(); ++j) {
    WallPatch& P = impl_->patches[j];
    P.n_W = Eigen::Vector3d(patch_blocks[j][0], patch_blocks[j][1], patch_blocks[j][2])
                .normalized();
    // At W's origin: nᵀ x = d + nᵀ o (the block is d at the centre o).
    P.d_m = patch_blocks[j][3] +
            Eigen::Vector3d(patch_blocks[j][0], patch_blocks[j][1], patch_blocks[j][2])
                .dot(P.centroid_W);
    // A held point-like patch's normal is its prior's, which its contacts
    // set only to the floor (their shared errors), not to the fit's σ.
    if (held_point_like[j])
      P.covariance.topLeftCorner<2, 2>() =
          TiltFloorCovariance(P, o.contact.patches.normal_prior_std_rad);
  }

  // ---- marginal covariances of the poses
  std::vector<Eigen::Matrix<double, 6, 6>> cov(kf.size(),
                                               Eigen::Matrix<double, 6, 6>::Zero());
  if (o.compute_covariance &&
      o.covariance_method == Options::CovarianceMethod::kBlockTridiagonal) {
    const auto t_cov = Clock::now();
    // Every residual but the contact factors (their patches couple distant
    // keyframes) and the patch normal priors (they touch no keyframe).
    std::vector<ceres::ResidualBlockId> all, ids;
    problem.GetResidualBlocks(&all);
    std::sort(contact_residuals.begin(), contact_residuals.end());
    std::sort(patch_prior_residuals.begin(), patch_prior_residuals.end());
    ids.reserve(all.size());
    for (ceres::ResidualBlockId id : all)
      if (!std::binary_search(contact_residuals.begin(), contact_residuals.end(), id) &&
          !std::binary_search(patch_prior_residuals.begin(), patch_prior_residuals.end(),
                              id))
        ids.push_back(id);
    std::vector<Matrix15d> D, B;
    std::vector<Eigen::Matrix<double, 6, 6>> sigma;
    summary->covariance_ok = KeyframeInformation(problem, ids, kf, &D, &B) &&
                             BlockTridiagonalMarginals(&D, &B, &sigma);
    if (summary->covariance_ok) {
      for (size_t k = 0; k < kf.size(); ++k) {
        // φ = 2δ (Ceres' quaternion tangent, see below).
        cov[k].topLeftCorner<3, 3>() = 4.0 * sigma[k].topLeftCorner<3, 3>();
        cov[k].topRightCorner<3, 3>() = 2.0 * sigma[k].block<3, 3>(0, 3);
        cov[k].bottomLeftCorner<3, 3>() = 2.0 * sigma[k].block<3, 3>(3, 0);
        cov[k].bottomRightCorner<3, 3>() = sigma[k].block<3, 3>(3, 3);
      }
    } else {
      summary->message += "; covariance: the problem is rank deficient";
    }
    summary->covariance_time_s = SecondsSince(t_cov);
  } else if (o.compute_covariance) {
    const auto t_cov = Clock::now();
    ceres::Covariance::Options cov_options;
    cov_options.num_threads = o.num_threads;
    cov_options.algorithm_type = ceres::SPARSE_QR;
    ceres::Covariance covariance(cov_options);
    std::vector<std::pair<const double*, const double*>> blocks;
    blocks.reserve(3 * kf.size());
    for (const KeyframeBlocks& b : kf) {
      blocks.emplace_back(b.q, b.q);
      blocks.emplace_back(b.q, b.p);
      blocks.emplace_back(b.p, b.p);
    }
    summary->covariance_ok = covariance.Compute(blocks, &problem);
    if (summary->covariance_ok) {
      for (size_t k = 0; k < kf.size(); ++k) {
        // Ceres' quaternion tangent δ is half the rotation vector, in W:
        // φ = 2δ, so Σ_φφ = 4 Σ_δδ and Σ_φp = 2 Σ_δp.
        Eigen::Matrix<double, 3, 3, Eigen::RowMajor> qq, qp, pp;
        covariance.GetCovarianceBlockInTangentSpace(kf[k].q, kf[k].q, qq.data());
        covariance.GetCovarianceBlockInTangentSpace(kf[k].q, kf[k].p, qp.data());
        covariance.GetCovarianceBlockInTangentSpace(kf[k].p, kf[k].p, pp.data());
        cov[k].topLeftCorner<3, 3>() = 4.0 * qq;
        cov[k].topRightCorner<3, 3>() = 2.0 * qp;
        cov[k].bottomLeftCorner<3, 3>() = 2.0 * qp.transpose();
        cov[k].bottomRightCorner<3, 3>() = pp;
      }
    } else {
      summary->message += "; covariance: the problem is rank deficient";
    }
    summary->covariance_time_s = SecondsSince(t_cov);
  }

  impl_->keyframes.resize(kf.size());
  for (size_t k = 0; k < kf.size(); ++k) {
    KeyframeEstimate& e = impl_->keyframes[k];
    e.state.stamp_ns = kf[k].stamp_ns;
    e.state.q_WB =
        Eigen::Quaterniond(kf[k].q[3], kf[k].q[0], kf[k].q[1], kf[k].q[2]).normalized();
    e.state.p_WB = Eigen::Vector3d(kf[k].p[0], kf[k].p[1], kf[k].p[2]);
    e.state.v_WB = Eigen::Vector3d(kf[k].v[0], kf[k].v[1], kf[k].v[2]);
    e.state.bias = BiasOf(kf[k].b);
    e.pose_covariance = cov[k];
  }
  return true;
}

bool BatchSmoother::PoseAt(int64_t stamp_ns, Eigen::Isometry3d* X_WB) const {
  Eigen::Matrix3d R;
  Eigen::Vector3d p, v;
  size_t k = 0;
  if (!Propagate(stamp_ns, &R, &p, &v, &k)) return false;
  X_WB->setIdentity();
  X_WB->linear() = R;
  X_WB->translation() = p;
  return true;
}

bool BatchSmoother::Propagate(int64_t stamp_ns, Eigen::Matrix3d* R_WB,
                              Eigen::Vector3d* p_WB, Eigen::Vector3d* v_WB,
                              size_t* keyframe) const {
  const std::vector<KeyframeEstimate>& kf = impl_->keyframes;
  if (kf.empty() || stamp_ns < kf.front().state.stamp_ns ||
      stamp_ns > impl_->imu.back().stamp_ns)
    return false;
  auto it = std::upper_bound(
      kf.begin(), kf.end(), stamp_ns,
      [](int64_t t, const KeyframeEstimate& e) { return t < e.state.stamp_ns; });
  *keyframe = static_cast<size_t>(it - kf.begin()) - 1;
  const KeyframeState& s = (it - 1)->state;
  *R_WB = s.q_WB.toRotationMatrix();
  *p_WB = s.p_WB;
  *v_WB = s.v_WB;
  if (stamp_ns > s.stamp_ns) {
    ImuPreintegration pre(impl_->options.imu_noise, s.bias);
    pre.Reset(s.bias, false);  // the pose only
    pre.IntegrateSamples(impl_->imu, s.stamp_ns, stamp_ns);
    pre.Predict(s.q_WB.toRotationMatrix(), s.p_WB, s.v_WB, s.bias, R_WB, p_WB, v_WB);
  }
  return true;
}

bool BatchSmoother::PoseEstimateAt(int64_t stamp_ns, contact::PoseEstimate* out) const {
  Eigen::Matrix3d R;
  Eigen::Vector3d p, v;
  size_t k = 0;
  if (!Propagate(stamp_ns, &R, &p, &v, &k)) return false;
  const std::vector<KeyframeEstimate>& kf = impl_->keyframes;
  const std::vector<ImuSample>& imu = impl_->imu;
  *out = contact::PoseEstimate();
  out->q_WB = Eigen::Quaterniond(R).normalized();
  out->p_WB = p;
  out->v_WB = v;
  // The gyro at the stamp, linearly interpolated (held at the ends).
  auto it =
      std::lower_bound(imu.begin(), imu.end(), stamp_ns,
                       [](const ImuSample& a, int64_t t) { return a.stamp_ns < t; });
  Eigen::Vector3d w_B;
  if (it == imu.begin()) {
    w_B = it->w_B_rad_s;
  } else if (it == imu.end()) {
    w_B = imu.back().w_B_rad_s;
  } else {
    const ImuSample& a = *(it - 1);
    const double s = static_cast<double>(stamp_ns - a.stamp_ns) /
                     static_cast<double>(it->stamp_ns - a.stamp_ns);
    w_B = a.w_B_rad_s + s * (it->w_B_rad_s - a.w_B_rad_s);
  }
  out->w_WB = R * (w_B - kf[k].state.bias.gyro_rad_s);
  // Covariance: interpolated between the keyframes either side.
  Eigen::Matrix<double, 6, 6> cov = kf[k].pose_covariance;
  if (k + 1 < kf.size()) {
    const double s = static_cast<double>(stamp_ns - kf[k].state.stamp_ns) /
                     static_cast<double>(kf[k + 1].state.stamp_ns - kf[k].state.stamp_ns);
    cov = (1.0 - s) * cov + s * kf[k + 1].pose_covariance;
  }
  // φ in W (left) → δ in B (right): R Exp(δ) = Exp(Rδ) R, so δ = Rᵀφ.
  out->cov_rot = R.transpose() * cov.topLeftCorner<3, 3>() * R;
  out->cov_p = cov.bottomRightCorner<3, 3>();
  return true;
}

}  // namespace feeler::estimation

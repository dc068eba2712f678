#include "feeler/estimation/window_estimator.h"

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>
#include <sstream>
#include <utility>
#include <vector>

#include "estimation/check.h"
#include "estimation/factors.h"
#include "estimation/marginalization.h"
#include "estimation/mocap_free_factors.h"
#include "feeler/common/so3.h"

namespace feeler::estimation {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// A solve's time cap, checked after each iteration from the first step on.
// Ceres' own cap (max_solver_time_in_seconds) also stops a solve before its
// first step when the set-up and the first evaluation alone exceed it (a
// loaded machine's preemption, or a cap below one iteration's time): then no
// solve moves the window, which runs on the IMU alone (pool_wall with a
// 0.1 ms cap: 20 m RMS off; window_time_cap_test.cc).
class TimeCapAfterFirstStep : public ceres::IterationCallback {
 public:
  TimeCapAfterFirstStep(Clock::time_point start, double cap_s, bool stop_on_matched_step)
      : start_(start), cap_s_(cap_s), stop_on_matched_step_(stop_on_matched_step) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    // A rejected step whose Gauss–Newton model promised less than
    // kModelDecreaseTol: the solve is as converged as it gets (see below).
    if (s.iteration >= 1 && !s.step_is_successful && s.relative_decrease != 0 &&
        std::abs(s.cost_change / s.relative_decrease) < kModelDecreaseTol) {
      stopped_converged_ = true;
      stopped_message_ =
          "a rejected step's model decrease is below the tolerance (converged)";
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    if (s.iteration >= 1 && !s.step_is_successful) step_rejected_ = true;
    // A taken step whose actual decrease matched its model's to within
    // kModelDecreaseTol (or whose model promised less): the cost is quadratic
    // along the step to that tolerance, the point is at the model's minimum,
    // and what is left to gain is of the order of the mismatch. On the 70 s
    // pool_wall replay: 2.04 -> 1.76 iterations per solve, capped solves
    // 101 -> 46, ~25 % less CPU; window trajectory, contact and map RMS within
    // 1.1, 0.6 and 10 µm (the 10: pillar seed 2, lower) and NEES fraction
    // within 0.15 % on pool_wall, corner and pillar seeds 1-3. Not without
    // motion capture (fixed planes): there the along-wall position is weakly
    // observed, a small decrease is a large move along it, and on corner_long
    // the drift grew from 1.0 to 4.3 m at an unchanged σ of 1.2 m
    // (mocap_free_test.cc). Only while no step of the solve was rejected:
    // after a rejection Dogleg shrinks its region until it binds, and a step
    // cut at the region's edge can match its model while the Gauss–Newton
    // step's decrease is still ahead.
    if (stop_on_matched_step_ && !step_rejected_ && s.iteration >= 1 &&
        s.step_is_successful && s.relative_decrease != 0) {
      const double model_decrease = s.cost_change / s.relative_decrease;
      if (std::abs(model_decrease) < kModelDecreaseTol ||
          std::abs(s.cost_change - model_decrease) < kModelDecreaseTol) {
        stopped_converged_ = true;
        stopped_message_ =
            "a taken step's decrease matches its model's to the tolerance (converged)";
        return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
      }
    }
    return s.iteration >= 1 && SecondsSince(start_) >= cap_s_
               ? ceres::SOLVER_TERMINATE_SUCCESSFULLY
               : ceres::SOLVER_CONTINUE;
  }
  bool stopped_converged() const { return stopped_converged_; }
  const char* stopped_message() const { return stopped_message_; }

  // The cost is ½ Σ of whitened residuals squared (½ χ²). Near the optimum
  // the Gauss–Newton step often raises the cost (the bias-correction
  // Jacobians are first order), and Dogleg then halves its trust region
  // without changing the step until the region binds: on the 70 s pool_wall
  // replay 623 of the 828 iterations of the solves of 8 or more were
  // rejected, 419 of them the same candidate again, most with a model
  // decrease of 1e-3 to 1e-2. What such a step promises bounds what the
  // remaining iterations can gain: a decrease of 0.01 is a move of
  // √(2 · 0.01) ≈ 0.14 standard deviations along the step. Stopping there
  // leaves the window's trajectory, contact and map RMS within 0.1 µm and
  // its NEES fraction equal on pool_wall, corner and pillar seeds 1-3, with
  // 8 % fewer iterations and a quarter fewer solves stopped by a cap.
  static constexpr double kModelDecreaseTol = 0.01;

 private:
  Clock::time_point start_;
  double cap_s_;
  bool stop_on_matched_step_;
  bool stopped_converged_ = false;
  bool step_rejected_ = false;  ///< A step of this solve was rejected.
  const char* stopped_message_ = "";
};

// A factor evaluated with its Jacobians at every call, the residuals and
// Jacobians of the last two points kept: a call at one of them (the same
// parameter values, bit for bit) copies them. Ceres evaluates an accepted
// step's point twice (its cost, then its Jacobian); a solve that stops on
// its function tolerance evaluates a candidate that it does not take after
// the last Jacobian; the covariances and the marginalization linearise at
// the solution, and the next solve starts there for every factor that no new
// keyframe touches. With two points kept, each of these is one evaluation.
// The Jacobians cost little beside the residuals for these factors (the
// propagated pose and its rotations are shared), so the points evaluated for
// their cost alone (a rejected or untaken candidate) cost little more: on
// the 70 s pool_wall replay ~16 % less CPU, results within 0.1 µm (the same
// values; the order of some sums differs). Owns the factor; not thread-safe
// (the window solves on one thread).
class LastPointsCache final : public ceres::CostFunction {
 public:
  explicit LastPointsCache(std::unique_ptr<ceres::CostFunction> cost)
      : cost_(std::move(cost)) {
    set_num_residuals(cost_->num_residuals());
    *mutable_parameter_block_sizes() = cost_->parameter_block_sizes();
    FEELER_ESTIMATION_CHECK(parameter_block_sizes().size() <= kMaxBlocks,
                            "cached factor: too many parameter blocks");
    size_t ambient = 0;
    for (const int32_t n : parameter_block_sizes()) ambient += static_cast<size_t>(n);
    const size_t m = static_cast<size_t>(num_residuals());
    for (Point& p : points_) {
      p.x.resize(ambient);
      p.r.resize(m);
      p.J.resize(ambient * m);
    }
  }

  bool Evaluate(double const* const* x, double* residuals,
                double** jacobians) const override {
    const std::vector<int32_t>& sizes = parameter_block_sizes();
    const size_t m = static_cast<size_t>(num_residuals());
    int k = Find(x);
    if (k < 0) {
      k = newest_ == 0 ? 1 : 0;  // the older point makes room
      Point& p = points_[k];
      p.valid = false;
      double* J[kMaxBlocks];
      size_t o = 0, a = 0;
      for (size_t b = 0; b < sizes.size(); ++b) {
        J[b] = p.J.data() + o;
        o += m * static_cast<size_t>(sizes[b]);
        std::copy(x[b], x[b] + sizes[b], p.x.data() + a);
        a += static_cast<size_t>(sizes[b]);
      }
      if (!cost_->Evaluate(x, p.r.data(), J)) return false;
      p.valid = true;
    }
    newest_ = k;
    const Point& p = points_[k];
    std::copy(p.r.begin(), p.r.end(), residuals);
    if (jacobians != nullptr) {
      size_t o = 0;
      for (size_t b = 0; b < sizes.size(); ++b) {
        const size_t n = m * static_cast<size_t>(sizes[b]);
        if (jacobians[b] != nullptr)
          std::copy(p.J.data() + o, p.J.data() + o + n, jacobians[b]);
        o += n;
      }
    }
    return true;
  }

 private:
  static constexpr size_t kMaxBlocks = 8;
  struct Point {
    bool valid = false;
    std::vector<double> x, r, J;  // J: the blocks' row-major Jacobians in turn
  };

  // The kept point at x, or −1.
  int Find(double const* const* x) const {
    const std::vector<int32_t>& sizes = parameter_block_sizes();
    for (int k = 0; k < 2; ++k) {
      const Point& p = points_[k];
      if (!p.valid) continue;
      bool same = true;
      size_t a = 0;
      for (size_t b = 0; same && b < sizes.size(); ++b) {
        same = std::equal(x[b], x[b] + sizes[b], p.x.data() + a);
        a += static_cast<size_t>(sizes[b]);
      }
      if (same) return k;
    }
    return -1;
  }

  std::unique_ptr<ceres::CostFunction> cost_;
  mutable Point points_[2];
  mutable int newest_ = 0;
};

// `cost` in a LastPointsCache.
ceres::CostFunction* Cached(ceres::CostFunction* cost) {
  return new LastPointsCache(std::unique_ptr<ceres::CostFunction>(cost));
}

using Matrix15d = Eigen::Matrix<double, 15, 15>;
constexpr int kKeyframeTangent = 15;  // φ/2 (Ceres' δ), p, v, b_g, b_a

// A wall patch: its parameter blocks (n on the unit sphere, d), whether they
// are in the problem (the window), and its prior not yet folded into the
// marginalization prior (on n from the contact normals when new; on (n, d)
// from its marginal covariance when it re-enters the window).
struct Patch {
  int index = 0;  // in the WallPatchMap
  double x[4] = {1, 0, 0, 0};
  bool active = false;
  int window_contacts = 0;  // contact factors on keyframes of the window
  std::unique_ptr<ceres::CostFunction> pending_prior;
  bool pending_on_d = false;  // the pending prior is on (n, d), not n alone
  ceres::ResidualBlockId pending_id = nullptr;
  bool in_system = false;  // scratch: collected for a marginalization
  // Over (δ of the sphere manifold's tangent at n, δd).
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  bool covariance_ok = false;

  std::vector<internal::BlockRef> Blocks() {
    internal::BlockRef n{x, 3, false};
    n.sphere = true;
    return {n, {x + 3, 1, false}};
  }
  internal::FactorRef PendingFactor() {
    internal::FactorRef f{pending_prior.get(), nullptr, {x}};
    if (pending_on_d) f.blocks.push_back(x + 3);
    return f;
  }
};

struct ContactRef {
  std::unique_ptr<ceres::CostFunction> cost;
  Patch* patch = nullptr;
};

// A keyframe of the window: its parameter blocks, laid out as the factors
// expect, and the factors that it owns — the ones to its measurements and
// those from the previous keyframe (null for the window's oldest, whose link
// to the past is the marginalization prior).
struct Keyframe {
  int64_t stamp_ns = 0;
  double q[4] = {0, 0, 0, 1};  // x, y, z, w
  double p[3] = {0, 0, 0};
  double v[3] = {0, 0, 0};
  double b[6] = {0, 0, 0, 0, 0, 0};
  std::unique_ptr<ceres::CostFunction> imu_from_previous, bias_from_previous;
  std::unique_ptr<ceres::CostFunction> initial_prior;
  // Stacks of motion-capture and depth samples (KeyframeMeasurementsFactor).
  std::vector<std::unique_ptr<ceres::CostFunction>> measurements;
  int mocap_samples = 0, depth_samples = 0;  // in `measurements`
  std::vector<ContactRef> contacts;
  // Mocap-free: the contacts on fixed walls (stacks: their loss inside) and
  // the Gauss–Markov velocity link from the previous keyframe (null: off).
  std::vector<std::unique_ptr<ceres::CostFunction>> plane_contacts;
  std::unique_ptr<ceres::CostFunction> velocity_from_previous;

  ImuBias bias() const {
    ImuBias out;
    out.gyro_rad_s = Eigen::Vector3d(b[0], b[1], b[2]);
    out.accel_m_s2 = Eigen::Vector3d(b[3], b[4], b[5]);
    return out;
  }
  Eigen::Quaterniond quaternion() const {
    return Eigen::Quaterniond(q[3], q[0], q[1], q[2]).normalized();
  }
  KeyframeState State() const {
    KeyframeState s;
    s.stamp_ns = stamp_ns;
    s.q_WB = quaternion();
    s.p_WB = Eigen::Vector3d(p[0], p[1], p[2]);
    s.v_WB = Eigen::Vector3d(v[0], v[1], v[2]);
    s.bias = bias();
    return s;
  }
  void Clear() {
    imu_from_previous.reset();
    bias_from_previous.reset();
    initial_prior.reset();
    measurements.clear();
    mocap_samples = 0;
    depth_samples = 0;
    contacts.clear();
    plane_contacts.clear();
    velocity_from_previous.reset();
  }
  std::vector<internal::BlockRef> Blocks() {
    return {{q, 4, true}, {p, 3, false}, {v, 3, false}, {b, 6, false}};
  }
};

struct Snapshot {
  double q[4], p[3], v[3], b[6];
};

// The covariance of the state (φ, p, v, b_g, b_a) at the end of `pre` from
// that of keyframe k at its start (φ in W: R = Exp(φ) R̂), with
// R = R_i ΔR(b), v = v_i + g Δt + R_i Δv(b), p = p_i + v_i Δt + ½ g Δt² +
// R_i Δp(b), the preintegration noise (δφ, δv, δp) and the bias walk:
//   φ  = φ_i + R ∂ΔR/∂b_g δb_g + R δφ
//   δv = δv_i − [R_i Δv]× φ_i + R_i (∂Δv/∂b_g δb_g + ∂Δv/∂b_a δb_a) + R_i δv_pre
//   δp = δp_i − [R_i Δp]× φ_i + Δt δv_i + R_i (∂Δp/∂b δb) + R_i δp_pre
Matrix15d PropagateCovariance(const ImuPreintegration& pre, const Keyframe& k,
                              const Matrix15d& cov) {
  const Eigen::Matrix3d R_i = k.quaternion().toRotationMatrix();
  const ImuBias bias = k.bias();
  const Eigen::Matrix3d R = R_i * pre.CorrectedDeltaR(bias);
  Matrix15d F = Matrix15d::Identity();
  F.block<3, 3>(0, 9) = R * pre.dR_dbg();
  F.block<3, 3>(3, 0) = -common::so3::Skew<double>(R_i * pre.CorrectedDeltaP(bias));
  F.block<3, 3>(3, 6) = pre.dt_s() * Eigen::Matrix3d::Identity();
  F.block<3, 3>(3, 9) = R_i * pre.dp_dbg();
  F.block<3, 3>(3, 12) = R_i * pre.dp_dba();
  F.block<3, 3>(6, 0) = -common::so3::Skew<double>(R_i * pre.CorrectedDeltaV(bias));
  F.block<3, 3>(6, 9) = R_i * pre.dv_dbg();
  F.block<3, 3>(6, 12) = R_i * pre.dv_dba();
  Eigen::Matrix<double, 15, 9> G = Eigen::Matrix<double, 15, 9>::Zero();
  G.block<3, 3>(0, 0) = R;
  G.block<3, 3>(6, 3) = R_i;
  G.block<3, 3>(3, 6) = R_i;
  Matrix15d out = F * cov * F.transpose() + G * pre.covariance() * G.transpose();
  const ImuNoise& n = pre.noise();
  for (int a = 0; a < 3; ++a) {
    out(9 + a, 9 + a) +=
        n.gyro_bias_walk_rad_s2_sqrt_s * n.gyro_bias_walk_rad_s2_sqrt_s * pre.dt_s();
    out(12 + a, 12 + a) +=
        n.accel_bias_walk_m_s3_sqrt_s * n.accel_bias_walk_m_s3_sqrt_s * pre.dt_s();
  }
  return 0.5 * (out + out.transpose());
}

}  // namespace

WindowEstimator::Options WindowEstimator::Options::FromConfig(
    const config::SystemConfig& system) {
  Options o;
  static_cast<MeasurementNoise&>(o) = MeasurementNoise::FromConfig(system);
  o.contact = BatchSmoother::Options::FromConfig(system).contact;
  return o;
}

bool WindowEstimator::Options::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = what;
    return false;
  };
  if (window_keyframes < 2) return fail("window_keyframes: must be >= 2");
  if (!(keyframe_interval_s >= 0.005 && keyframe_interval_s <= 1.0))
    return fail("keyframe_interval_s: must be in [0.005, 1] s");
  if (!MeasurementNoise::IsValid(error)) return false;
  if (!(std::isfinite(initial_velocity_std_m_s) &&
        std::isfinite(initial_gyro_bias_std_rad_s) &&
        std::isfinite(initial_accel_bias_std_m_s2)))
    return fail("initial_*_std: must be finite");
  if (max_iterations < 1) return fail("max_iterations: must be >= 1");
  if (!(max_solve_time_s > 0 && std::isfinite(max_solve_time_s)))
    return fail("max_solve_time_s: must be > 0");
  if (!(contact.theta_var_rad2 >= 0 && contact.psi_var_rad2 >= 0 &&
        contact.stiffness_rel_var >= 0 && contact.time_offset_var_s2 >= 0))
    return fail("contact: variances must be >= 0");
  if (!(contact.huber_scale >= 0)) return fail("contact.huber_scale: must be >= 0");
  if (!contact.patches.IsValid(error)) return false;
  for (const FixedPlane& w : fixed_planes)
    if (!(w.n_W.allFinite() && std::abs(w.n_W.norm() - 1.0) < 1e-6 &&
          std::isfinite(w.d_m)))
      return fail("fixed_planes: normals must be unit, offsets finite");
  if (!(fixed_plane_gate_m > 0)) return fail("fixed_plane_gate_m: must be > 0");
  if (!(fixed_plane_gate_sigmas >= 0 && std::isfinite(fixed_plane_gate_sigmas)))
    return fail("fixed_plane_gate_sigmas: must be >= 0");
  if (!(velocity_gauss_markov_std_m_s >= 0 &&
        std::isfinite(velocity_gauss_markov_std_m_s) &&
        velocity_gauss_markov_time_s > 0 && std::isfinite(velocity_gauss_markov_time_s)))
    return fail("velocity_gauss_markov_*: std must be >= 0, time > 0");
  return true;
}

std::string WindowEstimator::Summary::BriefReport() const {
  std::ostringstream s;
  s << "window: " << keyframes << " keyframes, " << mocap_factors << " mocap, "
    << depth_factors << " depth, " << contact_factors << " contact factors on " << patches
    << " patches" << (has_prior ? ", prior" : "") << "; " << iterations
    << " iterations, cost " << initial_cost << " -> " << final_cost << " ("
    << (converged ? "converged"
        : hit_cap ? "capped"
                  : "not converged")
    << "); solve " << 1e3 * solve_time_s << " ms, covariance " << 1e3 * covariance_time_s
    << " ms, marginalization " << 1e3 * marginalization_time_s << " ms (" << marginalized
    << " keyframes), total " << 1e3 * total_time_s << " ms"
    << (covariance_ok ? "" : " (no covariance)");
  if (!message.empty()) s << "; " << message;
  return s.str();
}

struct WindowEstimator::Impl {
  Options options;
  Statistics stats;
  ceres::EigenQuaternionManifold quaternion_manifold;
  ceres::SphereManifold<3> sphere_manifold;
  std::unique_ptr<ceres::LossFunction> contact_loss;  // the mocap stacks hold theirs
  // The window's problem, kept across solves: it owns none of its costs,
  // losses or manifolds.
  std::unique_ptr<ceres::Problem> problem;

  // IMU samples from the window's oldest keyframe on; the first `processed`
  // have been walked for keyframes.
  std::vector<ImuSample> imu;
  size_t processed = 0;
  int64_t first_imu_ns = 0;
  int64_t imu_count = 0;
  int64_t last_imu_ns = 0, last_mocap_ns = 0, last_depth_ns = 0;
  bool any_imu = false, any_mocap = false, any_depth = false;
  MocapSample first_mocap;

  // Measurements not yet covered by the IMU, in stamp order.
  std::vector<MocapSample> pending_mocap;
  std::vector<DepthSample> pending_depth;
  std::vector<ContactMeasurement> pending_contacts;
  int64_t last_contact_ns = 0;
  bool any_contact = false;

  WallPatchMap patch_map;
  std::vector<std::unique_ptr<Patch>> patches;  // by WallPatchMap index
  std::vector<Patch*> prior_patches;            // in the prior, after the keyframe
  std::vector<BatchSmoother::KeyframeEstimate> retired;  // by the last Solve
  Matrix15d oldest_covariance = Matrix15d::Zero();
  bool oldest_covariance_ok = false;

  std::vector<std::unique_ptr<Keyframe>> window;          // oldest first
  std::vector<std::unique_ptr<Keyframe>> spare;           // recycled
  std::unique_ptr<internal::MarginalizationPrior> prior;  // on window.front()

  // From the newest keyframe to the last processed IMU sample, linearised at
  // the newest keyframe's bias.
  ImuPreintegration latest;
  ImuPreintegration to_sample;
  // Newest keyframe's covariance over (φ, p, v, b_g, b_a), from the last
  // Solve; valid when newest_covariance_ok.
  Matrix15d newest_covariance = Matrix15d::Zero();
  bool newest_covariance_ok = false;
  bool solve_due = false;

  explicit Impl(const Options& o)
      : options(o),
        patch_map(o.contact.patches),
        latest(o.imu_noise),
        to_sample(o.imu_noise) {
    if (o.contact.huber_scale > 0)
      contact_loss = std::make_unique<ceres::HuberLoss>(o.contact.huber_scale);
    ceres::Problem::Options po;
    po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.enable_fast_removal = true;
    problem = std::make_unique<ceres::Problem>(po);
    window.reserve(o.window_keyframes + 2);
    spare.reserve(o.window_keyframes + 2);
  }

  std::unique_ptr<Keyframe> NewKeyframe() {
    if (spare.empty()) return std::make_unique<Keyframe>();
    std::unique_ptr<Keyframe> k = std::move(spare.back());
    spare.pop_back();
    return k;
  }

  int64_t MeanImuPeriodNs() const {
    return imu_count > 1 ? (last_imu_ns - first_imu_ns) / (imu_count - 1) : 0;
  }

  void AddBlocks(Keyframe* k) {
    problem->AddParameterBlock(k->q, 4, &quaternion_manifold);
    problem->AddParameterBlock(k->p, 3);
    problem->AddParameterBlock(k->v, 3);
    problem->AddParameterBlock(k->b, 6);
  }

  void CreateFirstKeyframe(int64_t stamp_ns) {
    std::unique_ptr<Keyframe> k = NewKeyframe();
    k->stamp_ns = stamp_ns;
    const Eigen::Quaterniond q = first_mocap.q_WM.normalized();
    const Eigen::Vector3d p = first_mocap.p_WM - q * options.p_BM_m;  // R_BM = I
    k->q[0] = q.x();
    k->q[1] = q.y();
    k->q[2] = q.z();
    k->q[3] = q.w();
    for (int a = 0; a < 3; ++a) {
      k->p[a] = p[a];
      k->v[a] = 0.0;
    }
    for (double& x : k->b) x = 0.0;
    if (options.initial_velocity_std_m_s > 0 && options.initial_gyro_bias_std_rad_s > 0 &&
        options.initial_accel_bias_std_m_s2 > 0) {
      k->initial_prior.reset(internal::VelocityBiasPrior::Create(
          Eigen::Vector3d::Zero(), Eigen::Matrix<double, 6, 1>::Zero(),
          options.initial_velocity_std_m_s, options.initial_gyro_bias_std_rad_s,
          options.initial_accel_bias_std_m_s2));
    }
    AddBlocks(k.get());
    if (k->initial_prior)
      problem->AddResidualBlock(k->initial_prior.get(), nullptr, k->v, k->b);
    latest.Reset(k->bias());
    window.push_back(std::move(k));
    ++stats.keyframes;
    solve_due = true;
  }

  void CreateKeyframe(int64_t stamp_ns) {
    const Keyframe& prev = *window.back();
    std::unique_ptr<Keyframe> k = NewKeyframe();
    k->stamp_ns = stamp_ns;
    Eigen::Matrix3d R;
    Eigen::Vector3d p, v;
    latest.Predict(prev.quaternion().toRotationMatrix(),
                   Eigen::Vector3d(prev.p[0], prev.p[1], prev.p[2]),
                   Eigen::Vector3d(prev.v[0], prev.v[1], prev.v[2]), prev.bias(), &R, &p,
                   &v);
    const Eigen::Quaterniond q = Eigen::Quaterniond(R).normalized();
    k->q[0] = q.x();
    k->q[1] = q.y();
    k->q[2] = q.z();
    k->q[3] = q.w();
    for (int a = 0; a < 3; ++a) {
      k->p[a] = p[a];
      k->v[a] = v[a];
    }
    std::copy(prev.b, prev.b + 6, k->b);
    // Until the next Solve, the new keyframe's covariance is the previous
    // one's propagated.
    if (newest_covariance_ok)
      newest_covariance = PropagateCovariance(latest, prev, newest_covariance);
    k->imu_from_previous.reset(Cached(internal::ImuFactor::Create(latest)));
    k->bias_from_previous.reset(
        internal::BiasWalkFactor::Create(latest.dt_s(), options.imu_noise));
    AddBlocks(k.get());
    Keyframe& a = *window.back();
    problem->AddResidualBlock(k->imu_from_previous.get(), nullptr, a.q, a.p, a.v, a.b,
                              k->q, k->p, k->v);
    problem->AddResidualBlock(k->bias_from_previous.get(), nullptr, a.b, k->b);
    if (options.velocity_gauss_markov_std_m_s > 0) {
      k->velocity_from_previous = std::make_unique<internal::VelocityGaussMarkovFactor>(
          latest.dt_s(), options.velocity_gauss_markov_std_m_s,
          options.velocity_gauss_markov_time_s);
      problem->AddResidualBlock(k->velocity_from_previous.get(), nullptr, a.v, k->v);
    }
    latest.Reset(k->bias());
    window.push_back(std::move(k));
    ++stats.keyframes;
    solve_due = true;
  }

  // Walks the IMU samples not yet walked: the first keyframe at the first
  // sample at or after the first motion-capture sample's true instant, then
  // one per interval (a sample counts when it is at least half a mean sample
  // period short of the interval, as in the BatchSmoother).
  void AdvanceKeyframes() {
    const int64_t interval_ns = std::llround(options.keyframe_interval_s * 1e9);
    const int64_t latency_ns = std::llround(options.mocap_latency_s * 1e9);
    for (; processed < imu.size(); ++processed) {
      const ImuSample& s = imu[processed];
      if (window.empty()) {
        if (any_mocap && s.stamp_ns >= first_mocap.stamp_ns - latency_ns)
          CreateFirstKeyframe(s.stamp_ns);
        continue;
      }
      const ImuSample& a = imu[processed - 1];
      const double dt_s = static_cast<double>(s.stamp_ns - a.stamp_ns) * 1e-9;
      latest.Integrate(0.5 * (a.w_B_rad_s + s.w_B_rad_s), 0.5 * (a.f_B_m_s2 + s.f_B_m_s2),
                       dt_s);
      if (s.stamp_ns - window.back()->stamp_ns >= interval_ns - MeanImuPeriodNs() / 2)
        CreateKeyframe(s.stamp_ns);
    }
    // Before the first keyframe only the last second of IMU is kept.
    if (window.empty() && !imu.empty()) {
      const int64_t keep_from = imu.back().stamp_ns - 1'000'000'000LL;
      size_t n = 0;
      while (n < imu.size() && imu[n].stamp_ns < keep_from) ++n;
      imu.erase(imu.begin(), imu.begin() + n);
      processed -= n;
    }
  }

  // The window's keyframe at or before t_ns; null before the oldest.
  Keyframe* KeyframeBefore(int64_t t_ns) {
    for (size_t k = window.size(); k-- > 0;)
      if (window[k]->stamp_ns <= t_ns) return window[k].get();
    return nullptr;
  }

  void AttachPending() {
    const int64_t newest_imu_ns = imu.back().stamp_ns;
    const int64_t latency_ns = std::llround(options.mocap_latency_s * 1e9);
    // The motion-capture and depth samples of one keyframe attached by this
    // call are stacked into one residual block (KeyframeMeasurementsFactor:
    // the motion capture robust per sample as with its own block), a
    // fraction of Ceres' per-block cost. (As its Gauss–Newton square root,
    // CompressedKeyframeFactor, a stack costs more here: its QR at every
    // Jacobian evaluation outweighs the rows it saves Ceres on a window.)
    std::vector<
        std::pair<Keyframe*, std::unique_ptr<internal::KeyframeMeasurementsFactor>>>
        stacks;
    auto stack_of = [&stacks](Keyframe* k) {
      for (auto& [owner, stack] : stacks)
        if (owner == k) return stack.get();
      stacks.emplace_back(k, std::make_unique<internal::KeyframeMeasurementsFactor>());
      return stacks.back().second.get();
    };
    size_t n = 0;
    for (; n < pending_mocap.size(); ++n) {
      const MocapSample& m = pending_mocap[n];
      const int64_t t_ns = m.stamp_ns - latency_ns;
      if (t_ns > newest_imu_ns) break;
      Keyframe* k = KeyframeBefore(t_ns);
      if (k == nullptr) {
        ++stats.mocap_unused;
        continue;
      }
      to_sample.Reset(k->bias(), false);
      if (t_ns > k->stamp_ns) to_sample.IntegrateSamples(imu, k->stamp_ns, t_ns);
      internal::KeyframeMeasurementsFactor* stack = stack_of(k);
      stack->Add(internal::MocapFactor::Create(to_sample, m.q_WM, m.p_WM, options.p_BM_m,
                                               options.mocap_position_std_m,
                                               options.mocap_attitude_std_rad),
                 options.mocap_huber_scale);
      ++k->mocap_samples;
      ++stats.mocap_factors;
    }
    pending_mocap.erase(pending_mocap.begin(), pending_mocap.begin() + n);
    n = 0;
    for (; n < pending_depth.size(); ++n) {
      const DepthSample& d = pending_depth[n];
      if (d.stamp_ns > newest_imu_ns) break;
      Keyframe* k = options.depth_std_m > 0 ? KeyframeBefore(d.stamp_ns) : nullptr;
      if (k == nullptr) {
        ++stats.depth_unused;
        continue;
      }
      to_sample.Reset(k->bias(), false);
      if (d.stamp_ns > k->stamp_ns)
        to_sample.IntegrateSamples(imu, k->stamp_ns, d.stamp_ns);
      internal::KeyframeMeasurementsFactor* stack = stack_of(k);
      stack->Add(internal::DepthFactor::Create(to_sample, d.depth_m, options.depth_std_m),
                 0.0);
      ++k->depth_samples;
      ++stats.depth_factors;
    }
    pending_depth.erase(pending_depth.begin(), pending_depth.begin() + n);
    for (auto& [k, stack] : stacks) {
      k->measurements.emplace_back(Cached(stack.release()));
      problem->AddResidualBlock(k->measurements.back().get(), nullptr, k->q, k->p, k->v,
                                k->b);
    }
    n = 0;
    for (; n < pending_contacts.size(); ++n) {
      const ContactMeasurement& c = pending_contacts[n];
      if (c.t_ns > newest_imu_ns) break;
      Keyframe* k = options.contact.rod ? KeyframeBefore(c.t_ns) : nullptr;
      if (k == nullptr) {
        ++stats.contacts_unused;
        continue;
      }
      AttachContact(c, k);
    }
    pending_contacts.erase(pending_contacts.begin(), pending_contacts.begin() + n);
  }

  // The prior on a patch's normal from its contacts' force directions, as
  // the patch's pending prior (replacing the one in the problem).
  void RemakeNormalPrior(Patch* P) {
    if (P->pending_id != nullptr) problem->RemoveResidualBlock(P->pending_id);
    P->pending_prior.reset(internal::PatchNormalPrior::Create(
        patch_map.PriorNormal(P->index), options.contact.patches.normal_prior_std_rad));
    P->pending_on_d = false;
    P->pending_id = problem->AddResidualBlock(P->pending_prior.get(), nullptr, P->x);
  }

  void ActivatePatch(Patch* P) {
    problem->AddParameterBlock(P->x, 3, &sphere_manifold);
    problem->AddParameterBlock(P->x + 3, 1);
    P->active = true;
    if (!P->covariance_ok) {
      RemakeNormalPrior(P);
      return;
    }
    // Back in the window: a prior at its estimate with its marginal
    // covariance.
    const std::vector<internal::BlockRef> blocks = P->Blocks();
    const Eigen::Matrix3d H = P->covariance.inverse();
    internal::MarginalizationPrior* map_prior =
        H.allFinite() ? internal::MarginalizeBlocks(blocks, 0, H, Eigen::Vector3d::Zero())
                      : nullptr;
    if (map_prior == nullptr) {
      RemakeNormalPrior(P);
      return;
    }
    P->pending_prior.reset(map_prior);
    P->pending_on_d = true;
    P->pending_id = problem->AddResidualBlock(map_prior, nullptr, P->x, P->x + 3);
  }

  // Associates a contact with a patch and adds its factor on keyframe k.
  void AttachContact(const ContactMeasurement& c, Keyframe* k) {
    if (!options.fixed_planes.empty()) {
      AttachFixedPlaneContact(c, k);
      return;
    }
    const int j = patch_map.Add(c.p_WC, c.cov_W, c.normal_W);
    Patch* P = nullptr;
    if (j == static_cast<int>(patches.size())) {
      patches.push_back(std::make_unique<Patch>());
      P = patches.back().get();
      P->index = j;
      const WallPatch& fit = patch_map.patches()[static_cast<size_t>(j)];
      for (int a = 0; a < 3; ++a) P->x[a] = fit.n_W[a];
      P->x[3] = fit.n_W.dot(fit.centroid_W);
      ActivatePatch(P);
      ++stats.patches;
    } else {
      P = patches[static_cast<size_t>(j)].get();
      if (!P->active)
        ActivatePatch(P);
      else if (!P->pending_on_d && P->pending_id != nullptr)
        RemakeNormalPrior(P);  // with this contact's normal
    }
    const Eigen::Vector3d n_W(P->x[0], P->x[1], P->x[2]);
    const double sigma_m = internal::ContactSigma(
        options.contact.rod->model(), k->quaternion(),
        Eigen::Vector3d(k->v[0], k->v[1], k->v[2]), options.contact.p_BA_m, c.theta_rad,
        c.psi_rad, n_W.normalized(), options.contact.theta_var_rad2,
        options.contact.psi_var_rad2, options.contact.stiffness_rel_var,
        options.contact.time_offset_var_s2,
        options.contact.patches.model_std_m * options.contact.patches.model_std_m);
    to_sample.Reset(k->bias(), false);
    if (c.t_ns > k->stamp_ns) to_sample.IntegrateSamples(imu, k->stamp_ns, c.t_ns);
    ContactRef ref;
    ref.cost.reset(Cached(internal::PlaneContactFactor::Create(
        to_sample, options.contact.rod->model(), options.contact.p_BA_m, c.theta_rad,
        c.psi_rad, options.contact.rod->tip_radius(), sigma_m)));
    ref.patch = P;
    problem->AddResidualBlock(ref.cost.get(), contact_loss.get(), k->q, k->p, k->v, k->b,
                              P->x, P->x + 3);
    k->contacts.push_back(std::move(ref));
    ++P->window_contacts;
    ++stats.contact_factors;
  }

  // Mocap-free: places a contact localised in B with keyframe k's pose
  // propagated to its instant and adds its factor against the nearest fixed
  // wall in the gates (none: unused).
  void AttachFixedPlaneContact(const ContactMeasurement& c, Keyframe* k) {
    to_sample.Reset(k->bias(), false);
    if (c.t_ns > k->stamp_ns) to_sample.IntegrateSamples(imu, k->stamp_ns, c.t_ns);
    Eigen::Matrix3d R_WB;
    Eigen::Vector3d p_WB, v_WB;
    to_sample.Predict(
        k->quaternion().toRotationMatrix(), Eigen::Vector3d(k->p[0], k->p[1], k->p[2]),
        Eigen::Vector3d(k->v[0], k->v[1], k->v[2]), k->bias(), &R_WB, &p_WB, &v_WB);
    const Eigen::Vector3d p_WC = p_WB + R_WB * c.p_WC;
    const bool has_normal = c.normal_W.squaredNorm() > 1e-12;
    const Eigen::Vector3d normal_W =
        has_normal ? Eigen::Vector3d(R_WB * c.normal_W.normalized()) : Eigen::Vector3d();
    const double cos_gate = std::cos(options.contact.patches.normal_gate_rad);
    const bool mahalanobis = options.fixed_plane_gate_sigmas > 0 && newest_covariance_ok;
    const Eigen::Matrix<double, 6, 6> cov_pose = newest_covariance.topLeftCorner<6, 6>();
    const Options::FixedPlane* best = nullptr;
    double best_score = 0.0;
    for (const Options::FixedPlane& w : options.fixed_planes) {
      if (has_normal && normal_W.dot(w.n_W) < cos_gate) continue;
      const double e = std::abs(w.n_W.dot(p_WC) - w.d_m);
      double gate = options.fixed_plane_gate_m, score = e / gate;
      if (mahalanobis) {
        const double sigma = std::sqrt(internal::FixedPlaneDistanceVariance(
            w.n_W, R_WB, c.p_WC, cov_pose, c.cov_W, w.offset_std_m));
        if (sigma > 0) {  // else (a degenerate covariance) the fixed gate
          gate = std::max(gate, options.fixed_plane_gate_sigmas * sigma);
          score = e / sigma;
        }
      }
      if (e <= gate && (best == nullptr || score < best_score)) {
        best_score = score;
        best = &w;
      }
    }
    if (best == nullptr) {
      ++stats.contacts_unused;
      return;
    }
    // σ at the state (FixedPlaneContactFactor): the angles' variances go in
    // as they are, the time offset's and the model's as a constant.
    const double psi_var = options.contact.psi_var_rad2 +
                           c.psi_rad * c.psi_rad * options.contact.stiffness_rel_var;
    const double v_n = best->n_W.dot(Eigen::Vector3d(k->v[0], k->v[1], k->v[2]));
    // (1 µm² at least: the factor's σ stays > 0 with the chord along n.)
    const double rest_var =
        std::max(1e-12, v_n * v_n * options.contact.time_offset_var_s2 +
                            options.contact.patches.model_std_m *
                                options.contact.patches.model_std_m);
    auto stack = std::make_unique<internal::KeyframeMeasurementsFactor>();
    stack->Add(new internal::FixedPlaneContactFactor(
                   to_sample, options.contact.rod->model(), options.contact.p_BA_m,
                   c.theta_rad, c.psi_rad, options.contact.rod->tip_radius(), best->n_W,
                   best->d_m, options.contact.theta_var_rad2, psi_var, rest_var),
               options.contact.huber_scale);
    problem->AddResidualBlock(stack.get(), nullptr, k->q, k->p, k->v, k->b);
    k->plane_contacts.push_back(std::move(stack));
    ++stats.contact_factors;
  }

  // The patches in the window, in creation order.
  std::vector<Patch*> ActivePatches() const {
    std::vector<Patch*> out;
    for (const auto& P : patches)
      if (P->active) out.push_back(P.get());
    return out;
  }

  // Every factor of the window with its blocks.
  void CollectFactors(std::vector<internal::FactorRef>* factors) {
    factors->clear();
    for (size_t i = 0; i < window.size(); ++i) {
      Keyframe& k = *window[i];
      if (i > 0 && k.imu_from_previous) {
        Keyframe& a = *window[i - 1];
        factors->push_back(
            {k.imu_from_previous.get(), nullptr, {a.q, a.p, a.v, a.b, k.q, k.p, k.v}});
        factors->push_back({k.bias_from_previous.get(), nullptr, {a.b, k.b}});
        if (k.velocity_from_previous)
          factors->push_back({k.velocity_from_previous.get(), nullptr, {a.v, k.v}});
      }
      if (k.initial_prior)
        factors->push_back({k.initial_prior.get(), nullptr, {k.v, k.b}});
      for (const auto& f : k.measurements)  // stacks: their loss inside
        factors->push_back({f.get(), nullptr, {k.q, k.p, k.v, k.b}});
      for (const auto& f : k.plane_contacts)  // stacks: their loss inside
        factors->push_back({f.get(), nullptr, {k.q, k.p, k.v, k.b}});
      for (const ContactRef& c : k.contacts)
        factors->push_back({c.cost.get(),
                            contact_loss.get(),
                            {k.q, k.p, k.v, k.b, c.patch->x, c.patch->x + 3}});
    }
    for (const auto& P : patches)
      if (P->active && P->pending_prior) factors->push_back(P->PendingFactor());
    if (prior) factors->push_back({prior.get(), nullptr, PriorBlocks()});
  }

  // The prior's parameter blocks: the oldest keyframe's, then its patches'.
  std::vector<double*> PriorBlocks() const {
    const Keyframe& k = *window.front();
    std::vector<double*> blocks = {const_cast<double*>(k.q), const_cast<double*>(k.p),
                                   const_cast<double*>(k.v), const_cast<double*>(k.b)};
    for (Patch* P : prior_patches) {
      blocks.push_back(P->x);
      blocks.push_back(P->x + 3);
    }
    return blocks;
  }

  // Folds the oldest keyframe into the prior on the next one and the patches
  // that a later keyframe still touches; the patches that none touches leave
  // the window with it. False when the linearisation fails (the keyframe is
  // dropped without a prior then).
  bool MarginalizeOldest() {
    Keyframe& k0 = *window[0];
    Keyframe& k1 = *window[1];
    std::vector<internal::FactorRef> factors;
    for (const auto& f : k0.measurements)  // stacks: their loss inside
      factors.push_back({f.get(), nullptr, {k0.q, k0.p, k0.v, k0.b}});
    for (const auto& f : k0.plane_contacts)  // stacks: their loss inside
      factors.push_back({f.get(), nullptr, {k0.q, k0.p, k0.v, k0.b}});
    if (k0.initial_prior)
      factors.push_back({k0.initial_prior.get(), nullptr, {k0.v, k0.b}});
    if (prior) factors.push_back({prior.get(), nullptr, PriorBlocks()});
    if (k1.imu_from_previous) {
      factors.push_back({k1.imu_from_previous.get(),
                         nullptr,
                         {k0.q, k0.p, k0.v, k0.b, k1.q, k1.p, k1.v}});
      factors.push_back({k1.bias_from_previous.get(), nullptr, {k0.b, k1.b}});
      if (k1.velocity_from_previous)
        factors.push_back({k1.velocity_from_previous.get(), nullptr, {k0.v, k1.v}});
    }
    // The patches of the system: the prior's and those k0 touches.
    std::vector<Patch*> involved = prior_patches;
    for (Patch* P : involved) P->in_system = true;
    for (const ContactRef& c : k0.contacts) {
      factors.push_back({c.cost.get(),
                         contact_loss.get(),
                         {k0.q, k0.p, k0.v, k0.b, c.patch->x, c.patch->x + 3}});
      --c.patch->window_contacts;
      if (!c.patch->in_system) {
        c.patch->in_system = true;
        involved.push_back(c.patch);
      }
    }
    std::vector<Patch*> kept_patches, dropped_patches;
    for (Patch* P : involved) {
      P->in_system = false;
      if (P->pending_prior) factors.push_back(P->PendingFactor());
      (P->window_contacts > 0 ? kept_patches : dropped_patches).push_back(P);
    }
    std::vector<internal::BlockRef> blocks = k0.Blocks();
    int dropped_size = kKeyframeTangent;
    for (Patch* P : dropped_patches) {
      const std::vector<internal::BlockRef> b = P->Blocks();
      blocks.insert(blocks.end(), b.begin(), b.end());
      dropped_size += 3;
    }
    std::vector<internal::BlockRef> kept = k1.Blocks();
    for (Patch* P : kept_patches) {
      const std::vector<internal::BlockRef> b = P->Blocks();
      kept.insert(kept.end(), b.begin(), b.end());
    }
    blocks.insert(blocks.end(), kept.begin(), kept.end());
    Eigen::MatrixXd H;
    Eigen::VectorXd b;
    internal::MarginalizationPrior* next = nullptr;
    if (internal::Linearise(factors, blocks, &H, &b))
      next = internal::MarginalizeBlocks(kept, dropped_size, H, b);

    // The problem: the patches' folded priors, k0 (with every factor on it:
    // its measurements, the IMU link to k1, the old prior), the patches that
    // leave; then the new prior.
    for (Patch* P : involved) {
      if (P->pending_id != nullptr) problem->RemoveResidualBlock(P->pending_id);
      P->pending_id = nullptr;
      P->pending_prior.reset();
    }
    for (double* x : {k0.q, k0.p, k0.v, k0.b}) problem->RemoveParameterBlock(x);
    for (Patch* P : dropped_patches) {
      problem->RemoveParameterBlock(P->x);
      problem->RemoveParameterBlock(P->x + 3);
      P->active = false;
    }
    prior.reset(next);
    prior_patches = next != nullptr ? kept_patches : std::vector<Patch*>();
    k1.imu_from_previous.reset();
    k1.bias_from_previous.reset();
    k1.velocity_from_previous.reset();
    std::unique_ptr<Keyframe> dropped = std::move(window.front());
    window.erase(window.begin());
    dropped->Clear();
    spare.push_back(std::move(dropped));
    if (prior) problem->AddResidualBlock(prior.get(), nullptr, PriorBlocks());
    ++stats.marginalized;
    return next != nullptr;
  }

  // The marginal covariances of the newest and the oldest keyframe and of
  // the patches in the window, from the window's Hessian H. The blocks are
  // ordered with the wanted ones last, t = (oldest, patches, newest), after
  // the keyframes between, u: with H = L Lᵀ (Cholesky), the marginal
  // covariance of t is (L_tt L_ttᵀ)⁻¹, the inverse of the Schur complement
  // H_tt − H_tu H_uu⁻¹ H_ut, from the factor alone (no solve with H); the
  // chain u is eliminated block by block (internal::TrailingMarginalCovariance).
  bool WindowCovariances() {
    std::vector<internal::FactorRef> factors;
    CollectFactors(&factors);
    const std::vector<Patch*> active = ActivePatches();
    std::vector<internal::BlockRef> blocks;
    auto append = [&blocks](const std::vector<internal::BlockRef>& b) {
      blocks.insert(blocks.end(), b.begin(), b.end());
    };
    for (size_t i = 1; i + 1 < window.size(); ++i) append(window[i]->Blocks());
    append(window.front()->Blocks());
    for (Patch* P : active) append(P->Blocks());
    if (window.size() > 1) append(window.back()->Blocks());
    Eigen::MatrixXd H;
    Eigen::VectorXd g;
    if (!internal::Linearise(factors, blocks, &H, &g)) return false;
    const int np = 3 * static_cast<int>(active.size());
    const int nk = window.size() > 1 ? 2 * kKeyframeTangent : kKeyframeTangent;
    const int m = nk + np;  // the trailing block t
    // The keyframes between are a chain (only the IMU factors link them, to
    // their neighbours): they are eliminated block by block.
    Eigen::MatrixXd X;
    if (!internal::TrailingMarginalCovariance(H, m, kKeyframeTangent, &X)) return false;
    // Ceres' quaternion tangent δ is half the rotation vector: φ = 2δ.
    Eigen::Matrix<double, 15, 1> t = Eigen::Matrix<double, 15, 1>::Ones();
    t.head<3>().setConstant(2.0);
    auto keyframe_block = [&](int offset) {
      Matrix15d C = X.block(offset, offset, kKeyframeTangent, kKeyframeTangent);
      C = 0.5 * (C + C.transpose());
      return Matrix15d(t.asDiagonal() * C * t.asDiagonal());
    };
    const Matrix15d oldest = keyframe_block(0);
    const Matrix15d newest = keyframe_block(window.size() > 1 ? m - kKeyframeTangent : 0);
    if (!newest.allFinite() || !(newest.diagonal().array() > 0).all()) return false;
    newest_covariance = newest;
    oldest_covariance = oldest;
    oldest_covariance_ok = oldest.allFinite() && (oldest.diagonal().array() > 0).all();
    for (size_t i = 0; i < active.size(); ++i) {
      const int o = kKeyframeTangent + 3 * static_cast<int>(i);
      Eigen::Matrix3d C = X.block(o, o, 3, 3);
      C = 0.5 * (C + C.transpose());
      active[i]->covariance = C;
      active[i]->covariance_ok = C.allFinite() && (C.diagonal().array() > 0).all();
    }
    return true;
  }

  void RefreshLatest() {
    const Keyframe& k = *window.back();
    latest.Reset(k.bias());
    const int64_t t1 = imu[processed - 1].stamp_ns;
    if (t1 > k.stamp_ns) latest.IntegrateSamples(imu, k.stamp_ns, t1);
  }

  void TrimImu() {
    const int64_t from = window.front()->stamp_ns;
    size_t n = 0;
    while (n + 1 < imu.size() && imu[n + 1].stamp_ns <= from) ++n;
    imu.erase(imu.begin(), imu.begin() + n);
    processed -= n;
  }
};

WindowEstimator::WindowEstimator(const Options& options) {
  std::string error;
  FEELER_ESTIMATION_CHECK(options.IsValid(&error), error.c_str());
  impl_ = std::make_unique<Impl>(options);
}

WindowEstimator::~WindowEstimator() = default;

void WindowEstimator::Push(const ImuSample& sample) {
  Impl& m = *impl_;
  if (!(sample.w_B_rad_s.allFinite() && sample.f_B_m_s2.allFinite()) ||
      (m.any_imu && sample.stamp_ns <= m.last_imu_ns)) {
    ++m.stats.imu_rejected;
    return;
  }
  if (!m.any_imu) m.first_imu_ns = sample.stamp_ns;
  m.any_imu = true;
  m.last_imu_ns = sample.stamp_ns;
  ++m.imu_count;
  m.imu.push_back(sample);
  m.AdvanceKeyframes();
}

void WindowEstimator::Push(const MocapSample& sample) {
  Impl& m = *impl_;
  if (!(sample.p_WM.allFinite() && sample.q_WM.coeffs().allFinite() &&
        sample.q_WM.norm() > 0.5) ||
      (m.any_mocap && sample.stamp_ns <= m.last_mocap_ns)) {
    ++m.stats.mocap_rejected;
    return;
  }
  if (!m.any_mocap) m.first_mocap = sample;
  m.any_mocap = true;
  m.last_mocap_ns = sample.stamp_ns;
  m.pending_mocap.push_back(sample);
  m.AdvanceKeyframes();
}

void WindowEstimator::Push(const DepthSample& sample) {
  Impl& m = *impl_;
  if (!std::isfinite(sample.depth_m) ||
      (m.any_depth && sample.stamp_ns <= m.last_depth_ns)) {
    ++m.stats.depth_rejected;
    return;
  }
  m.any_depth = true;
  m.last_depth_ns = sample.stamp_ns;
  m.pending_depth.push_back(sample);
}

void WindowEstimator::Push(const ContactMeasurement& contact) {
  Impl& m = *impl_;
  if (!(contact.p_WC.allFinite() && contact.cov_W.allFinite() &&
        contact.normal_W.allFinite() && std::isfinite(contact.psi_rad) &&
        std::isfinite(contact.theta_rad)) ||
      (m.any_contact && contact.t_ns < m.last_contact_ns)) {
    ++m.stats.contacts_unused;
    return;
  }
  m.any_contact = true;
  m.last_contact_ns = contact.t_ns;
  m.pending_contacts.push_back(contact);
}

bool WindowEstimator::SolveDue() const { return impl_->solve_due; }

bool WindowEstimator::Solve(Summary* summary) {
  Impl& m = *impl_;
  *summary = Summary();
  const auto t_total = Clock::now();
  if (m.window.empty()) {
    summary->message = "no keyframe yet (no motion-capture sample inside the IMU's span)";
    return false;
  }
  m.solve_due = false;
  ++m.stats.solves;
  m.AttachPending();

  m.retired.clear();
  std::vector<Snapshot> before(m.window.size());
  for (size_t i = 0; i < m.window.size(); ++i) {
    Keyframe& k = *m.window[i];
    std::copy(k.q, k.q + 4, before[i].q);
    std::copy(k.p, k.p + 3, before[i].p);
    std::copy(k.v, k.v + 3, before[i].v);
    std::copy(k.b, k.b + 6, before[i].b);
    summary->mocap_factors += k.mocap_samples;
    summary->depth_factors += k.depth_samples;
    summary->contact_factors += static_cast<int>(k.contacts.size());
  }
  const std::vector<Patch*> active = m.ActivePatches();
  std::vector<std::array<double, 4>> patches_before(active.size());
  for (size_t i = 0; i < active.size(); ++i)
    std::copy(active[i]->x, active[i]->x + 4, patches_before[i].begin());
  summary->keyframes = static_cast<int>(m.window.size());
  summary->patches = static_cast<int>(active.size());
  summary->has_prior = m.prior != nullptr;
  ceres::Problem& problem = *m.problem;

  // ---- solve
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  // Eigen's sparse LDLᵀ: for the window's ~165 tangent coordinates its set-up
  // per solve (ordering, symbolic analysis) costs less than SuiteSparse's;
  // the 70 s pool_wall replay ~6 % less CPU (CXSparse: as SuiteSparse;
  // SPARSE_SCHUR and DENSE_SCHUR slower), results within 0.1 µm.
  solver_options.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
  solver_options.max_num_iterations = m.options.max_iterations;
  const auto t_solve = Clock::now();
  // The time cap from the first step on (TimeCapAfterFirstStep); Ceres' own
  // stays at its default.
  TimeCapAfterFirstStep time_cap(t_solve, m.options.max_solve_time_s,
                                 m.options.fixed_planes.empty());
  solver_options.callbacks.push_back(&time_cap);
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  // Dogleg: a rejected step shrinks the trust region without a new
  // factorisation (Levenberg–Marquardt refactorises for every λ). On the 70 s
  // pool_wall replay Ceres' time per solve drops by ~25 % at equal accuracy
  // (trajectory, contact and map RMS within 1 µm of Levenberg–Marquardt's on
  // pool_wall, corner and pillar).
  solver_options.trust_region_strategy_type = ceres::DOGLEG;
  // Ceres' default function tolerance (1e-6) and initial trust region (1e4).
  // A tolerance of 1e-4 with an initial region of 100 saved ≈ 5 % CPU but,
  // with solves cut by the time cap on a loaded machine, the window diverged
  // (pool_wall replay, 3 of 4 runs under load: trajectory error ~1 km; the
  // likely mechanism: a small first region needs steps to grow that a capped
  // solve does not get, and each solve starts from it again).
  ceres::Solver::Summary solver_summary;
  ceres::Solve(solver_options, &problem, &solver_summary);
  summary->solve_time_s = SecondsSince(t_solve);
  summary->iterations = static_cast<int>(solver_summary.iterations.size()) - 1;
  summary->initial_cost = solver_summary.initial_cost;
  summary->final_cost = solver_summary.final_cost;
  summary->converged = solver_summary.termination_type == ceres::CONVERGENCE;
  summary->hit_cap = solver_summary.termination_type == ceres::NO_CONVERGENCE ||
                     (solver_summary.termination_type == ceres::USER_SUCCESS &&
                      !time_cap.stopped_converged());
  summary->message = solver_summary.message;
  if (time_cap.stopped_converged()) {
    summary->converged = true;
    summary->message = time_cap.stopped_message();
  }
  if (solver_summary.termination_type == ceres::FAILURE ||
      solver_summary.termination_type == ceres::USER_FAILURE) {
    for (size_t i = 0; i < m.window.size(); ++i) {
      Keyframe& k = *m.window[i];
      std::copy(before[i].q, before[i].q + 4, k.q);
      std::copy(before[i].p, before[i].p + 3, k.p);
      std::copy(before[i].v, before[i].v + 3, k.v);
      std::copy(before[i].b, before[i].b + 6, k.b);
    }
    for (size_t i = 0; i < active.size(); ++i)
      std::copy(patches_before[i].begin(), patches_before[i].end(), active[i]->x);
    summary->total_time_s = SecondsSince(t_total);
    return false;
  }

  // ---- covariances: newest and oldest keyframe, patches
  m.oldest_covariance_ok = false;
  if (m.options.compute_covariance) {
    const auto t_cov = Clock::now();
    summary->covariance_ok = m.WindowCovariances();
    summary->covariance_time_s = SecondsSince(t_cov);
  }
  m.newest_covariance_ok = summary->covariance_ok;

  // ---- marginalization
  const auto t_marg = Clock::now();
  while (static_cast<int>(m.window.size()) > m.options.window_keyframes) {
    BatchSmoother::KeyframeEstimate e;
    e.state = m.window.front()->State();
    if (m.oldest_covariance_ok) {
      const Matrix15d& C = m.oldest_covariance;
      e.pose_covariance = C.topLeftCorner<6, 6>();
    }
    m.oldest_covariance_ok = false;  // the next oldest's is not known
    m.retired.push_back(e);
    if (!m.MarginalizeOldest())
      summary->message += "; marginalization failed: the prior was dropped";
    ++summary->marginalized;
  }
  summary->marginalization_time_s = SecondsSince(t_marg);
  m.RefreshLatest();
  m.TrimImu();
  summary->total_time_s = SecondsSince(t_total);
  return true;
}

bool WindowEstimator::LatestPose(Eigen::Isometry3d* X_WB,
                                 Eigen::Matrix<double, 6, 6>* cov,
                                 int64_t* stamp_ns) const {
  const Impl& m = *impl_;
  if (m.window.empty()) return false;
  const Keyframe& k = *m.window.back();
  const Eigen::Matrix3d R_i = k.quaternion().toRotationMatrix();
  const ImuBias bias = k.bias();
  Eigen::Matrix3d R;
  Eigen::Vector3d p, v;
  m.latest.Predict(R_i, Eigen::Vector3d(k.p[0], k.p[1], k.p[2]),
                   Eigen::Vector3d(k.v[0], k.v[1], k.v[2]), bias, &R, &p, &v);
  X_WB->setIdentity();
  X_WB->linear() = R;
  X_WB->translation() = p;
  if (stamp_ns) *stamp_ns = m.imu[m.processed - 1].stamp_ns;
  if (cov) {
    cov->setZero();
    if (m.newest_covariance_ok)
      *cov = PropagateCovariance(m.latest, k, m.newest_covariance).topLeftCorner<6, 6>();
  }
  return true;
}

int WindowEstimator::num_keyframes() const {
  return static_cast<int>(impl_->window.size());
}

KeyframeState WindowEstimator::keyframe(int index) const {
  FEELER_ESTIMATION_CHECK(index >= 0 && index < num_keyframes(),
                          "keyframe index out of the window");
  return impl_->window[index]->State();
}

const std::vector<BatchSmoother::KeyframeEstimate>& WindowEstimator::marginalized()
    const {
  return impl_->retired;
}

std::vector<WallPatch> WindowEstimator::Patches() const {
  const Impl& m = *impl_;
  std::vector<WallPatch> out = m.patch_map.patches();
  for (size_t j = 0; j < out.size() && j < m.patches.size(); ++j) {
    const Patch& P = *m.patches[j];
    WallPatch& W = out[j];
    const Eigen::Vector3d n = Eigen::Vector3d(P.x[0], P.x[1], P.x[2]).normalized();
    W.n_W = n;
    W.d_m = P.x[3];
    if (!P.covariance_ok) continue;
    // (δ, δd) → (δn₁, δn₂, δd at the centroid): n' = n + B δ (B the sphere
    // manifold's Plus Jacobian), δn_k = t_kᵀ B δ, and the plane moves at the
    // centroid c by δd − cᵀ B δ.
    Eigen::Matrix<double, 3, 2, Eigen::RowMajor> B;
    m.sphere_manifold.PlusJacobian(P.x, B.data());
    Eigen::Vector3d t1, t2;
    TangentBasis(n, &t1, &t2);
    Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
    M.row(0).head<2>() = t1.transpose() * B;
    M.row(1).head<2>() = t2.transpose() * B;
    M.row(2).head<2>() = -W.centroid_W.transpose() * B;
    M(2, 2) = 1.0;
    W.covariance = M * P.covariance * M.transpose();
  }
  return out;
}

const WindowEstimator::Statistics& WindowEstimator::statistics() const {
  return impl_->stats;
}

const WindowEstimator::Options& WindowEstimator::options() const {
  return impl_->options;
}

}  // namespace feeler::estimation

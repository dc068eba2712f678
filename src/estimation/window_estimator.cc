#include "feeler/estimation/window_estimator.h"

#include <ceres/ceres.h>
#include <ceres/manifold.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <utility>
#include <vector>

#include "estimation/check.h"
#include "estimation/factors.h"
#include "estimation/marginalization.h"
#include "feeler/common/so3.h"

namespace feeler::estimation {
namespace {

using Clock = std::chrono::steady_clock;
double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

using Matrix15d = Eigen::Matrix<double, 15, 15>;
constexpr int kKeyframeTangent = 15;  // φ/2 (Ceres' δ), p, v, b_g, b_a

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
  std::vector<std::unique_ptr<ceres::CostFunction>> mocap, depth;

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
    mocap.clear();
    depth.clear();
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
  return true;
}

std::string WindowEstimator::Summary::BriefReport() const {
  std::ostringstream s;
  s << "window: " << keyframes << " keyframes, " << mocap_factors << " mocap, "
    << depth_factors << " depth factors" << (has_prior ? ", prior" : "") << "; "
    << iterations << " iterations, cost " << initial_cost << " -> " << final_cost << " ("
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
  std::unique_ptr<ceres::LossFunction> mocap_loss;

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
      : options(o), latest(o.imu_noise), to_sample(o.imu_noise) {
    if (o.mocap_huber_scale > 0)
      mocap_loss = std::make_unique<ceres::HuberLoss>(o.mocap_huber_scale);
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
    k->imu_from_previous.reset(internal::ImuFactor::Create(latest));
    k->bias_from_previous.reset(
        internal::BiasWalkFactor::Create(latest.dt_s(), options.imu_noise));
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
      to_sample.Reset(k->bias());
      if (t_ns > k->stamp_ns) to_sample.IntegrateSamples(imu, k->stamp_ns, t_ns);
      k->mocap.emplace_back(internal::MocapFactor::Create(
          to_sample, m.q_WM, m.p_WM, options.p_BM_m, options.mocap_position_std_m,
          options.mocap_attitude_std_rad));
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
      to_sample.Reset(k->bias());
      if (d.stamp_ns > k->stamp_ns)
        to_sample.IntegrateSamples(imu, k->stamp_ns, d.stamp_ns);
      k->depth.emplace_back(
          internal::DepthFactor::Create(to_sample, d.depth_m, options.depth_std_m));
      ++stats.depth_factors;
    }
    pending_depth.erase(pending_depth.begin(), pending_depth.begin() + n);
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
      }
      if (k.initial_prior)
        factors->push_back({k.initial_prior.get(), nullptr, {k.v, k.b}});
      for (const auto& f : k.mocap)
        factors->push_back({f.get(), mocap_loss.get(), {k.q, k.p, k.v, k.b}});
      for (const auto& f : k.depth)
        factors->push_back({f.get(), nullptr, {k.q, k.p, k.v, k.b}});
    }
    if (prior) {
      Keyframe& k = *window.front();
      factors->push_back({prior.get(), nullptr, {k.q, k.p, k.v, k.b}});
    }
  }

  // Folds the oldest keyframe into the prior on the next one. False when the
  // linearisation fails (the keyframe is dropped without a prior then).
  bool MarginalizeOldest() {
    Keyframe& k0 = *window[0];
    Keyframe& k1 = *window[1];
    std::vector<internal::FactorRef> factors;
    for (const auto& f : k0.mocap)
      factors.push_back({f.get(), mocap_loss.get(), {k0.q, k0.p, k0.v, k0.b}});
    for (const auto& f : k0.depth)
      factors.push_back({f.get(), nullptr, {k0.q, k0.p, k0.v, k0.b}});
    if (k0.initial_prior)
      factors.push_back({k0.initial_prior.get(), nullptr, {k0.v, k0.b}});
    if (prior) factors.push_back({prior.get(), nullptr, {k0.q, k0.p, k0.v, k0.b}});
    if (k1.imu_from_previous) {
      factors.push_back({k1.imu_from_previous.get(),
                         nullptr,
                         {k0.q, k0.p, k0.v, k0.b, k1.q, k1.p, k1.v}});
      factors.push_back({k1.bias_from_previous.get(), nullptr, {k0.b, k1.b}});
    }
    std::vector<internal::BlockRef> blocks = k0.Blocks();
    const std::vector<internal::BlockRef> kept = k1.Blocks();
    blocks.insert(blocks.end(), kept.begin(), kept.end());
    Eigen::MatrixXd H;
    Eigen::VectorXd b;
    internal::MarginalizationPrior* next = nullptr;
    if (internal::Linearise(factors, blocks, &H, &b))
      next = internal::MarginalizeBlocks(kept, kKeyframeTangent, H, b);
    prior.reset(next);
    k1.imu_from_previous.reset();
    k1.bias_from_previous.reset();
    std::unique_ptr<Keyframe> dropped = std::move(window.front());
    window.erase(window.begin());
    dropped->Clear();
    spare.push_back(std::move(dropped));
    ++stats.marginalized;
    return next != nullptr;
  }

  // The newest keyframe's marginal covariance from the window's Hessian.
  bool NewestCovariance(const std::vector<internal::FactorRef>& factors) {
    std::vector<internal::BlockRef> blocks;
    for (auto& k : window) {
      const std::vector<internal::BlockRef> b = k->Blocks();
      blocks.insert(blocks.end(), b.begin(), b.end());
    }
    Eigen::MatrixXd H;
    Eigen::VectorXd g;
    if (!internal::Linearise(factors, blocks, &H, &g)) return false;
    const int n = static_cast<int>(H.rows());
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(H);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return false;
    Eigen::MatrixXd E = Eigen::MatrixXd::Zero(n, kKeyframeTangent);
    E.bottomRows(kKeyframeTangent).setIdentity();
    const Eigen::MatrixXd X = ldlt.solve(E);
    Matrix15d C = X.bottomRows(kKeyframeTangent);
    C = 0.5 * (C + C.transpose());
    // Ceres' quaternion tangent δ is half the rotation vector: φ = 2δ.
    Eigen::Matrix<double, 15, 1> t = Eigen::Matrix<double, 15, 1>::Ones();
    t.head<3>().setConstant(2.0);
    C = t.asDiagonal() * C * t.asDiagonal();
    if (!C.allFinite() || !(C.diagonal().array() > 0).all()) return false;
    newest_covariance = C;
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

  // ---- problem
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  std::vector<Snapshot> before(m.window.size());
  for (size_t i = 0; i < m.window.size(); ++i) {
    Keyframe& k = *m.window[i];
    problem.AddParameterBlock(k.q, 4, &m.quaternion_manifold);
    problem.AddParameterBlock(k.p, 3);
    problem.AddParameterBlock(k.v, 3);
    problem.AddParameterBlock(k.b, 6);
    std::copy(k.q, k.q + 4, before[i].q);
    std::copy(k.p, k.p + 3, before[i].p);
    std::copy(k.v, k.v + 3, before[i].v);
    std::copy(k.b, k.b + 6, before[i].b);
    summary->mocap_factors += static_cast<int>(k.mocap.size());
    summary->depth_factors += static_cast<int>(k.depth.size());
  }
  std::vector<internal::FactorRef> factors;
  m.CollectFactors(&factors);
  for (internal::FactorRef& f : factors)
    problem.AddResidualBlock(const_cast<ceres::CostFunction*>(f.cost),
                             const_cast<ceres::LossFunction*>(f.loss), f.blocks);
  summary->keyframes = static_cast<int>(m.window.size());
  summary->has_prior = m.prior != nullptr;

  // ---- solve
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  solver_options.max_num_iterations = m.options.max_iterations;
  solver_options.max_solver_time_in_seconds = m.options.max_solve_time_s;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary solver_summary;
  const auto t_solve = Clock::now();
  ceres::Solve(solver_options, &problem, &solver_summary);
  summary->solve_time_s = SecondsSince(t_solve);
  summary->iterations = static_cast<int>(solver_summary.iterations.size()) - 1;
  summary->initial_cost = solver_summary.initial_cost;
  summary->final_cost = solver_summary.final_cost;
  summary->converged = solver_summary.termination_type == ceres::CONVERGENCE;
  summary->hit_cap = solver_summary.termination_type == ceres::NO_CONVERGENCE;
  summary->message = solver_summary.message;
  if (solver_summary.termination_type == ceres::FAILURE ||
      solver_summary.termination_type == ceres::USER_FAILURE) {
    for (size_t i = 0; i < m.window.size(); ++i) {
      Keyframe& k = *m.window[i];
      std::copy(before[i].q, before[i].q + 4, k.q);
      std::copy(before[i].p, before[i].p + 3, k.p);
      std::copy(before[i].v, before[i].v + 3, k.v);
      std::copy(before[i].b, before[i].b + 6, k.b);
    }
    summary->total_time_s = SecondsSince(t_total);
    return false;
  }

  // ---- the newest keyframe's covariance
  if (m.options.compute_covariance) {
    const auto t_cov = Clock::now();
    summary->covariance_ok = m.NewestCovariance(factors);
    summary->covariance_time_s = SecondsSince(t_cov);
  }
  m.newest_covariance_ok = summary->covariance_ok;

  // ---- marginalization
  const auto t_marg = Clock::now();
  while (static_cast<int>(m.window.size()) > m.options.window_keyframes) {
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

const WindowEstimator::Statistics& WindowEstimator::statistics() const {
  return impl_->stats;
}

const WindowEstimator::Options& WindowEstimator::options() const {
  return impl_->options;
}

}  // namespace feeler::estimation

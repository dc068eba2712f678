// IMU preintegration between two keyframes on the manifold (Forster, Carlone,
// Dellaert, Scaramuzza, "On-Manifold Preintegration for Real-Time
// Visual-Inertial Odometry", IEEE T-RO 2017, §V–VI).
//
// Frames (SYSTEM.md §2): W world, z up; B body (FLU), where the IMU is. The
// IMU measures, in B, the angular rate ω̃ = ω_B + b_g + η_g and the specific
// force f̃ = R_WBᵀ (a_WB − g_W) + b_a + η_a, with g_W = (0, 0, −9.81) m/s²
// (so f̃ = (0, 0, +9.81) at rest, LOG_FORMAT.md).
//
// Between keyframes i and j the measurements, less the linearisation bias
// b̄, are integrated into (eq. 33, k = i … j−1, step δt_k):
//
//   ΔR_{k+1} = ΔR_k Exp((ω̃_k − b̄_g) δt_k)
//   Δv_{k+1} = Δv_k + R_m (f̃_k − b̄_a) δt_k
//   Δp_{k+1} = Δp_k + Δv_k δt_k + ½ R_m (f̃_k − b̄_a) δt_k²
//
// with the attitude at the middle of the step, R_m = ΔR_k Exp(½ (ω̃_k − b̄_g)
// δt_k), instead of the paper's ΔR_k (second-order accurate: the Euler step
// errs by ~½ |f| |ω| δt² per step, 1e-3 m/s over 0.05 s at 0.4 rad/s). The
// covariance and bias Jacobians below are derived for this step.
//
// which relate the keyframe states independently of them (eq. 35):
//
//   R_j = R_i ΔR,  v_j = v_i + g Δt + R_i Δv,  p_j = p_i + v_i Δt + ½ g Δt² + R_i Δp.
//
// The error state (δφ, δv, δp) of the preintegrated measurements about the
// noise-free ones, ΔR̃ = ΔR Exp(δφ), Δṽ = Δv + δv, Δp̃ = Δp + δp (eq. 38, with
// δφ on the right), is propagated with the discrete
// noise of each step (eq. 63): Σ_{k+1} = A Σ_k Aᵀ + B Σ_η Bᵀ, where the
// discrete noise covariance of a step is the continuous density squared over
// δt (eq. 47 and its footnote). The Jacobians of (ΔR, Δv, Δp) with respect to
// the biases are propagated alongside (Appendix B) and give the first-order
// correction for a bias b = b̄ + δb (eq. 44):
//
//   ΔR(b) = ΔR Exp(∂ΔR/∂b_g δb_g)
//   Δv(b) = Δv + ∂Δv/∂b_g δb_g + ∂Δv/∂b_a δb_a    (likewise Δp)
//
// Noise: the config gives a standard deviation per sample at the IMU rate
// (config::ImuConfig::gyro_noise_std_rad_s is the std of one sample); the
// density is that std times √(1/rate) (ImuNoise::FromConfig). The bias random
// walks are densities already (rad/s/√s, m/s²/√s).
//
// Not thread-safe; Integrate does not allocate.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"

namespace feeler::estimation {

/// Magnitude of gravity (m/s²), as the simulator and LOG_FORMAT.md use.
inline constexpr double kGravity_m_s2 = 9.81;
/// Gravity in W (z up), g_W = (0, 0, −9.81) m/s².
inline Eigen::Vector3d GravityInW() { return Eigen::Vector3d(0.0, 0.0, -kGravity_m_s2); }

/// Continuous-time noise densities of the IMU.
struct ImuNoise {
  double gyro_density_rad_s_sqrt_s = 2e-4;  ///< White rate noise (rad/s·√s).
  double accel_density_m_s2_sqrt_s = 2e-3;  ///< White specific-force noise (m/s²·√s).
  double gyro_bias_walk_rad_s2_sqrt_s = 1e-5;  ///< Gyro bias random walk (rad/s/√s).
  double accel_bias_walk_m_s3_sqrt_s = 1e-4;   ///< Accel bias random walk (m/s²/√s).

  /// From the config's per-sample standard deviations at `rate_hz`:
  /// density = std / √rate_hz; the bias walks are copied.
  static ImuNoise FromConfig(const config::ImuConfig& imu);
  /// False with `*error` naming the first negative or non-finite field.
  bool IsValid(std::string* error) const;
};

/// Gyro and accelerometer biases, in B.
struct ImuBias {
  Eigen::Vector3d gyro_rad_s = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_m_s2 = Eigen::Vector3d::Zero();
};

/// One IMU sample (LOG_FORMAT.md, imu.csv), stamped at its sampling instant.
struct ImuSample {
  int64_t stamp_ns = 0;
  Eigen::Vector3d w_B_rad_s = Eigen::Vector3d::Zero();  ///< Angular rate, B.
  Eigen::Vector3d f_B_m_s2 = Eigen::Vector3d::Zero();   ///< Specific force, B.
};

class ImuPreintegration {
 public:
  using Matrix9d = Eigen::Matrix<double, 9, 9>;

  /// An empty preintegration (Δt = 0, identity) linearised at `bias`.
  explicit ImuPreintegration(const ImuNoise& noise = ImuNoise(),
                             const ImuBias& bias = ImuBias());

  /// Back to empty, linearised at `bias`.
  void Reset(const ImuBias& bias);
  /// Likewise; without the covariance when `with_covariance` is false (the
  /// measurements and the bias Jacobians only, ~40 % of a step's cost: for
  /// the propagation of a keyframe to a sample instant, whose noise the
  /// factors neglect). covariance() is then zero until the next Reset.
  void Reset(const ImuBias& bias, bool with_covariance);

  /// Integrates one step: the rate `w_B_rad_s` and specific force `f_B_m_s2`
  /// (raw measurements, bias included) held over `dt_s`. Aborts on dt_s ≤ 0
  /// or a non-finite input (a programmer error: the caller checks samples).
  void Integrate(const Eigen::Vector3d& w_B_rad_s, const Eigen::Vector3d& f_B_m_s2,
                 double dt_s);

  /// Integrates the measurements of `samples` (sorted by stamp) over
  /// [t0_ns, t1_ns], t1_ns ≥ t0_ns: between consecutive sample instants and
  /// the interval's ends, each sub-interval uses the measurements linearly
  /// interpolated at its midpoint (second-order accurate for smooth motion);
  /// before the first and after the last sample they are held. Aborts on an
  /// empty `samples` or t1_ns < t0_ns.
  void IntegrateSamples(const std::vector<ImuSample>& samples, int64_t t0_ns,
                        int64_t t1_ns);

  double dt_s() const { return dt_s_; }
  int num_steps() const { return num_steps_; }
  const ImuBias& linearisation_bias() const { return bias_; }
  const ImuNoise& noise() const { return noise_; }

  const Eigen::Matrix3d& delta_R() const { return delta_R_; }
  const Eigen::Vector3d& delta_v() const { return delta_v_; }
  const Eigen::Vector3d& delta_p() const { return delta_p_; }
  /// Covariance of (δφ, δv, δp) (rad², (m/s)², m²; blocks in that order);
  /// zero when the last Reset left it out.
  const Matrix9d& covariance() const { return covariance_; }
  bool with_covariance() const { return with_covariance_; }

  /// Jacobians of the preintegrated measurements with respect to the biases,
  /// at the linearisation bias (∂ΔR/∂b_g is of Log(ΔR̄ᵀ ΔR(b))).
  const Eigen::Matrix3d& dR_dbg() const { return dR_dbg_; }
  const Eigen::Matrix3d& dv_dbg() const { return dv_dbg_; }
  const Eigen::Matrix3d& dv_dba() const { return dv_dba_; }
  const Eigen::Matrix3d& dp_dbg() const { return dp_dbg_; }
  const Eigen::Matrix3d& dp_dba() const { return dp_dba_; }

  /// The preintegrated measurements corrected to first order for `bias`.
  Eigen::Matrix3d CorrectedDeltaR(const ImuBias& bias) const;
  Eigen::Vector3d CorrectedDeltaV(const ImuBias& bias) const;
  Eigen::Vector3d CorrectedDeltaP(const ImuBias& bias) const;

  /// The state at the end of the interval from the state at its start (eq.
  /// 35 with the corrected measurements for `bias`).
  void Predict(const Eigen::Matrix3d& R_WBi, const Eigen::Vector3d& p_WBi,
               const Eigen::Vector3d& v_WBi, const ImuBias& bias, Eigen::Matrix3d* R_WBj,
               Eigen::Vector3d* p_WBj, Eigen::Vector3d* v_WBj) const;

 private:
  void PropagateCovariance(const Eigen::Matrix3d& dR, const Eigen::Matrix3d& Jr,
                           const Eigen::Matrix3d& R_m, const Eigen::Matrix3d& Df_dphi,
                           const Eigen::Matrix3d& Df_dw, double dt_s);

  ImuNoise noise_;
  ImuBias bias_;
  bool with_covariance_ = true;
  double dt_s_ = 0.0;
  int num_steps_ = 0;
  Eigen::Matrix3d delta_R_;
  Eigen::Vector3d delta_v_, delta_p_;
  Matrix9d covariance_;
  Eigen::Matrix3d dR_dbg_, dv_dbg_, dv_dba_, dp_dbg_, dp_dba_;
};

}  // namespace feeler::estimation

#include "feeler/estimation/imu_preintegration.h"

#include <algorithm>
#include <cmath>

#include "estimation/check.h"
#include "feeler/common/so3.h"

namespace feeler::estimation {

ImuNoise ImuNoise::FromConfig(const config::ImuConfig& imu) {
  ImuNoise n;
  const double sqrt_period_s = std::sqrt(1.0 / imu.rate_hz);
  n.gyro_density_rad_s_sqrt_s = imu.gyro_noise_std_rad_s * sqrt_period_s;
  n.accel_density_m_s2_sqrt_s = imu.accel_noise_std_m_s2 * sqrt_period_s;
  n.gyro_bias_walk_rad_s2_sqrt_s = imu.gyro_bias_walk_rad_s2;
  n.accel_bias_walk_m_s3_sqrt_s = imu.accel_bias_walk_m_s3;
  return n;
}

bool ImuNoise::IsValid(std::string* error) const {
  const struct {
    const char* name;
    double value;
  } fields[] = {{"gyro_density_rad_s_sqrt_s", gyro_density_rad_s_sqrt_s},
                {"accel_density_m_s2_sqrt_s", accel_density_m_s2_sqrt_s},
                {"gyro_bias_walk_rad_s2_sqrt_s", gyro_bias_walk_rad_s2_sqrt_s},
                {"accel_bias_walk_m_s3_sqrt_s", accel_bias_walk_m_s3_sqrt_s}};
  for (const auto& f : fields) {
    if (!(std::isfinite(f.value) && f.value >= 0.0)) {
      if (error) *error = std::string(f.name) + ": must be finite and >= 0";
      return false;
    }
  }
  return true;
}

ImuPreintegration::ImuPreintegration(const ImuNoise& noise, const ImuBias& bias)
    : noise_(noise) {
  std::string error;
  FEELER_ESTIMATION_CHECK(noise.IsValid(&error), error.c_str());
  Reset(bias);
}

void ImuPreintegration::Reset(const ImuBias& bias) { Reset(bias, true); }

void ImuPreintegration::Reset(const ImuBias& bias, bool with_covariance) {
  bias_ = bias;
  with_covariance_ = with_covariance;
  dt_s_ = 0.0;
  num_steps_ = 0;
  delta_R_.setIdentity();
  delta_v_.setZero();
  delta_p_.setZero();
  covariance_.setZero();
  dR_dbg_.setZero();
  dv_dbg_.setZero();
  dv_dba_.setZero();
  dp_dbg_.setZero();
  dp_dba_.setZero();
}

void ImuPreintegration::PropagateCovariance(const Eigen::Matrix3d& dR,
                                            const Eigen::Matrix3d& Jr,
                                            const Eigen::Matrix3d& R_m,
                                            const Eigen::Matrix3d& Df_dphi,
                                            const Eigen::Matrix3d& Df_dw, double dt_s) {
  const double dt2 = dt_s * dt_s;
  Matrix9d A = Matrix9d::Identity();
  A.block<3, 3>(0, 0) = dR.transpose();
  A.block<3, 3>(3, 0) = Df_dphi * dt_s;
  A.block<3, 3>(6, 0) = 0.5 * Df_dphi * dt2;
  A.block<3, 3>(6, 3) = Eigen::Matrix3d::Identity() * dt_s;
  Eigen::Matrix<double, 9, 3> Bg, Ba;
  Bg.block<3, 3>(0, 0) = Jr * dt_s;
  Bg.block<3, 3>(3, 0) = Df_dw * dt_s;
  Bg.block<3, 3>(6, 0) = 0.5 * Df_dw * dt2;
  Ba.block<3, 3>(0, 0).setZero();
  Ba.block<3, 3>(3, 0) = R_m * dt_s;
  Ba.block<3, 3>(6, 0) = 0.5 * R_m * dt2;
  const double var_g =
      noise_.gyro_density_rad_s_sqrt_s * noise_.gyro_density_rad_s_sqrt_s / dt_s;
  const double var_a =
      noise_.accel_density_m_s2_sqrt_s * noise_.accel_density_m_s2_sqrt_s / dt_s;
  covariance_ = A * covariance_ * A.transpose() + var_g * Bg * Bg.transpose() +
                var_a * Ba * Ba.transpose();
}

void ImuPreintegration::Integrate(const Eigen::Vector3d& w_B_rad_s,
                                  const Eigen::Vector3d& f_B_m_s2, double dt_s) {
  FEELER_ESTIMATION_CHECK(dt_s > 0.0 && std::isfinite(dt_s), "step must be > 0");
  FEELER_ESTIMATION_CHECK(w_B_rad_s.allFinite() && f_B_m_s2.allFinite(),
                          "non-finite IMU measurement");
  const Eigen::Vector3d w = w_B_rad_s - bias_.gyro_rad_s;
  const Eigen::Vector3d f = f_B_m_s2 - bias_.accel_m_s2;
  const double dt2 = dt_s * dt_s;
  const Eigen::Vector3d phi = w * dt_s;
  const Eigen::Matrix3d dR = common::so3::ExpMatrix<double>(phi);  // ΔR_{k,k+1}
  const Eigen::Matrix3d Jr = common::so3::RightJacobian<double>(phi);
  // The force is rotated by the attitude at the middle of the step,
  // R_m = ΔR_k Exp(φ/2), which makes the step second-order accurate (with
  // ΔR_k, Forster's Euler step, it errs by ~½ |f| |ω| δt² per step).
  const Eigen::Matrix3d E = common::so3::ExpMatrix<double>(0.5 * phi);
  const Eigen::Matrix3d Jr_half = common::so3::RightJacobian<double>(0.5 * phi);
  const Eigen::Matrix3d R_m = delta_R_ * E;
  const Eigen::Matrix3d R_m_fx = R_m * common::so3::Skew<double>(f);
  // ∂(R_m f)/∂δφ_k (ΔR_k → ΔR_k Exp(δφ_k)) and ∂(R_m f)/∂ω̃ (through φ/2).
  const Eigen::Matrix3d Df_dphi = -R_m_fx * E.transpose();
  const Eigen::Matrix3d Df_dw = -R_m_fx * Jr_half * (0.5 * dt_s);

  // Covariance (Forster eq. 63 with the midpoint attitude): A Σ Aᵀ +
  // B_g Σ_g B_gᵀ + B_a Σ_a B_aᵀ, the discrete noise covariance density² / δt.
  if (with_covariance_) PropagateCovariance(dR, Jr, R_m, Df_dphi, Df_dw, dt_s);

  // Bias Jacobians (Forster Appendix B, midpoint attitude), p before v before
  // R: each uses the values at step k. A gyro bias δb_g moves δφ_k by
  // ∂ΔR/∂b_g δb_g and ω̃ by −δb_g.
  const Eigen::Matrix3d dfdbg = Df_dphi * dR_dbg_ - Df_dw;
  dp_dba_ += dv_dba_ * dt_s - 0.5 * R_m * dt2;
  dp_dbg_ += dv_dbg_ * dt_s + 0.5 * dfdbg * dt2;
  dv_dba_ -= R_m * dt_s;
  dv_dbg_ += dfdbg * dt_s;
  dR_dbg_ = dR.transpose() * dR_dbg_ - Jr * dt_s;

  // The measurements (eq. 33, midpoint attitude).
  const Eigen::Vector3d a = R_m * f;
  delta_p_ += delta_v_ * dt_s + 0.5 * a * dt2;
  delta_v_ += a * dt_s;
  delta_R_ = delta_R_ * dR;
  // Keep ΔR orthonormal over long intervals.
  if ((++num_steps_ & 63) == 0) {
    const Eigen::Quaterniond q(delta_R_);
    delta_R_ = q.normalized().toRotationMatrix();
  }
  dt_s_ += dt_s;
}

void ImuPreintegration::IntegrateSamples(const std::vector<ImuSample>& samples,
                                         int64_t t0_ns, int64_t t1_ns) {
  FEELER_ESTIMATION_CHECK(!samples.empty(), "no IMU samples");
  FEELER_ESTIMATION_CHECK(t1_ns >= t0_ns, "interval ends before it starts");
  // Measurement at stamp t: linear interpolation between the samples around
  // it, held outside them. `k` is the index of the last sample at or before t.
  auto measurement_at = [&](double t_ns, size_t k, Eigen::Vector3d* w,
                            Eigen::Vector3d* f) {
    if (t_ns <= static_cast<double>(samples.front().stamp_ns)) {
      *w = samples.front().w_B_rad_s;
      *f = samples.front().f_B_m_s2;
      return;
    }
    if (k + 1 >= samples.size()) {
      *w = samples.back().w_B_rad_s;
      *f = samples.back().f_B_m_s2;
      return;
    }
    const ImuSample& a = samples[k];
    const ImuSample& b = samples[k + 1];
    const double s = (t_ns - static_cast<double>(a.stamp_ns)) /
                     static_cast<double>(b.stamp_ns - a.stamp_ns);
    *w = a.w_B_rad_s + s * (b.w_B_rad_s - a.w_B_rad_s);
    *f = a.f_B_m_s2 + s * (b.f_B_m_s2 - a.f_B_m_s2);
  };
  // First sample at or before t0 (or the first one).
  auto it =
      std::upper_bound(samples.begin(), samples.end(), t0_ns,
                       [](int64_t t, const ImuSample& s) { return t < s.stamp_ns; });
  size_t k = it == samples.begin() ? 0 : static_cast<size_t>(it - samples.begin()) - 1;
  int64_t t = t0_ns;
  Eigen::Vector3d w, f;
  while (t < t1_ns) {
    // The next sub-interval ends at the next sample instant after t, or t1.
    int64_t next = t1_ns;
    size_t k_seg = k;
    if (samples[k].stamp_ns > t) {
      next = std::min(next, samples[k].stamp_ns);  // before the first sample
    } else if (k + 1 < samples.size()) {
      next = std::min(next, samples[k + 1].stamp_ns);
    }
    if (next == t) {  // samples with equal stamps: move on to the later one
      ++k;
      continue;
    }
    const double mid = 0.5 * (static_cast<double>(t) + static_cast<double>(next));
    measurement_at(mid, k_seg, &w, &f);
    Integrate(w, f, static_cast<double>(next - t) * 1e-9);
    t = next;
    if (k + 1 < samples.size() && samples[k + 1].stamp_ns <= t) ++k;
  }
}

Eigen::Matrix3d ImuPreintegration::CorrectedDeltaR(const ImuBias& bias) const {
  return delta_R_ *
         common::so3::ExpMatrix<double>(dR_dbg_ * (bias.gyro_rad_s - bias_.gyro_rad_s));
}

Eigen::Vector3d ImuPreintegration::CorrectedDeltaV(const ImuBias& bias) const {
  return delta_v_ + dv_dbg_ * (bias.gyro_rad_s - bias_.gyro_rad_s) +
         dv_dba_ * (bias.accel_m_s2 - bias_.accel_m_s2);
}

Eigen::Vector3d ImuPreintegration::CorrectedDeltaP(const ImuBias& bias) const {
  return delta_p_ + dp_dbg_ * (bias.gyro_rad_s - bias_.gyro_rad_s) +
         dp_dba_ * (bias.accel_m_s2 - bias_.accel_m_s2);
}

void ImuPreintegration::Predict(const Eigen::Matrix3d& R_WBi,
                                const Eigen::Vector3d& p_WBi,
                                const Eigen::Vector3d& v_WBi, const ImuBias& bias,
                                Eigen::Matrix3d* R_WBj, Eigen::Vector3d* p_WBj,
                                Eigen::Vector3d* v_WBj) const {
  const Eigen::Vector3d g = GravityInW();
  const double T = dt_s_;
  *R_WBj = R_WBi * CorrectedDeltaR(bias);
  *v_WBj = v_WBi + g * T + R_WBi * CorrectedDeltaV(bias);
  *p_WBj = p_WBi + v_WBi * T + 0.5 * g * T * T + R_WBi * CorrectedDeltaP(bias);
}

}  // namespace feeler::estimation

#include "feeler/estimation/measurement_noise.h"

#include <cmath>

namespace feeler::estimation {

MeasurementNoise MeasurementNoise::FromConfig(const config::SystemConfig& system) {
  MeasurementNoise n;
  const config::SensorsConfig& s = system.sensors;
  n.imu_noise = ImuNoise::FromConfig(s.imu);
  n.mocap_latency_s = s.mocap.latency_s;
  n.p_BM_m = s.mocap.p_BM_m;
  n.mocap_position_std_m = s.mocap.noise_std_m;
  n.mocap_attitude_std_rad = s.mocap.noise_std_rad;
  n.depth_std_m = std::sqrt(s.depth.variance_m2);
  return n;
}

bool MeasurementNoise::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = what;
    return false;
  };
  std::string noise_error;
  if (!imu_noise.IsValid(&noise_error)) return fail("imu_noise." + noise_error);
  if (!(imu_noise.gyro_density_rad_s_sqrt_s > 0 &&
        imu_noise.accel_density_m_s2_sqrt_s > 0 &&
        imu_noise.gyro_bias_walk_rad_s2_sqrt_s > 0 &&
        imu_noise.accel_bias_walk_m_s3_sqrt_s > 0))
    return fail("imu_noise: every density must be > 0");
  if (!(std::isfinite(mocap_latency_s) && std::abs(mocap_latency_s) < 1.0))
    return fail("mocap_latency_s: must be finite, |latency| < 1 s");
  if (!p_BM_m.allFinite()) return fail("p_BM_m: must be finite");
  if (!(mocap_position_std_m > 0 && std::isfinite(mocap_position_std_m)))
    return fail("mocap_position_std_m: must be > 0");
  if (!(mocap_attitude_std_rad > 0 && std::isfinite(mocap_attitude_std_rad)))
    return fail("mocap_attitude_std_rad: must be > 0");
  if (!(mocap_huber_scale >= 0 && std::isfinite(mocap_huber_scale)))
    return fail("mocap_huber_scale: must be >= 0");
  if (!std::isfinite(depth_std_m)) return fail("depth_std_m: must be finite");
  return true;
}

}  // namespace feeler::estimation

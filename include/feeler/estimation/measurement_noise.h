// The sensors' noise and geometry that every estimator of this module shares
// (the batch smoother and the sliding window): IMU noise densities, the
// motion capture's latency, lever arm and noise, its robust loss, and the
// depth sensor's noise. Their Options derive from it.
#pragma once

#include <Eigen/Core>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/estimation/imu_preintegration.h"

namespace feeler::estimation {

struct MeasurementNoise {
  ImuNoise imu_noise;
  /// Motion-capture stamp = true instant + latency (s).
  double mocap_latency_s = 0.0065;
  /// Lever arm p_BM: position of the tracked body M in B (m); R_BM = I.
  Eigen::Vector3d p_BM_m = Eigen::Vector3d::Zero();
  double mocap_position_std_m = 0.001;    ///< Per axis.
  double mocap_attitude_std_rad = 0.002;  ///< Per axis, in B.
  /// Huber scale on the mocap factor, in standard deviations of ‖r‖; 0 for
  /// no robust loss.
  double mocap_huber_scale = 4.0;
  /// Depth standard deviation (m); ≤ 0 leaves depth out.
  double depth_std_m = 0.003873;

  /// The values of the system config's sensors.imu, .mocap and .depth
  /// (mocap_huber_scale at its default).
  static MeasurementNoise FromConfig(const config::SystemConfig& system);
  /// False with `*error` naming the first field out of range.
  bool IsValid(std::string* error) const;
};

}  // namespace feeler::estimation

// Plain types shared by the estimation module: measurements other than the IMU
// (estimation/imu_preintegration.h has ImuSample) and the state of a keyframe.
// Frames (SYSTEM.md §2): W world (z up), B body, M the rigid body the motion
// capture tracks (X_BM: translation p_BM, no rotation).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

#include "feeler/estimation/imu_preintegration.h"

namespace feeler::estimation {

/// One motion-capture sample (LOG_FORMAT.md, mocap.csv): the pose of M in W,
/// stamped at the receive time (true sampling instant + latency).
struct MocapSample {
  int64_t stamp_ns = 0;
  Eigen::Vector3d p_WM = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q_WM = Eigen::Quaterniond::Identity();  ///< Unit.
};

/// One pressure-depth sample (depth.csv), depth of B's origin, positive down.
struct DepthSample {
  int64_t stamp_ns = 0;
  double depth_m = 0.0;
};

/// The state of a body keyframe.
struct KeyframeState {
  int64_t stamp_ns = 0;
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();  ///< R_WB, unit.
  Eigen::Vector3d p_WB = Eigen::Vector3d::Zero();            ///< m.
  Eigen::Vector3d v_WB = Eigen::Vector3d::Zero();            ///< m/s, in W.
  ImuBias bias;
};

}  // namespace feeler::estimation

// What contact localisation hands to mapping and to the outputs: contact
// points in W with their covariance, and the rod's swept geometry at every
// haptic sample (the free-space evidence for the OctoMap).
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace feeler::contact {

/// Bit flags of a contact point (`flags` column of contacts.csv).
enum ContactFlag : uint32_t {
  kShaftContact = 1u << 0,     ///< Contact along the rod (a < L), not at the tip.
  kNormalFromRod = 1u << 1,    ///< No wall normal from recent contacts yet; the rod's
                               ///< direction stood in for it (larger covariance).
  kPoseInterpolated = 1u << 2  ///< Pose interpolated across a motion-capture gap.
};

/// One haptic sample measured in contact, localised.
struct ContactPoint {
  int64_t stamp_ns = 0;  ///< The haptic frame's stamp.
  Eigen::Vector3d p_WC =
      Eigen::Vector3d::Zero();  ///< Contact point C on the wall, W (m).
  Eigen::Matrix3d cov_W = Eigen::Matrix3d::Zero();  ///< Its covariance (m²).
  /// Estimated wall normal at the contact, pointing out of the wall (unit), or
  /// zero when unknown.
  Eigen::Vector3d normal_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d p_WT = Eigen::Vector3d::Zero();  ///< Tip-sphere centre, W (m).
  double psi = 0.0;                                ///< Deflection (rad).
  /// Deflection out of the sweep plane (rad, tip up positive; 0: planar).
  double chi = 0.0;
  double contact_distance_m = 0.0;  ///< a along the rod (L at the tip).
  int tap = -1;                     ///< Tap index in the log, from 0.
  uint32_t flags = 0;               ///< ContactFlag bits.
};

/// The rod's geometry at one haptic sample, in contact or not: the water it
/// passed through is free.
struct RodSample {
  int64_t stamp_ns = 0;
  Eigen::Vector3d p_WA = Eigen::Vector3d::Zero();  ///< Rod base (motor axis), W.
  Eigen::Vector3d p_WT = Eigen::Vector3d::Zero();  ///< Tip-sphere centre, W.
  /// A point on the rod between base and tip where it bends most away from
  /// the chord (the rod is curved when loaded); equal to the chord midpoint
  /// when free.
  Eigen::Vector3d p_W_mid = Eigen::Vector3d::Zero();
  double tip_radius_m = 0.0;  ///< The tip sphere's radius.
  bool in_contact = false;
  bool pose_valid = true;  ///< False when no pose could be had (long mocap gap).
};

}  // namespace feeler::contact

// Mocap-free operation (reconstruct --poses free): the walls that anchor the
// window, made from the contacts of the start phase, when the motion capture
// still gives the pose.
//
// Why the walls are fixed: with a free plane landmark, turning the plane and
// the poses together about z costs nothing but the window prior's
// linearisation. Contacts localised in the body frame and placed on free
// planes let the yaw drift by degrees within a minute (pool_wall_long); a
// wall fixed at its start-phase fit cannot turn, so the yaw relative to it
// (what the contacts measure) is the yaw in W.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/estimation_types.h"
#include "feeler/estimation/wall_patches.h"

namespace feeler::estimation {

/// A wall fitted to the start phase's contacts.
struct StartWall {
  Eigen::Vector3d n_W = Eigen::Vector3d::UnitX();  ///< Unit, out of the wall.
  double d_m = 0.0;                                ///< n·x = d (m).
  int contacts = 0;
  /// The fit's σ from its residuals: the offset at the contacts' centroid
  /// (m) and the normal's turn about W's z (rad).
  double offset_std_m = 0.0;
  double yaw_std_rad = 0.0;
};

/// The walls touched by `contacts_B` (localised in B: p_WC, normal_W in the
/// body frame at t_ns) that fall within the motion capture `mocap` (sorted by
/// stamp; its true instants are stamp − latency_s, its marker at p_BM_m in
/// B): each contact is placed in W with the motion capture's pose at its
/// instant (interpolated) and associated by `patches` (patch_radius_m large:
/// one plane per wall). The walls are taken as vertical: with the rod sweeping
/// in the horizontal plane and the ROV level, a start phase at one depth does
/// not observe a wall's tilt (pool_wall_long: ±0.06 rad, which put the wall
/// 25 mm off at the other depth). Each wall is a line fitted to its points'
/// horizontal coordinates, by least squares on those within 4 robust σ of the
/// previous fit until their number settles (a tap localised centimetres off
/// is dropped); patches of one wall (normals within 0.1 rad,
/// offsets within 3 cm) are fitted together. A wall with fewer than
/// min_contacts is left out, and so are floors and ceilings. Contacts outside
/// the motion capture's span are skipped.
std::vector<StartWall> WallsFromStart(const std::vector<ContactMeasurement>& contacts_B,
                                      const std::vector<MocapSample>& mocap,
                                      double latency_s, const Eigen::Vector3d& p_BM_m,
                                      const WallPatchMap::Options& patches,
                                      int min_contacts);

}  // namespace feeler::estimation

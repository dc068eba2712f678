#include "feeler/estimation/mocap_free.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "estimation/check.h"

namespace feeler::estimation {
namespace {
// Two start-phase planes of one wall: normals within 0.1 rad, offsets within
// 3 cm (the tilt of ±0.06 rad that one depth leaves free moves a plane by
// ±1.5 cm at 0.25 m from its centroid).
constexpr double kMergeAngleRad = 0.1;
constexpr double kMergeOffsetM = 0.03;
}  // namespace

namespace {

// The vertical plane n·x = d (n horizontal, unit) through the points `p`
// (W) by least squares on the horizontal distance: n the smallest
// eigenvector of their horizontal scatter, oriented along `n_hint`; σ from
// the residuals' scatter s: s/√N for the offset at the centroid and
// s/√Σu² for the turn about z (u the points' along-wall coordinates).
bool FitVerticalWallOnce(const std::vector<Eigen::Vector3d>& p,
                         const Eigen::Vector2d& n_hint, StartWall* w) {
  const int n_points = static_cast<int>(p.size());
  if (n_points < 3) return false;
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (const Eigen::Vector3d& x : p) c += x.head<2>();
  c /= n_points;
  Eigen::Matrix2d S = Eigen::Matrix2d::Zero();
  for (const Eigen::Vector3d& x : p)
    S += (x.head<2>() - c) * (x.head<2>() - c).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(S);
  Eigen::Vector2d n = eig.eigenvectors().col(0).normalized();
  if (n.dot(n_hint) < 0) n = -n;
  const Eigen::Vector2d t(-n.y(), n.x());
  double r2 = 0.0, u2 = 0.0;
  for (const Eigen::Vector3d& x : p) {
    const double r = n.dot(x.head<2>() - c), u = t.dot(x.head<2>() - c);
    r2 += r * r;
    u2 += u * u;
  }
  const double s2 = r2 / std::max(1, n_points - 2);
  w->n_W = Eigen::Vector3d(n.x(), n.y(), 0.0);
  w->d_m = n.dot(c);
  w->contacts = n_points;
  w->offset_std_m = std::sqrt(s2 / n_points);
  w->yaw_std_rad = u2 > 0 ? std::sqrt(s2 / u2) : M_PI;
  return true;
}

// FitVerticalWallOnce on the points within kOutlierSigmas robust σ (1.4826 ×
// the residuals' median absolute deviation, at least kMinScaleM) of the
// previous fit, until their number settles. The start's contacts have heavy
// tails: a tap localised on the shaft or slid along the wall comes out
// centimetres off (corner_dwell seed 3: four frames of one tap on the second
// wall at the far turnaround, 13-46 mm inside it), and the least-squares line
// through them was 7.9 mm off and turned by 12 mrad.
bool FitVerticalWall(const std::vector<Eigen::Vector3d>& p, const Eigen::Vector3d& n_hint,
                     StartWall* w) {
  constexpr double kOutlierSigmas = 4.0;
  constexpr double kMinScaleM = 2e-4;
  constexpr int kMaxRounds = 10;
  std::vector<Eigen::Vector3d> kept = p;
  Eigen::Vector2d hint = n_hint.head<2>();
  for (int round = 0; round < kMaxRounds; ++round) {
    // A later round with fewer than 3 points left keeps the last fit (*w is
    // written only on success).
    if (!FitVerticalWallOnce(kept, hint, w)) return round > 0;
    hint = w->n_W.head<2>();
    std::vector<double> r(p.size());
    for (size_t i = 0; i < p.size(); ++i) r[i] = w->n_W.dot(p[i]) - w->d_m;
    std::vector<double> a(r.size());
    for (size_t i = 0; i < r.size(); ++i) a[i] = std::abs(r[i]);
    std::nth_element(a.begin(), a.begin() + a.size() / 2, a.end());
    const double scale = std::max(kMinScaleM, 1.4826 * a[a.size() / 2]);
    std::vector<Eigen::Vector3d> next;
    for (size_t i = 0; i < p.size(); ++i)
      if (std::abs(r[i]) <= kOutlierSigmas * scale) next.push_back(p[i]);
    if (next.size() == kept.size()) break;  // settled (or kMaxRounds)
    kept = std::move(next);
  }
  return true;
}

}  // namespace

std::vector<StartWall> WallsFromStart(const std::vector<ContactMeasurement>& contacts_B,
                                      const std::vector<MocapSample>& mocap,
                                      double latency_s, const Eigen::Vector3d& p_BM_m,
                                      const WallPatchMap::Options& patches,
                                      int min_contacts) {
  std::vector<StartWall> out;
  if (mocap.size() < 2) return out;
  const int64_t latency_ns = std::llround(latency_s * 1e9);
  WallPatchMap map(patches);
  std::vector<Eigen::Vector3d> points;
  for (const ContactMeasurement& c : contacts_B) {
    const int64_t t = c.t_ns + latency_ns;  // on the motion capture's stamps
    auto it =
        std::lower_bound(mocap.begin(), mocap.end(), t,
                         [](const MocapSample& m, int64_t s) { return m.stamp_ns < s; });
    if (it == mocap.begin() || it == mocap.end()) continue;
    const MocapSample& b = *it;
    const MocapSample& a = *(it - 1);
    const double s = static_cast<double>(t - a.stamp_ns) /
                     static_cast<double>(std::max<int64_t>(1, b.stamp_ns - a.stamp_ns));
    const Eigen::Quaterniond q_WB = a.q_WM.slerp(s, b.q_WM).normalized();  // R_BM = I
    const Eigen::Vector3d p_WM = (1.0 - s) * a.p_WM + s * b.p_WM;
    const Eigen::Matrix3d R_WB = q_WB.toRotationMatrix();
    const Eigen::Vector3d p_WB = p_WM - R_WB * p_BM_m;
    points.push_back(p_WB + R_WB * c.p_WC);
    map.Add(points.back(), R_WB * c.cov_W * R_WB.transpose(), R_WB * c.normal_W);
  }
  map.MergeConsistent();
  // The points of each patch that is a wall (not a floor or a ceiling), the
  // patches of one wall together: the start phase at one depth leaves a
  // patch's tilt free (pool_wall_long: ±0.06 rad), which splits one wall
  // into several patches.
  struct Group {
    std::vector<Eigen::Vector3d> points;
    Eigen::Vector3d n_hint;
    StartWall wall;
  };
  std::vector<Group> groups;
  for (size_t j = 0; j < map.patches().size(); ++j) {
    Group g;
    g.n_hint = map.patches()[j].n_W;
    if (std::hypot(g.n_hint.x(), g.n_hint.y()) < 0.5) continue;
    for (size_t i = 0; i < points.size(); ++i)
      if (map.assignment()[i] == static_cast<int>(j)) g.points.push_back(points[i]);
    if (!FitVerticalWall(g.points, g.n_hint, &g.wall)) continue;
    bool merged = false;
    for (Group& o : groups) {
      if (o.wall.n_W.dot(g.wall.n_W) < std::cos(kMergeAngleRad) ||
          std::abs(o.wall.d_m - g.wall.d_m) > kMergeOffsetM)
        continue;
      o.points.insert(o.points.end(), g.points.begin(), g.points.end());
      merged = FitVerticalWall(o.points, o.n_hint, &o.wall);
      break;
    }
    if (!merged) groups.push_back(std::move(g));
  }
  for (const Group& g : groups)
    if (g.wall.contacts >= min_contacts) out.push_back(g.wall);
  return out;
}

}  // namespace feeler::estimation

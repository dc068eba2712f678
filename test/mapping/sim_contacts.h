// Inputs for the mapping tests and benchmarks: a simulated log turned into
// measured contacts and rod samples with a synthetic measurement model (the
// contact localisation module is not used here).
//
// Measurement model: each true contact point of truth/antenna.csv plus
// zero-mean Gaussian noise of a fixed, anisotropic covariance
// Σ = R diag(σ²) Rᵀ (σ = 1.0, 0.7, 0.5 mm, R a fixed rotation), seeded; the
// reported covariance is Σ and p_WT is the true tip centre. Rod samples: base
// p_WA = p_WB + R_WB p_BA with the true pose (truth/pose.csv, interpolated to
// the haptic stamp), tip = the true tip centre, and the bend point of a
// cantilever with a tip load (at 0.423 of the chord along x_A, 0.230 of the
// tip's lateral offset: the point of the Euler–Bernoulli deflection curve
// farthest from the chord).
#pragma once

#include <unistd.h>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "common/numeric_csv.h"
#include "common/scenario_run.h"
#include "feeler/contact/contact_types.h"
#include "feeler/sim/scenario.h"
#include "feeler/sim/simulator.h"

namespace feeler::mapping::testing {

struct SimContacts {
  std::string dir;  ///< The simulated log.
  std::string error;
  config::SystemConfig system;
  std::vector<contact::ContactPoint> contacts;
  std::vector<contact::RodSample> samples;
  std::vector<Eigen::Vector3d> true_contacts;  ///< Noise-free, same order as contacts.
  Eigen::Matrix3d cov_W = Eigen::Matrix3d::Zero();
  std::shared_ptr<feeler::testing::TempDir> log;  ///< Keeps the log directory.
  std::string wall_ply() const { return dir + "/truth/wall.ply"; }
};

using feeler::testing::ReadNumericCsv;

/// The covariance of the synthetic measurement model.
inline Eigen::Matrix3d SyntheticContactCovariance() {
  const Eigen::Matrix3d R =
      (Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()) *
       Eigen::AngleAxisd(-0.3, Eigen::Vector3d(1, 1, 0).normalized()))
          .toRotationMatrix();
  const Eigen::Vector3d sigma(1.0e-3, 0.7e-3, 0.5e-3);
  return R * sigma.cwiseAbs2().asDiagonal() * R.transpose();
}

/// Simulates `scenario` (a file name of data/scenarios/ without .yaml) with
/// `overrides` into a temporary directory and makes the inputs. On failure
/// `error` is set.
inline SimContacts MakeSimContacts(const std::string& scenario_name,
                                   const std::vector<std::string>& overrides,
                                   uint64_t noise_seed) {
  SimContacts out;
  const feeler::testing::ScenarioRun run =
      feeler::testing::RunScenario(scenario_name, overrides);
  out.system = run.system;
  out.dir = run.dir;
  out.log = run.log;
  if (!run.ok) {
    out.error = run.error;
    return out;
  }
  const auto pose = ReadNumericCsv(out.dir + "/truth/pose.csv");
  const auto antenna = ReadNumericCsv(out.dir + "/truth/antenna.csv");
  if (pose.size() < 2 || antenna.empty()) {
    out.error = "empty truth files in " + out.dir;
    return out;
  }
  const Eigen::Vector3d p_BA(out.system.joint.offset_m, 0.0, out.system.joint.height_m);
  const double r = out.system.tip.radius_m;
  out.cov_W = SyntheticContactCovariance();
  const Eigen::Matrix3d L = out.cov_W.llt().matrixL();
  std::mt19937_64 rng(noise_seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::size_t k = 0;  // pose[k].stamp <= stamp < pose[k+1].stamp
  for (const auto& a : antenna) {
    if (a.size() != 11) continue;
    const double stamp = a[0];
    while (k + 2 < pose.size() && pose[k + 1][0] <= stamp) ++k;
    const auto& p0 = pose[k];
    const auto& p1 = pose[k + 1];
    const double s = std::clamp((stamp - p0[0]) / (p1[0] - p0[0]), 0.0, 1.0);
    const Eigen::Vector3d p_WB = (1 - s) * Eigen::Vector3d(p0[1], p0[2], p0[3]) +
                                 s * Eigen::Vector3d(p1[1], p1[2], p1[3]);
    const Eigen::Quaterniond q0(p0[7], p0[4], p0[5], p0[6]),
        q1(p1[7], p1[4], p1[5], p1[6]);
    const Eigen::Matrix3d R_WB = q0.slerp(s, q1).normalized().toRotationMatrix();
    const Eigen::Matrix3d R_WA =
        R_WB * Eigen::AngleAxisd(a[1], Eigen::Vector3d::UnitZ()).toRotationMatrix();
    contact::RodSample rs;
    rs.stamp_ns = static_cast<int64_t>(stamp);
    rs.p_WA = p_WB + R_WB * p_BA;
    rs.p_WT = Eigen::Vector3d(a[8], a[9], a[10]);
    const Eigen::Vector3d p_AT = R_WA.transpose() * (rs.p_WT - rs.p_WA);
    rs.p_W_mid = rs.p_WA + R_WA * Eigen::Vector3d(0.4226 * p_AT.x(), 0.2302 * p_AT.y(),
                                                  0.4226 * p_AT.z());
    rs.tip_radius_m = r;
    rs.in_contact = a[4] > 0.5;
    out.samples.push_back(rs);
    if (!rs.in_contact) continue;
    const Eigen::Vector3d c_true(a[5], a[6], a[7]);
    if (!c_true.allFinite()) continue;
    contact::ContactPoint c;
    c.stamp_ns = rs.stamp_ns;
    c.p_WC = c_true + L * Eigen::Vector3d(n01(rng), n01(rng), n01(rng));
    c.cov_W = out.cov_W;
    c.p_WT = rs.p_WT;
    c.psi = a[2];
    out.contacts.push_back(c);
    out.true_contacts.push_back(c_true);
  }
  return out;
}

}  // namespace feeler::mapping::testing

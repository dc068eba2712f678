// Test helper: typed readers of a simulated log's truth/ (LOG_FORMAT.md).
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "common/numeric_csv.h"
#include "feeler/sim/simulator.h"

namespace feeler::testing {

struct TruthPoseRow {
  int64_t stamp_ns = 0;
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
};

struct TruthAntennaRow {
  int64_t stamp_ns = 0;  ///< The haptic frame's stamp.
  sim::AntennaTruth antenna;
};

/// truth/pose.csv of the log `dir`, in file order (empty if missing).
inline std::vector<TruthPoseRow> ReadTruthPoses(const std::string& dir) {
  std::vector<TruthPoseRow> out;
  for (const auto& r : ReadNumericCsv(dir + "/truth/pose.csv")) {
    if (r.size() != 8) continue;
    TruthPoseRow p;
    p.stamp_ns = static_cast<int64_t>(r[0]);
    p.X_WB.translation() = Eigen::Vector3d(r[1], r[2], r[3]);
    p.X_WB.linear() =
        Eigen::Quaterniond(r[7], r[4], r[5], r[6]).normalized().toRotationMatrix();
    out.push_back(p);
  }
  return out;
}

/// truth/antenna.csv of the log `dir`, in file order (empty if missing).
inline std::vector<TruthAntennaRow> ReadTruthAntenna(const std::string& dir) {
  std::vector<TruthAntennaRow> out;
  for (const auto& r : ReadNumericCsv(dir + "/truth/antenna.csv")) {
    if (r.size() != 11) continue;
    TruthAntennaRow a;
    a.stamp_ns = static_cast<int64_t>(r[0]);
    a.antenna.theta_rad = r[1];
    a.antenna.psi_rad = r[2];
    a.antenna.gamma_N_m = r[3];
    a.antenna.contact = r[4] == 1.0;
    a.antenna.p_WC = Eigen::Vector3d(r[5], r[6], r[7]);
    a.antenna.p_WT = Eigen::Vector3d(r[8], r[9], r[10]);
    out.push_back(a);
  }
  return out;
}

}  // namespace feeler::testing

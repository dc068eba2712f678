#include "feeler/evaluation/reconstruction_evaluation.h"

#include <Eigen/Cholesky>
#include <filesystem>

#include "feeler/common/so3.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"

namespace feeler::evaluation {

ReconstructionEvaluator::ReconstructionEvaluator(
    std::string truth_dir, std::unordered_map<int64_t, TruthAntennaRow> antenna,
    double tip_radius_m)
    : truth_dir_(std::move(truth_dir)), contacts_(std::move(antenna), tip_radius_m) {}

std::unique_ptr<ReconstructionEvaluator> ReconstructionEvaluator::ForLog(
    const std::string& log, double tip_radius_m, std::string* error) {
  namespace fs = std::filesystem;
  const fs::path dir = io::IsBagPath(log) ? fs::path(log).parent_path() : fs::path(log);
  const std::string truth_dir = (dir / "truth").string();
  std::error_code ec;
  if (!fs::exists(truth_dir + "/antenna.csv", ec)) return nullptr;
  std::unordered_map<int64_t, TruthAntennaRow> antenna;
  if (!ReadTruthAntenna(truth_dir + "/antenna.csv", &antenna, error)) return nullptr;
  std::vector<Eigen::Vector3d> touched_W;
  for (const auto& [stamp_ns, row] : antenna)
    if (row.contact && row.p_WC.allFinite()) touched_W.push_back(row.p_WC);
  std::unique_ptr<ReconstructionEvaluator> e(
      new ReconstructionEvaluator(truth_dir, std::move(antenna), tip_radius_m));
  e->touched_W_ = std::move(touched_W);
  // truth/pose.csv has the columns of mocap.csv, stamped at the true time.
  io::MocapStream poses;
  if (poses.Open(truth_dir + "/pose.csv", error)) {
    io::RejectionLog rejections;
    io::MocapRow row;
    while (poses.Next(&row, &rejections)) {
      e->pose_t_.push_back(row.stamp_ns);
      e->pose_p_.push_back(row.p_WM);
      e->pose_q_.push_back(row.q_WM.normalized());
    }
  }
  error->clear();
  return e;
}

double ReconstructionEvaluator::AddFrame(const contact::FrameResult& f) {
  contacts_.Add(f);
  double err = NAN;
  const TruthAntennaRow* truth = contacts_.Truth(f.stamp_ns);
  if (f.in_contact && f.pose_valid && truth && truth->contact)
    err = (f.point.p_WC - truth->p_WC).norm();
  if (f.pose_valid && !pose_t_.empty()) {
    const int64_t t = f.sample_time_ns;
    while (pose_k_ + 1 < pose_t_.size() && pose_t_[pose_k_ + 1] <= t) ++pose_k_;
    if (pose_k_ + 1 < pose_t_.size() && pose_t_[pose_k_] <= t) {
      const double s =
          double(t - pose_t_[pose_k_]) / double(pose_t_[pose_k_ + 1] - pose_t_[pose_k_]);
      const Eigen::Vector3d p = (1 - s) * pose_p_[pose_k_] + s * pose_p_[pose_k_ + 1];
      trajectory_ss_ += (f.pose.p_WB - p).squaredNorm();
      ++trajectory_n_;
      // NEES: R_true = R̂ Exp(δ), p_true = p̂ + δp.
      const Eigen::LLT<Eigen::Matrix3d> llt_p(f.pose.cov_p), llt_r(f.pose.cov_rot);
      if (llt_p.info() == Eigen::Success && llt_r.info() == Eigen::Success &&
          f.pose.cov_p.trace() > 0 && f.pose.cov_rot.trace() > 0) {
        const Eigen::Quaterniond q =
            pose_q_[pose_k_].slerp(s, pose_q_[pose_k_ + 1]).normalized();
        const Eigen::Vector3d dp = p - f.pose.p_WB;
        const Eigen::Vector3d dr = common::so3::Log(
            Eigen::Quaterniond(f.pose.q_WB.normalized().conjugate() * q));
        const double nees_p = dp.dot(llt_p.solve(dp));
        const double nees = nees_p + dr.dot(llt_r.solve(dr));
        nees_sum_ += nees;
        position_nees_sum_ += nees_p;
        // Two-sided 95 % bounds of χ² with 6 degrees of freedom.
        if (nees >= 1.2373 && nees <= 14.4494) ++nees_in_bounds_;
        ++nees_n_;
      }
    }
  }
  return err;
}

bool ReconstructionEvaluator::Finish(const mapping::WallMap& map,
                                     ReconstructionAccuracy* out, std::string* error) {
  out->contacts = contacts_.Result();
  out->trajectory_error_rms_m =
      trajectory_n_ ? std::sqrt(trajectory_ss_ / trajectory_n_) : NAN;
  out->nees_frames = nees_n_;
  if (nees_n_ > 0) {
    out->pose_nees_mean = nees_sum_ / nees_n_;
    out->position_nees_mean = position_nees_sum_ / nees_n_;
    out->pose_nees_in_95_bounds = static_cast<double>(nees_in_bounds_) / nees_n_;
  }
  return EvaluateMap(map, truth_dir_ + "/wall.ply", touched_W_, MetricsOptions(),
                     &out->map, error);
}

}  // namespace feeler::evaluation

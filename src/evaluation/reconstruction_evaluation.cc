#include "feeler/evaluation/reconstruction_evaluation.h"

#include <Eigen/Cholesky>
#include <filesystem>

#include "feeler/common/so3.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"

namespace feeler::evaluation {

struct ReconstructionEvaluator::PoseCursor {
  io::MocapStream stream;
  io::RejectionLog rejections;
  io::MocapRow row[2];  ///< row[0].stamp ≤ the last frame's instant < row[1].stamp.
  int rows = 0;         ///< Valid entries of row (0, 1 or 2).
  bool more = true;

  /// Advances to the pair around t; false when t is outside the truth.
  bool Around(int64_t t) {
    while (rows < 2 && more) Read();
    while (rows == 2 && row[1].stamp_ns <= t) {
      row[0] = row[1];
      rows = 1;
      Read();
    }
    return rows == 2 && row[0].stamp_ns <= t;
  }
  void Read() {
    if (!more || !(more = stream.Next(&row[rows], &rejections))) return;
    row[rows].q_WM.normalize();
    ++rows;
  }
};

ReconstructionEvaluator::ReconstructionEvaluator(
    std::string truth_dir, std::unique_ptr<ContactEvaluator> contacts,
    std::unique_ptr<PoseCursor> poses)
    : truth_dir_(std::move(truth_dir)),
      contacts_(std::move(contacts)),
      poses_(std::move(poses)) {}

ReconstructionEvaluator::~ReconstructionEvaluator() = default;

std::unique_ptr<ReconstructionEvaluator> ReconstructionEvaluator::ForLog(
    const std::string& log, double tip_radius_m, std::string* error) {
  namespace fs = std::filesystem;
  const fs::path dir = io::IsBagPath(log) ? fs::path(log).parent_path() : fs::path(log);
  const std::string truth_dir = (dir / "truth").string();
  std::error_code ec;
  if (!fs::exists(truth_dir + "/antenna.csv", ec)) return nullptr;
  std::unique_ptr<ContactEvaluator> contacts =
      ContactEvaluator::Streaming(truth_dir + "/antenna.csv", tip_radius_m, error);
  if (!contacts) return nullptr;
  // truth/pose.csv has the columns of mocap.csv, stamped at the true time.
  auto poses = std::make_unique<PoseCursor>();
  if (!poses->stream.Open(truth_dir + "/pose.csv", error)) poses.reset();
  error->clear();
  return std::unique_ptr<ReconstructionEvaluator>(
      new ReconstructionEvaluator(truth_dir, std::move(contacts), std::move(poses)));
}

double ReconstructionEvaluator::AddFrame(const contact::FrameResult& f) {
  contacts_->Add(f);
  double err = NAN;
  const TruthAntennaRow* truth = contacts_->Truth(f.stamp_ns);
  if (f.in_contact && f.pose_valid && truth && truth->contact)
    err = (f.point.p_WC - truth->p_WC).norm();
  if (f.pose_valid && poses_ && poses_->Around(f.sample_time_ns)) {
    const int64_t t = f.sample_time_ns;
    const io::MocapRow& a = poses_->row[0];
    const io::MocapRow& b = poses_->row[1];
    {
      const double s = double(t - a.stamp_ns) / double(b.stamp_ns - a.stamp_ns);
      const Eigen::Vector3d p = (1 - s) * a.p_WM + s * b.p_WM;
      trajectory_ss_ += (f.pose.p_WB - p).squaredNorm();
      ++trajectory_n_;
      // NEES: R_true = R̂ Exp(δ), p_true = p̂ + δp.
      const Eigen::LLT<Eigen::Matrix3d> llt_p(f.pose.cov_p), llt_r(f.pose.cov_rot);
      if (llt_p.info() == Eigen::Success && llt_r.info() == Eigen::Success &&
          f.pose.cov_p.trace() > 0 && f.pose.cov_rot.trace() > 0) {
        const Eigen::Quaterniond q = a.q_WM.slerp(s, b.q_WM).normalized();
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
  return Finish(map, out, error, {});
}

bool ReconstructionEvaluator::Finish(const mapping::WallMap& map,
                                     ReconstructionAccuracy* out, std::string* error,
                                     const std::function<void()>& octree_ready) {
  contacts_->Finish();
  out->contacts = contacts_->Result();
  out->trajectory_error_rms_m =
      trajectory_n_ ? std::sqrt(trajectory_ss_ / trajectory_n_) : NAN;
  out->nees_frames = nees_n_;
  if (nees_n_ > 0) {
    out->pose_nees_mean = nees_sum_ / nees_n_;
    out->position_nees_mean = position_nees_sum_ / nees_n_;
    out->pose_nees_in_95_bounds = static_cast<double>(nees_in_bounds_) / nees_n_;
  }
  return EvaluateMap(map, truth_dir_ + "/wall.ply", contacts_->TakeTouched(),
                     MetricsOptions(), &out->map, error, octree_ready);
}

}  // namespace feeler::evaluation

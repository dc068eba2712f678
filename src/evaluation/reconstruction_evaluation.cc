#include "feeler/evaluation/reconstruction_evaluation.h"

#include <Eigen/Cholesky>
#include <cmath>
#include <filesystem>

#include "feeler/common/so3.h"
#include "feeler/geometry/wall_config.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"

namespace feeler::evaluation {

struct ReconstructionEvaluator::PoseCursor {
  io::MocapStream stream;
  io::RejectionLog rejections;
  io::MocapRow row[2];  ///< row[0].stamp ≤ the last frame's instant < row[1].stamp.
  int rows = 0;         ///< Valid entries of row (0, 1 or 2).
  bool more = true;
  /// The frames' pose errors (PoseError) are wanted: EnableWallFigures.
  bool pose_errors = false;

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

namespace {
constexpr int64_t kPoseSeriesIntervalNs = 60'000'000'000LL;  // 60 s
constexpr int64_t kLateWindowNs = 60'000'000'000LL;          // 60 s

double Yaw(const Eigen::Quaterniond& q) {
  const Eigen::Matrix3d R = q.toRotationMatrix();
  return std::atan2(R(1, 0), R(0, 0));
}
}  // namespace

PoseErrorSample ReconstructionEvaluator::PoseError(const contact::FrameResult& f,
                                                   const Eigen::Vector3d& p_true,
                                                   const Eigen::Quaterniond& q_true,
                                                   int64_t t_ns) const {
  PoseErrorSample e;
  e.t_s = static_cast<double>(t_ns - first_pose_ns_) * 1e-9;
  e.error_W = f.pose.p_WB - p_true;
  e.std_W = f.pose.cov_p.diagonal().cwiseMax(0.0).cwiseSqrt();
  e.yaw_error_rad = std::remainder(Yaw(f.pose.q_WB) - Yaw(q_true), 2.0 * M_PI);
  // The attitude error is in B (R_WB Exp(δ)); yaw is about W's z.
  const Eigen::Vector3d z_B = f.pose.q_WB.conjugate() * Eigen::Vector3d::UnitZ();
  e.yaw_std_rad = std::sqrt(std::max(0.0, z_B.dot(f.pose.cov_rot * z_B)));
  if (!wall_) return e;
  Eigen::Vector3d closest, n;
  if (!std::isfinite(wall_->SignedDistance(p_true, &closest, &n))) return e;
  n.z() = 0.0;  // the horizontal normal: depth is measured
  if (n.norm() < 1e-6) return e;
  n.normalize();
  const Eigen::Vector3d along = Eigen::Vector3d::UnitZ().cross(n);
  e.wall_normal_W = n;
  e.wall_normal_error_m = n.dot(e.error_W);
  e.wall_normal_std_m = std::sqrt(std::max(0.0, n.dot(f.pose.cov_p * n)));
  e.along_wall_error_m = along.dot(e.error_W);
  e.along_wall_std_m = std::sqrt(std::max(0.0, along.dot(f.pose.cov_p * along)));
  return e;
}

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

bool ReconstructionEvaluator::EnableWallFigures(std::string* error) {
  // Only on request: a mesh wall's distance per frame is not free, and the
  // other modes report the map against the wall (EvaluateMap) instead. The
  // pose errors are kept from here on even when the wall cannot be read
  // (its parts then stay NaN).
  if (poses_) poses_->pose_errors = true;
  geometry::WallConfig wall_config;
  if (!geometry::LoadWallConfig(truth_dir_ + "/wall.yaml", &wall_config, error))
    return false;
  wall_ = geometry::MakeWall(wall_config, truth_dir_, error);
  return wall_ != nullptr;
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
      if (poses_->pose_errors) {
        const Eigen::Quaterniond q = a.q_WM.slerp(s, b.q_WM).normalized();
        if (!any_pose_) first_pose_ns_ = t;
        const bool sample_due =
            !any_pose_ ||
            t - first_pose_ns_ >=
                static_cast<int64_t>(pose_series_.size()) * kPoseSeriesIntervalNs;
        any_pose_ = true;
        last_pose_ = PoseError(f, p, q, t);
        if (sample_due) pose_series_.push_back(last_pose_);
      }
    }
  }
  if (wall_ && f.in_contact && f.pose_valid && f.point.p_WC.allFinite()) {
    const double offset = wall_->SignedDistance(f.point.p_WC);
    if (std::isfinite(offset)) {
      late_offsets_.emplace_back(f.stamp_ns, offset);
      while (late_offsets_.front().first < f.stamp_ns - kLateWindowNs)
        late_offsets_.pop_front();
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
  out->final_pose = last_pose_;
  out->pose_series = pose_series_;
  if (!late_offsets_.empty()) {
    double sum = 0.0, ss = 0.0;
    for (const auto& [t, d] : late_offsets_) {
      sum += d;
      ss += d * d;
    }
    const double n = static_cast<double>(late_offsets_.size());
    out->late_contacts = static_cast<int64_t>(late_offsets_.size());
    out->late_contact_offset_mean_m = sum / n;
    out->late_contact_offset_rms_m = std::sqrt(ss / n);
  }
  return EvaluateMap(map, truth_dir_ + "/wall.ply", contacts_->TakeTouched(),
                     MetricsOptions(), &out->map, error, octree_ready);
}

}  // namespace feeler::evaluation

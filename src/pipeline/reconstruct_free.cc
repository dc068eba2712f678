#include "pipeline/reconstruct_free.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <utility>
#include <vector>

#include "feeler/contact/pose_buffer.h"
#include "feeler/estimation/free_smoother.h"
#include "feeler/pipeline/localise_log.h"

namespace feeler::pipeline::internal {
namespace {

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The IMU's angular rate (B) at t_ns: the sample at or before it (the first
// one before the stream starts). `imu` in stamp order, not empty.
Eigen::Vector3d GyroAt(const std::vector<estimation::ImuSample>& imu, int64_t t_ns) {
  auto it = std::upper_bound(
      imu.begin(), imu.end(), t_ns,
      [](int64_t t, const estimation::ImuSample& s) { return t < s.stamp_ns; });
  if (it != imu.begin()) --it;
  return it->w_B_rad_s;
}

nlohmann::ordered_json Vec(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

nlohmann::ordered_json SampleJson(const evaluation::PoseErrorSample& p) {
  nlohmann::ordered_json o;
  o["t_s"] = p.t_s;
  o["position_error_m"] = Vec(p.error_W);
  o["position_std_m"] = Vec(p.std_W);
  o["yaw_error_rad"] = p.yaw_error_rad;
  o["yaw_std_rad"] = p.yaw_std_rad;
  o["wall_normal"] = Vec(p.wall_normal_W);
  o["wall_normal_error_m"] = p.wall_normal_error_m;
  o["wall_normal_std_m"] = p.wall_normal_std_m;
  o["along_wall_error_m"] = p.along_wall_error_m;
  o["along_wall_std_m"] = p.along_wall_std_m;
  return o;
}

}  // namespace

bool RunFreeSmoother(const ReconstructOptions& options, EstimatorReport* report,
                     std::unique_ptr<estimation::BatchSmoother>* smoother,
                     int64_t* mocap_outliers, std::string* error) {
  estimation::SmootherInput input;
  const auto t_read = std::chrono::steady_clock::now();
  if (!estimation::ReadSmootherInput(options.log_dir, options.topics, &input, error))
    return false;
  report->read_seconds = SecondsSince(t_read);
  auto by_stamp = [](const auto& a, const auto& b) { return a.stamp_ns < b.stamp_ns; };
  std::stable_sort(input.imu.begin(), input.imu.end(), by_stamp);
  std::stable_sort(input.mocap.begin(), input.mocap.end(), by_stamp);
  std::stable_sort(input.depth.begin(), input.depth.end(), by_stamp);
  // The motion capture's outlier gate of --poses mocap on the start's samples.
  contact::PoseBuffer gate(contact::PoseBuffer::Options::FromConfig(options.config));
  size_t kept = 0;
  for (const estimation::MocapSample& m : input.mocap)
    if (gate.Push(m.stamp_ns, m.p_WM, m.q_WM)) input.mocap[kept++] = m;
  input.mocap.resize(kept);
  *mocap_outliers = gate.outliers();
  if (input.imu.size() < 2 || input.mocap.empty()) {
    report->warning =
        "mocap-free: no IMU or no motion capture for the start pose: poses from the "
        "motion capture";
    return true;
  }

  // The contacts in B: the identity pose, the gyro's rate, no base velocity.
  const auto t_contacts = std::chrono::steady_clock::now();
  LocaliseLogOptions lo;
  lo.log_dir = options.log_dir;
  lo.topics = options.topics;
  lo.config = options.config;
  const std::vector<estimation::ImuSample>& imu = input.imu;
  lo.pose_source = [&imu](int64_t t_ns, contact::PoseEstimate* pose) {
    *pose = contact::PoseEstimate();
    pose->w_WB = GyroAt(imu, t_ns);
    return true;
  };
  lo.on_frame = [&input](const contact::FrameResult& f) {
    estimation::ContactMeasurement c;
    if (estimation::ContactFromFrame(f, &c)) input.contacts.push_back(c);
  };
  // --patch-radius 0 leaves the contacts out (IMU and depth alone).
  LocaliseLogSummary ls;
  if (options.patch_radius_m > 0 && !LocaliseLog(lo, &ls)) {
    *error = ls.error;
    return false;
  }
  report->contact_pass_seconds = SecondsSince(t_contacts);

  estimation::FreeSmoother::Options fo;
  fo.batch = estimation::BatchSmoother::Options::FromConfig(options.config);
  fo.mocap_start_s = options.mocap_start_s;
  std::string invalid;
  if (!fo.IsValid(&invalid)) {
    report->warning = "mocap-free: " + invalid + ": poses from the motion capture";
    return true;
  }
  estimation::FreeSmoother free(fo);
  estimation::FreeSmoother::Summary fs;
  bool ok = free.Solve(input, &fs);
  // The rod's drag from the base's motion biases ψ by the velocity that the
  // first pass leaves out (pool_wall_long, motion-capture poses with zero
  // velocity: contacts 1.5 mm out of the wall moving one way, 1.6 mm into
  // it the other), which the solve reads as a yaw error at each
  // turnaround. The contacts are localised again with the first solve's
  // velocity (in B) and the smoother solved again.
  if (ok && !input.contacts.empty()) {
    std::unique_ptr<estimation::BatchSmoother> first = free.TakeSmoother();
    const estimation::BatchSmoother* f = first.get();
    lo.pose_source = [&imu, f](int64_t t_ns, contact::PoseEstimate* pose) {
      contact::PoseEstimate e;
      const bool known = f->PoseEstimateAt(t_ns, &e);
      *pose = contact::PoseEstimate();
      pose->w_WB = GyroAt(imu, t_ns);
      if (known) pose->v_WB = e.q_WB.conjugate() * e.v_WB;
      return true;
    };
    input.contacts.clear();
    const auto t_again = std::chrono::steady_clock::now();
    if (!LocaliseLog(lo, &ls)) {
      *error = ls.error;
      return false;
    }
    report->contact_pass_seconds += SecondsSince(t_again);
    estimation::FreeSmoother::Summary fs2;
    ok = free.Solve(input, &fs2);
    fs2.seconds += fs.seconds;
    fs2.solves += fs.solves;
    fs = fs2;
  }
  const estimation::BatchSmoother::Summary& ss = fs.last;
  report->keyframes = ss.keyframes;
  report->imu_samples = ss.imu_samples;
  report->mocap_factors = ss.mocap_factors;
  report->depth_factors = ss.depth_factors;
  report->iterations = ss.iterations;
  report->initial_cost = ss.initial_cost;
  report->final_cost = ss.final_cost;
  report->converged = ss.converged;
  report->covariance_ok = ss.covariance_ok;
  report->build_seconds = ss.build_time_s;
  report->solve_seconds = fs.seconds - ss.covariance_time_s;
  report->covariance_seconds = ss.covariance_time_s;
  report->contact_factors = ss.contact_factors;
  report->contacts_unused = ss.contacts_unused;
  report->patch_merges = ss.patch_merges;
  report->mocap_used = fs.mocap_used;
  report->mocap_dropped = fs.mocap_dropped;
  report->free_solves = fs.solves;
  if (std::getenv("FEELER_FREE_TRACE"))
    for (const estimation::FreeSmoother::Step& st : fs.steps)
      std::fprintf(stderr, "free: %.1f s, %d contacts, %d planes, %d it, cost %.4g%s\n",
                   st.horizon_s, st.contacts, st.patches, st.iterations, st.final_cost,
                   st.converged ? "" : " (not converged)");
  if (!ok) {
    report->warning = fs.message + ": poses from the motion capture";
    return true;
  }
  std::unique_ptr<estimation::BatchSmoother> s = free.TakeSmoother();
  if (!ss.covariance_ok)
    report->warning = "mocap-free: no pose covariance (" + ss.message + ")";
  report->patches = s->patches();
  if (!s->keyframes().empty())
    report->final_pose_covariance = s->keyframes().back().pose_covariance;
  report->used = PoseMode::kFree;
  *smoother = std::move(s);
  return true;
}

nlohmann::ordered_json FreeJson(const ReconstructOptions& options,
                                const ReconstructSummary& summary) {
  const EstimatorReport& r = summary.estimator;
  const Eigen::Matrix<double, 6, 6>& C = r.final_pose_covariance;
  nlohmann::ordered_json f;
  f["mocap_start_s"] = options.mocap_start_s;
  f["mocap_used"] = r.mocap_used;
  f["mocap_dropped"] = r.mocap_dropped;
  f["solves"] = r.free_solves;
  f["covariance"] = r.covariance_ok ? "sparse_qr" : "none";
  // The estimator's own σ at the last keyframe (no truth): position per
  // axis of W, yaw (φ_z in W).
  f["final_position_std_m"] = {std::sqrt(std::max(0.0, C(3, 3))),
                               std::sqrt(std::max(0.0, C(4, 4))),
                               std::sqrt(std::max(0.0, C(5, 5)))};
  f["final_yaw_std_rad"] = std::sqrt(std::max(0.0, C(2, 2)));
  if (summary.evaluated) {
    const evaluation::ReconstructionAccuracy& a = summary.accuracy;
    f["final"] = SampleJson(a.final_pose);
    nlohmann::ordered_json series = nlohmann::ordered_json::array();
    for (const evaluation::PoseErrorSample& p : a.pose_series)
      series.push_back(SampleJson(p));
    f["series"] = std::move(series);
    f["late_contacts"] = a.late_contacts;
    f["late_contact_offset_mean_m"] = a.late_contact_offset_mean_m;
    f["late_contact_offset_rms_m"] = a.late_contact_offset_rms_m;
  }
  return f;
}

std::string FreeBriefReport(const ReconstructSummary& summary) {
  const evaluation::ReconstructionAccuracy& a = summary.accuracy;
  const evaluation::PoseErrorSample& f = a.final_pose;
  std::ostringstream s;
  s.precision(4);
  s << "  mocap-free, at " << f.t_s << " s: wall-normal error "
    << f.wall_normal_error_m * 1e3 << " ± " << f.wall_normal_std_m * 1e3
    << " mm, along-wall " << f.along_wall_error_m * 1e3 << " ± "
    << f.along_wall_std_m * 1e3 << " mm, x/y/z " << f.error_W.x() * 1e3 << " / "
    << f.error_W.y() * 1e3 << " / " << f.error_W.z() * 1e3 << " mm, yaw "
    << f.yaw_error_rad * 180 / M_PI << " ± " << f.yaw_std_rad * 180 / M_PI
    << " deg; last 60 s of contacts off the wall by "
    << a.late_contact_offset_mean_m * 1e3 << " mm (mean), "
    << a.late_contact_offset_rms_m * 1e3 << " mm RMS\n";
  return s.str();
}

}  // namespace feeler::pipeline::internal

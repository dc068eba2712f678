#include "feeler/pipeline/reconstruct.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "feeler/common/run_script.h"
#include "feeler/config/resources.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/io/csv_writer.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"
#include "feeler/mapping/wall_map.h"

namespace feeler::pipeline {
namespace fs = std::filesystem;
namespace {

// cxx, cxy, cxz, cyy, cyz, czz.
constexpr int kUpperTriangle[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The batch smoother over the log (a first pass), or null with
// report->warning when the log has no IMU or the solve fails. False with
// `*error` only when the log cannot be read.
bool RunBatchSmoother(const ReconstructOptions& options, EstimatorReport* report,
                      std::unique_ptr<estimation::BatchSmoother>* smoother,
                      std::string* error) {
  const auto t_read = std::chrono::steady_clock::now();
  estimation::SmootherInput input;
  if (!estimation::ReadSmootherInput(options.log_dir, options.topics, &input, error))
    return false;
  report->read_seconds = SecondsSince(t_read);
  if (input.imu.size() < 2) {
    report->warning = "the log has no IMU samples: poses from the motion capture";
    return true;
  }
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(options.config);
  o.covariance_method =
      estimation::BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
  std::string invalid;
  if (!o.IsValid(&invalid)) {
    report->warning = "batch smoother: " + invalid + ": poses from the motion capture";
    return true;
  }
  auto s = std::make_unique<estimation::BatchSmoother>(o);
  estimation::BatchSmoother::Summary ss;
  const bool ok = s->Solve(input, &ss);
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
  report->solve_seconds = ss.solve_time_s;
  report->covariance_seconds = ss.covariance_time_s;
  if (!ok) {
    report->warning =
        "batch smoother failed (" + ss.message + "): poses from the motion capture";
    return true;
  }
  if (!ss.covariance_ok)
    report->warning = "batch smoother: no pose covariance (" + ss.message + ")";
  report->used = PoseMode::kBatch;
  *smoother = std::move(s);
  return true;
}

}  // namespace

const char* ToString(PoseMode mode) {
  switch (mode) {
    case PoseMode::kMocap:
      return "mocap";
    case PoseMode::kBatch:
      return "batch";
  }
  return "?";
}

bool ParsePoseMode(const std::string& name, PoseMode* mode, std::string* error) {
  if (name == "mocap") {
    *mode = PoseMode::kMocap;
    return true;
  }
  if (name == "batch") {
    *mode = PoseMode::kBatch;
    return true;
  }
  if (name == "window")
    *error =
        "--poses window: the sliding-window estimator is not there yet; use batch or "
        "mocap";
  else
    *error = "--poses " + name + ": must be mocap or batch";
  return false;
}

std::string ReconstructSummary::BriefReport() const {
  std::ostringstream s;
  s.precision(4);
  s << "frames read " << localise.frames_read << ", decoded " << localise.decoded
    << ", rejected " << localise.rejected << "\n";
  for (const auto& [reason, n] : localise.rejections.by_reason())
    s << "  rejected " << reason << ": " << n << "\n";
  for (const auto& e : localise.rejections.examples()) s << "  " << e << "\n";
  s << "poses: " << ToString(estimator.used);
  if (estimator.used == PoseMode::kBatch)
    s << " (" << estimator.keyframes << " keyframes, " << estimator.iterations
      << " iterations, "
      << estimator.build_seconds + estimator.solve_seconds + estimator.covariance_seconds
      << " s)";
  if (!estimator.warning.empty()) s << "; warning: " << estimator.warning;
  s << "\n";
  s << "contacts " << contacts << " in " << taps << " taps";
  if (localise.counts.pose_unusable)
    s << "; " << localise.counts.pose_unusable << " frames without a pose";
  s << "\n"
    << log_seconds << " s of log in " << processing_seconds << " s ("
    << (processing_seconds > 0 ? log_seconds / processing_seconds : 0)
    << "x real time)\n";
  if (evaluated) {
    s << "accuracy against the ground truth:\n";
    std::istringstream lines(accuracy.contacts.BriefReport());
    for (std::string line; std::getline(lines, line);) s << "  " << line << "\n";
    s << "  map: RMS " << accuracy.map.rms_m * 1e3 << " mm, p95 "
      << accuracy.map.p95_m * 1e3 << " mm, completeness "
      << accuracy.map.completeness * 100 << " %, free voxels inside the wall "
      << accuracy.map.free_inside_wall << "\n";
    s << "  trajectory RMS " << accuracy.trajectory_error_rms_m * 1e3
      << " mm, pose NEES mean " << accuracy.pose_nees_mean << " (6 dof), "
      << accuracy.pose_nees_in_95_bounds * 100 << " % of frames in the 95 % bounds\n";
  }
  return s.str();
}

bool Reconstruct(const ReconstructOptions& options, ReconstructSummary* summary) {
  *summary = ReconstructSummary();
  const auto t0 = std::chrono::steady_clock::now();
  std::error_code ec;
  fs::create_directories(options.output_dir, ec);
  if (!fs::is_directory(options.output_dir, ec)) {
    summary->error = options.output_dir + ": cannot create the output directory";
    return false;
  }
  const std::string out = options.output_dir + "/";
  io::CsvWriter contacts_csv, frames_csv, tum(' ');
  std::string open_error;
  if (!contacts_csv.Open(out + "contacts.csv",
                         "stamp_ns,x,y,z,cxx,cxy,cxz,cyy,cyz,czz,tap,flags",
                         &open_error) ||
      !frames_csv.Open(out + "frames.csv",
                       "stamp_ns,theta,gamma,gamma_free,sigma,contact,tap,error_m",
                       &open_error) ||
      !tum.Open(out + "trajectory.tum", "", &open_error)) {
    summary->error = open_error;
    return false;
  }

  evaluation::ReconstructionEvaluator* evaluator = options.evaluator;
  summary->evaluated = evaluator != nullptr;

  summary->estimator.requested = options.poses;
  std::unique_ptr<estimation::BatchSmoother> smoother;
  const auto t_estimation = std::chrono::steady_clock::now();
  if (options.poses == PoseMode::kBatch) {
    std::string error;
    if (!RunBatchSmoother(options, &summary->estimator, &smoother, &error)) {
      summary->error = error;
      return false;
    }
  }
  const double estimation_seconds = SecondsSince(t_estimation);

  mapping::WallMap map;
  LocaliseLogOptions lo;
  if (smoother) {
    const estimation::BatchSmoother* s = smoother.get();
    lo.pose_source = [s](int64_t t_ns, contact::PoseEstimate* pose) {
      return s->PoseEstimateAt(t_ns, pose);
    };
  }
  lo.log_dir = options.log_dir;
  lo.topics = options.topics;
  lo.config = options.config;
  lo.progress = options.progress;
  lo.on_frame = [&](const contact::FrameResult& f) {
    if (f.pose_valid) map.AddRodSample(f.rod);
    const double err = evaluator ? evaluator->AddFrame(f) : NAN;
    frames_csv.Int(f.stamp_ns)
        .Fixed(f.theta, 6)
        .General(f.gamma, 7)
        .General(f.gamma_free, 7)
        .General(f.residual_sigma, 5)
        .Int(f.in_contact ? 1 : 0)
        .Int(f.in_contact ? f.point.tap : -1)
        .General(err, 6)
        .EndRow();
    if (!f.pose_valid) return;
    // The trajectory at the frame's sampling instant (TUM: seconds, x y z qx qy qz qw).
    const int64_t t_ns = f.sample_time_ns;
    const Eigen::Vector3d& p = f.pose.p_WB;
    const Eigen::Quaterniond& q = f.pose.q_WB;
    tum.Fixed(t_ns * 1e-9, 9).Fixed(p.x(), 6).Fixed(p.y(), 6).Fixed(p.z(), 6);
    tum.Fixed(q.x(), 9).Fixed(q.y(), 9).Fixed(q.z(), 9).Fixed(q.w(), 9).EndRow();
    if (!f.in_contact) return;
    map.AddContact(f.point);
    ++summary->contacts;
    const Eigen::Matrix3d& c = f.point.cov_W;
    contacts_csv.Int(f.stamp_ns)
        .Fixed(f.point.p_WC.x(), 6)
        .Fixed(f.point.p_WC.y(), 6)
        .Fixed(f.point.p_WC.z(), 6);
    for (const auto& ij : kUpperTriangle) contacts_csv.General(c(ij[0], ij[1]), 6);
    contacts_csv.Int(f.point.tap).Int(f.point.flags).EndRow();
  };
  if (!LocaliseLog(lo, &summary->localise)) {
    summary->error = summary->localise.error;
    return false;
  }
  summary->taps = summary->localise.counts.taps;
  summary->log_seconds = summary->localise.log_seconds;
  std::string error;
  const auto t_surface = std::chrono::steady_clock::now();
  if (!map.BuildSurface(&error)) summary->report_note = "surface: " + error;
  if (!map.Write(options.output_dir, &error)) {
    summary->error = error;
    return false;
  }
  for (io::CsvWriter* w : {&contacts_csv, &frames_csv, &tum}) {
    if (!w->Close(&error)) {
      summary->error = error;
      return false;
    }
  }
  const auto t_done = std::chrono::steady_clock::now();
  summary->processing_seconds = std::chrono::duration<double>(t_done - t0).count();
  const double surface_seconds =
      std::chrono::duration<double>(t_done - t_surface).count();
  if (evaluator && !evaluator->Finish(map, &summary->accuracy, &error))
    summary->report_note += (summary->report_note.empty() ? "" : "; ") + error;
  const double evaluation_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_done).count();

  // summary.json. Non-finite numbers (a ratio without data, an empty bin's
  // RMS) are written as null.
  const LocaliseLogSummary& l = summary->localise;
  nlohmann::ordered_json j;
  j["log"] = options.log_dir;
  nlohmann::ordered_json& frames = j["frames"];
  frames["read"] = l.frames_read;
  frames["decoded"] = l.decoded;
  frames["rejected"] = nlohmann::ordered_json::object();
  for (const auto& [reason, n] : l.rejections.by_reason()) frames["rejected"][reason] = n;
  frames["rejected_total"] = l.rejected;
  frames["without_pose"] = l.counts.pose_unusable;
  {
    // What the contact filter's plausibility gates refused, and its restarts.
    const contact::GateCounts& g = l.counts.gates;
    j["contact_filter"] = {{"samples", g.samples},
                           {"non_finite", g.non_finite},
                           {"theta_rejected", g.theta_rejected},
                           {"moment_rejected", g.moment_rejected},
                           {"clock_jumps", g.clock_jumps},
                           {"reinitialisations", g.reinitialisations},
                           {"filter_divergences", g.filter_divergences}};
  }
  j["mocap_rows"] = l.mocap_rows;
  j["contacts"] = summary->contacts;
  j["taps"] = summary->taps;
  j["shaft_taps"] = l.counts.shaft_taps;
  j["processing_seconds"] = summary->processing_seconds;
  j["log_seconds"] = summary->log_seconds;
  j["realtime_factor"] = summary->processing_seconds > 0
                             ? summary->log_seconds / summary->processing_seconds
                             : NAN;
  j["seconds"] = {{"estimation", estimation_seconds},
                  {"localisation", summary->localise.processing_seconds},
                  {"surface_and_exports", surface_seconds},
                  {"evaluation", evaluation_seconds}};
  {
    const EstimatorReport& r = summary->estimator;
    nlohmann::ordered_json& e = j["estimator"];
    e["mode"] = ToString(r.used);
    e["requested"] = ToString(r.requested);
    e["warning"] =
        r.warning.empty() ? nlohmann::ordered_json() : nlohmann::ordered_json(r.warning);
    if (r.used == PoseMode::kBatch) {
      e["keyframes"] = r.keyframes;
      e["imu_samples"] = r.imu_samples;
      e["mocap_factors"] = r.mocap_factors;
      e["depth_factors"] = r.depth_factors;
      e["iterations"] = r.iterations;
      e["converged"] = r.converged;
      e["initial_cost"] = r.initial_cost;
      e["final_cost"] = r.final_cost;
      e["covariance"] = r.covariance_ok ? "block_tridiagonal" : "none";
      e["seconds"] = {{"read", r.read_seconds},
                      {"build", r.build_seconds},
                      {"solve", r.solve_seconds},
                      {"covariance", r.covariance_seconds}};
    }
    if (summary->evaluated) {
      const evaluation::ReconstructionAccuracy& a = summary->accuracy;
      e["trajectory_error_rms_m"] = a.trajectory_error_rms_m;
      e["pose_nees_mean"] = a.pose_nees_mean;
      e["pose_nees_in_95_bounds"] = a.pose_nees_in_95_bounds;
      e["position_nees_mean"] = a.position_nees_mean;
      e["nees_frames"] = a.nees_frames;
    }
  }
  const mapping::MapSummary ms = map.Summary();
  j["map"] = {{"fused_points", ms.fused_points},
              {"surface_triangles", ms.surface_triangles},
              {"occupied_leaves", ms.occupied_leaves},
              {"free_leaves", ms.free_leaves},
              {"octree_bytes", ms.octree_bytes}};
  if (summary->evaluated) {
    const evaluation::ContactEvaluation& e = summary->accuracy.contacts;
    const evaluation::MapMetrics& m = summary->accuracy.map;
    nlohmann::ordered_json& a = j["accuracy"];
    a["contact_error_rms_m"] = e.error.rms;
    a["contact_error_p95_m"] = e.error.p95;
    a["surface_error_rms_m"] = m.rms_m;
    a["surface_error_p95_m"] = m.p95_m;
    a["completeness"] = m.completeness;
    a["detection_precision"] = e.precision;
    a["detection_recall"] = e.recall;
    a["trajectory_error_rms_m"] = summary->accuracy.trajectory_error_rms_m;
    a["nees_in_95_bounds"] = e.nees_in_bounds;
    a["free_voxels_inside_wall"] = m.free_inside_wall;
    a["occupied_voxels_off_wall"] = m.occupied_off_wall;
    // The tip-contact error against deflection, sweep speed and ROV speed:
    // per bin [from, to) of the variable, the count, RMS and p95.
    nlohmann::ordered_json& by = a["contact_error_by"];
    by = nlohmann::ordered_json::object();
    for (const evaluation::BinnedError& b : e.binned) {
      nlohmann::ordered_json& bins = by[b.variable];
      bins = nlohmann::ordered_json::object();
      for (std::size_t i = 0; i < b.bins.size(); ++i) {
        std::ostringstream range;  // default precision: "0.05-0.1"
        range << b.edges[i] << "-" << b.edges[i + 1];
        bins[range.str()] = {{"count", b.bins[i].count},
                             {"rms_m", b.bins[i].count ? b.bins[i].rms : NAN},
                             {"p95_m", b.bins[i].count ? b.bins[i].p95 : NAN}};
      }
    }
  }
  std::ofstream js(out + "summary.json");
  // Bytes of the log path that are not UTF-8 become U+FFFD (the file stays
  // valid JSON); UTF-8 paths are written as they are.
  js << j.dump(2, ' ', false, nlohmann::ordered_json::error_handler_t::replace) << "\n";
  if (!js) {
    summary->error = out + "summary.json: cannot write";
    return false;
  }
  js.close();

  if (options.write_report) {
    std::string report_error;
    const std::string script = config::FindScript("report.py");
    if (script.empty())
      report_error = "scripts/report.py not found (set FEELER_SCRIPTS_DIR)";
    if (!report_error.empty() ||
        !common::RunScript(script, {options.output_dir, options.log_dir},
                           out + "report.log", &report_error))
      summary->report_note = "report.html not written: " + report_error;
  }
  return true;
}

}  // namespace feeler::pipeline

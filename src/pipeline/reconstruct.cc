#include "feeler/pipeline/reconstruct.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <vector>

#include "feeler/common/run_script.h"
#include "feeler/config/resources.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/window_estimator.h"
#include "feeler/io/csv_writer.h"
#include "feeler/io/log_directory.h"
#include "feeler/io/log_source.h"
#include "feeler/io/staged_output.h"
#include "feeler/mapping/wall_map.h"
#include "pipeline/frame_pipe.h"

namespace feeler::pipeline {
namespace fs = std::filesystem;
namespace {

// cxx, cxy, cxz, cyy, cyz, czz.
constexpr int kUpperTriangle[6][2] = {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}, {2, 2}};

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// summary.json estimator.calibration: each estimated state with its marginal
// σ and prior; a state the log did not observe has value null and status
// "not observable".
nlohmann::ordered_json CalibrationJson(const std::string& states,
                                       const estimation::CalibrationResult& c) {
  nlohmann::ordered_json j;
  j["states"] = states;
  j["covariance"] = c.covariance_ok ? "ok" : c.covariance_message;
  nlohmann::ordered_json& est = j["estimates"];
  est = nlohmann::ordered_json::object();
  for (const estimation::CalibrationEstimate& e : c.estimates) {
    nlohmann::ordered_json v;
    v["status"] = e.observable ? "observed" : "not observable";
    v["value"] =
        e.observable ? nlohmann::ordered_json(e.value) : nlohmann::ordered_json();
    v["std"] = c.covariance_ok ? nlohmann::ordered_json(e.std) : nlohmann::ordered_json();
    v["model_std"] =
        c.covariance_ok ? nlohmann::ordered_json(e.model_std) : nlohmann::ordered_json();
    v["prior"] = e.prior;
    v["prior_std"] = e.prior_std;
    v["std_over_prior"] = c.covariance_ok && e.prior_std > 0
                              ? nlohmann::ordered_json(e.std / e.prior_std)
                              : nlohmann::ordered_json();
    est[e.name] = std::move(v);
  }
  return j;
}

// summary.json estimator.patches: each patch's plane n·x = d (n out of the
// wall), centroid, touched radius, contacts, and the fit's standard
// deviations of the offset at the centroid (m) and of the normal's tilt
// (rad, the larger axis).
nlohmann::ordered_json PatchesJson(const std::vector<estimation::WallPatch>& ps) {
  nlohmann::ordered_json patches = nlohmann::ordered_json::array();
  for (const estimation::WallPatch& p : ps) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> tilt(
        p.covariance.topLeftCorner<2, 2>());
    patches.push_back(
        {{"n", {p.n_W.x(), p.n_W.y(), p.n_W.z()}},
         {"d_m", p.d_m},
         {"centroid_m", {p.centroid_W.x(), p.centroid_W.y(), p.centroid_W.z()}},
         {"radius_m", p.radius_m},
         {"contacts", p.contacts},
         {"offset_std_m", std::sqrt(p.covariance(2, 2))},
         {"tilt_std_rad", std::sqrt(std::max(0.0, tilt.eigenvalues()(1)))}});
  }
  return patches;
}

// Reads the IMU, motion-capture and depth streams into `input`. False with
// `*error` when the log cannot be read; true with report->warning (and no
// IMU in `input`) when the log has fewer than two IMU samples. The mocap
// samples the outlier gate drops are counted in `*mocap_outliers`.
bool ReadEstimatorInput(const ReconstructOptions& options, EstimatorReport* report,
                        estimation::SmootherInput* input, int64_t* mocap_outliers,
                        std::string* error) {
  const auto t_read = std::chrono::steady_clock::now();
  if (!estimation::ReadSmootherInput(options.log_dir, options.topics, input, error))
    return false;
  report->read_seconds = SecondsSince(t_read);
  // The motion capture's outlier gate of --poses mocap (contact::PoseBuffer)
  // on the estimator's samples too: a dropped sample never reaches it.
  contact::PoseBuffer gate(contact::PoseBuffer::Options::FromConfig(options.config));
  size_t kept = 0;
  for (const estimation::MocapSample& m : input->mocap)
    if (gate.Push(m.stamp_ns, m.p_WM, m.q_WM)) input->mocap[kept++] = m;
  input->mocap.resize(kept);
  *mocap_outliers = gate.outliers();
  if (input->imu.size() < 2)
    report->warning = "the log has no IMU samples: poses from the motion capture";
  return true;
}

// The tip contacts localised with the motion capture: the contact factors'
// measurements (θ, ψ, instant) and the association's points. False with
// `*error` when the log cannot be read.
bool CollectContacts(const ReconstructOptions& options, EstimatorReport* report,
                     estimation::SmootherInput* input, std::string* error) {
  const auto t_contacts = std::chrono::steady_clock::now();
  LocaliseLogOptions lo;
  lo.log_dir = options.log_dir;
  lo.topics = options.topics;
  lo.config = options.config;
  lo.on_frame = [input](const contact::FrameResult& f) {
    estimation::ContactMeasurement c;
    if (estimation::ContactFromFrame(f, &c)) input->contacts.push_back(c);
  };
  LocaliseLogSummary ls;
  if (!LocaliseLog(lo, &ls)) {
    *error = ls.error;
    return false;
  }
  report->contact_pass_seconds += SecondsSince(t_contacts);
  return true;
}

// The batch smoother over the log (a first pass), or null with
// report->warning when the log has no IMU or the solve fails. False with
// `*error` only when the log cannot be read.
bool RunBatchSmoother(const ReconstructOptions& options, EstimatorReport* report,
                      std::unique_ptr<estimation::BatchSmoother>* smoother,
                      int64_t* mocap_outliers, std::string* error) {
  estimation::SmootherInput input;
  if (!ReadEstimatorInput(options, report, &input, mocap_outliers, error)) return false;
  if (input.imu.size() < 2) return true;
  if (options.patch_radius_m > 0 && !CollectContacts(options, report, &input, error))
    return false;
  estimation::BatchSmoother::Options o =
      estimation::BatchSmoother::Options::FromConfig(options.config);
  o.covariance_method =
      estimation::BatchSmoother::Options::CovarianceMethod::kBlockTridiagonal;
  if (options.patch_radius_m > 0)
    o.contact.patches.patch_radius_m = options.patch_radius_m;
  std::string invalid;
  if (!options.calibrate.empty() &&
      !o.calibration.SetStates(options.calibrate, &invalid)) {
    *error = invalid;
    return false;
  }
  if (!o.IsValid(&invalid)) {
    report->warning = "batch smoother: " + invalid + ": poses from the motion capture";
    return true;
  }
  // A patch touched along one line turns freely about it and so absorbs a
  // tip error that grows along the line, as a deflection error (stiffness)
  // or a chord rotation (encoder zero) does as the sweep loads the rod: with
  // either state its normal is held at its contacts' force direction.
  if (o.calibration.stiffness_scale || o.calibration.encoder_offset)
    o.contact.hold_line_patch_normals = true;
  // A calibration state lies along a weakly observed direction: stopping at a
  // relative cost change of 1e-4 (≈ 2 in χ² on pool_wall) can leave it about
  // its σ short (calib_wall seed 2, lever arm x 6.1 mm off at σ 2.6 mm), so
  // calibrating solves converge fully.
  if (o.calibration.Any()) o.function_tolerance = std::min(o.function_tolerance, 1e-6);
  // The lever arm from the motion capture and the IMU alone, first: in the
  // joint solve the contacts' model errors (mm, along the line-touched
  // patches' free normals) pull the poses through it (calib_wall seed 1:
  // x −5.5 ± 1.9 mm on a clean log, −0.1 ± 2.6 mm without the contacts).
  // The contact solve then holds it.
  std::vector<estimation::CalibrationEstimate> lever_estimates;
  if (o.calibration.lever_arm && !input.contacts.empty()) {
    estimation::BatchSmoother::Options lo = o;
    lo.calibration.SetStates("mocap_lever_arm", nullptr);
    estimation::SmootherInput no_contacts = input;
    no_contacts.contacts.clear();
    estimation::BatchSmoother first(lo);
    estimation::BatchSmoother::Summary fs;
    if (first.Solve(no_contacts, &fs) && fs.calibration.covariance_ok) {
      lever_estimates = fs.calibration.estimates;
      for (int a = 0; a < 3; ++a)
        o.p_BM_m[a] = lever_estimates[static_cast<size_t>(a)].value;
      o.calibration.lever_arm = false;
      report->build_seconds += fs.build_time_s;
      report->solve_seconds += fs.solve_time_s;
    }
  }
  auto s = std::make_unique<estimation::BatchSmoother>(o);
  estimation::BatchSmoother::Summary ss;
  bool ok = s->Solve(input, &ss);
  // The contacts were localised with the configured stiffness, encoder zero
  // and delay, and carry errors that the factor's first-order corrections
  // (ψ/s, θ − δθ, t − τ) do not undo: on calib_wall with stiffness_scale 1.1
  // the first pass gave 1.093 (spread 0.004 over seeds 1–8, every seed
  // short) and the contact error stayed at 1.1–1.6 mm against 1.08 clean. A
  // stiffness observed re-localises the contacts with the observed states,
  // and a second solve estimates what is left (the totals are reported).
  if (ok && options.patch_radius_m > 0 && ss.calibration.covariance_ok) {
    config::SystemConfig calibrated = options.config;
    ApplyCalibration(ss.calibration, &calibrated);
    const estimation::CalibrationResult first = ss.calibration;
    // Only a stiffness error moves the localised contacts by more than the
    // factor's linearisation holds (8 mm RMS for 10 %); an 8 ms delay adds
    // about 1 mm (1.44 against 1.08 mm), and a second pass there only
    // re-draws the noise (calib_wall seed 1: 8.2 ± 1.5 ms in one pass,
    // 5.9 ± 1.0 ms after two).
    const estimation::CalibrationEstimate* stiffness = first.Find("stiffness_scale");
    const bool again = stiffness && stiffness->observable;
    ReconstructOptions relocalise = options;
    relocalise.config = calibrated;
    estimation::SmootherInput second = input;
    second.contacts.clear();
    if (again && CollectContacts(relocalise, report, &second, error)) {
      estimation::BatchSmoother::Options o2 = o;
      o2.calibration.priors.stiffness_scale_prior = 1.0;
      o2.calibration.priors.encoder_offset_prior_rad = 0.0;
      o2.calibration.priors.time_offset_prior_s = 0.0;
      auto s2 = std::make_unique<estimation::BatchSmoother>(o2);
      estimation::BatchSmoother::Summary ss2;
      if (s2->Solve(second, &ss2) && ss2.calibration.covariance_ok) {
        report->build_seconds += ss.build_time_s;
        report->solve_seconds += ss.solve_time_s;
        // Totals against the configured values: the first pass's applied
        // correction composed with the second's estimate, σ the second's.
        const double tick = 2.0 * M_PI / options.config.motor.ticks_per_rev;
        for (estimation::CalibrationEstimate& e : ss2.calibration.estimates) {
          const estimation::CalibrationEstimate* f = first.Find(e.name);
          if (f == nullptr || !f->observable) continue;
          if (e.name == "stiffness_scale") {
            const double s1 = f->value;
            e.value *= s1;
            e.std *= s1;
            e.model_std *= s1;
          } else if (e.name == "encoder_offset_rad") {
            e.value +=
                tick * (calibrated.motor.zero_ticks - options.config.motor.zero_ticks);
          } else if (e.name == "time_offset_s") {
            e.value += f->value;
          }
          e.prior = f->prior;
          e.observable = true;
        }
        s = std::move(s2);
        ss = ss2;
        input = std::move(second);
      }
    } else if (again) {
      return false;
    }
  }
  if (!lever_estimates.empty()) {
    if (!o.calibration.Any()) ss.calibration.covariance_ok = true;
    ss.calibration.estimates.insert(ss.calibration.estimates.end(),
                                    lever_estimates.begin(), lever_estimates.end());
  }
  report->keyframes = ss.keyframes;
  report->imu_samples = ss.imu_samples;
  report->mocap_factors = ss.mocap_factors;
  report->depth_factors = ss.depth_factors;
  report->iterations = ss.iterations;
  report->initial_cost = ss.initial_cost;
  report->final_cost = ss.final_cost;
  report->converged = ss.converged;
  report->covariance_ok = ss.covariance_ok;
  report->build_seconds += ss.build_time_s;
  report->solve_seconds += ss.solve_time_s;
  report->covariance_seconds = ss.covariance_time_s;
  report->contact_factors = ss.contact_factors;
  report->contacts_unused = ss.contacts_unused;
  if (!lever_estimates.empty()) o.calibration.lever_arm = true;
  report->calibration_states = o.calibration.StatesString();
  report->calibration = ss.calibration;
  report->patch_merges = ss.patch_merges;
  if (!ok) {
    report->warning =
        "batch smoother failed (" + ss.message + "): poses from the motion capture";
    return true;
  }
  if (!ss.covariance_ok)
    report->warning = "batch smoother: no pose covariance (" + ss.message + ")";
  report->used = PoseMode::kBatch;
  report->patches = s->patches();
  *smoother = std::move(s);
  return true;
}

// The sliding window replayed over the log: the samples of the three streams
// pushed in stamp order, a Solve at every new keyframe; the poses then served
// by a BatchSmoother holding the window's keyframes (SetKeyframes). Null
// smoother with report->warning as RunBatchSmoother.
bool RunWindowReplay(const ReconstructOptions& options, EstimatorReport* report,
                     std::unique_ptr<estimation::BatchSmoother>* smoother,
                     int64_t* mocap_outliers, std::string* error) {
  estimation::SmootherInput input;
  if (!ReadEstimatorInput(options, report, &input, mocap_outliers, error)) return false;
  if (input.imu.size() < 2) return true;
  if (options.patch_radius_m > 0 && !CollectContacts(options, report, &input, error))
    return false;
  estimation::WindowEstimator::Options wo =
      estimation::WindowEstimator::Options::FromConfig(options.config);
  if (options.patch_radius_m > 0)
    wo.contact.patches.patch_radius_m = options.patch_radius_m;
  else
    wo.contact.rod.reset();
  std::string invalid;
  if (!wo.IsValid(&invalid)) {
    report->warning = "window: " + invalid + ": poses from the motion capture";
    return true;
  }
  auto by_stamp = [](const auto& a, const auto& b) { return a.stamp_ns < b.stamp_ns; };
  std::stable_sort(input.imu.begin(), input.imu.end(), by_stamp);
  std::stable_sort(input.mocap.begin(), input.mocap.end(), by_stamp);
  std::stable_sort(input.depth.begin(), input.depth.end(), by_stamp);
  const auto t_replay = std::chrono::steady_clock::now();
  estimation::WindowEstimator window(wo);
  std::map<int64_t, estimation::BatchSmoother::KeyframeEstimate> keyframes;
  std::vector<double> solve_ms;
  solve_ms.reserve(input.imu.size() / 4);
  size_t im = 0, id = 0, ic = 0;
  for (const estimation::ImuSample& s : input.imu) {
    // Everything received up to this IMU sample first.
    while (im < input.mocap.size() && input.mocap[im].stamp_ns <= s.stamp_ns)
      window.Push(input.mocap[im++]);
    while (id < input.depth.size() && input.depth[id].stamp_ns <= s.stamp_ns)
      window.Push(input.depth[id++]);
    while (ic < input.contacts.size() && input.contacts[ic].t_ns <= s.stamp_ns)
      window.Push(input.contacts[ic++]);
    window.Push(s);
    if (!window.SolveDue()) continue;
    estimation::WindowEstimator::Summary ws;
    const bool ok = window.Solve(&ws);
    if (!ok) continue;
    solve_ms.push_back(ws.total_time_s * 1e3);
    report->iterations += ws.iterations;
    if (ws.hit_cap) ++report->window_capped;
    for (int k = 0; k < window.num_keyframes(); ++k) {
      const estimation::KeyframeState st = window.keyframe(k);
      keyframes[st.stamp_ns].state = st;
    }
    // A keyframe that left the window: its last state and its covariance
    // then (smoothed by the window after it).
    for (const estimation::BatchSmoother::KeyframeEstimate& e : window.marginalized())
      if (e.pose_covariance.trace() > 0) keyframes[e.state.stamp_ns] = e;
    Eigen::Isometry3d X_WB;
    Eigen::Matrix<double, 6, 6> cov;
    int64_t stamp = 0;
    if (window.num_keyframes() > 0 && window.LatestPose(&X_WB, &cov, &stamp)) {
      const estimation::KeyframeState newest =
          window.keyframe(window.num_keyframes() - 1);
      keyframes[newest.stamp_ns].pose_covariance = cov;
    }
  }
  report->replay_seconds = SecondsSince(t_replay);
  report->window_solves = static_cast<int>(solve_ms.size());
  report->window_solve_ms = solve_ms;
  report->keyframes = static_cast<int>(keyframes.size());
  report->imu_samples = static_cast<int>(input.imu.size());
  report->mocap_factors = window.statistics().mocap_factors;
  report->depth_factors = window.statistics().depth_factors;
  report->contact_factors = window.statistics().contact_factors;
  report->contacts_unused = window.statistics().contacts_unused;
  report->patches = window.Patches();
  report->solve_seconds = 0.0;
  for (double ms : solve_ms) report->solve_seconds += ms * 1e-3;
  if (!solve_ms.empty()) {
    std::vector<double> sorted = solve_ms;
    std::sort(sorted.begin(), sorted.end());
    auto at = [&sorted](double q) {
      return sorted[std::min(
          sorted.size() - 1,
          static_cast<size_t>(q * static_cast<double>(sorted.size())))];
    };
    report->solve_ms_median = at(0.5);
    report->solve_ms_p99 = at(0.99);
    report->solve_ms_max = sorted.back();
  }
  std::vector<estimation::BatchSmoother::KeyframeEstimate> kf;
  kf.reserve(keyframes.size());
  for (auto& [stamp, e] : keyframes) kf.push_back(e);
  auto s = std::make_unique<estimation::BatchSmoother>(
      estimation::BatchSmoother::Options::FromConfig(options.config));
  if (!s->SetKeyframes(std::move(input.imu), std::move(kf))) {
    report->warning = "window: no keyframe solved: poses from the motion capture";
    return true;
  }
  report->converged = report->window_capped == 0;
  report->covariance_ok = wo.compute_covariance;
  report->used = PoseMode::kWindow;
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
    case PoseMode::kWindow:
      return "window";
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
  if (name == "window") {
    *mode = PoseMode::kWindow;
    return true;
  }
  *error = "--poses " + name + ": must be mocap, batch or window";
  return false;
}

bool CheckCalibrationStates(const std::string& states, std::string* error) {
  estimation::CalibrationOptions o;
  return o.SetStates(states, error);
}

void ApplyCalibration(const estimation::CalibrationResult& calibration,
                      config::SystemConfig* config) {
  auto observed = [&](const char* name) -> const estimation::CalibrationEstimate* {
    const estimation::CalibrationEstimate* e = calibration.Find(name);
    return e && e->observable ? e : nullptr;
  };
  if (const auto* e = observed("stiffness_scale")) {
    config::EffectSwitch& s = config->model.stiffness_scale;
    s.value = (s.enabled ? s.value : 1.0) * e->value;
    s.enabled = true;
  }
  if (const auto* e = observed("encoder_offset_rad")) {
    const double tick = 2.0 * M_PI / config->motor.ticks_per_rev;
    config->motor.zero_ticks += static_cast<int>(std::lround(e->value / tick));
  }
  if (const auto* e = observed("time_offset_s"))
    config->contact.time_offset_s += e->value;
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
  if (estimator.used == PoseMode::kWindow)
    s << " (" << estimator.window_solves << " solves, per keyframe median "
      << estimator.solve_ms_median << " ms, p99 " << estimator.solve_ms_p99 << " ms, max "
      << estimator.solve_ms_max << " ms; replay " << estimator.replay_seconds << " s)";
  if (estimator.used == PoseMode::kBatch)
    s << " (" << estimator.keyframes << " keyframes, " << estimator.iterations
      << " iterations, "
      << estimator.build_seconds + estimator.solve_seconds + estimator.covariance_seconds
      << " s; " << estimator.contact_factors << " contacts on "
      << estimator.patches.size() << " wall patches)";
  for (const estimation::CalibrationEstimate& e : estimator.calibration.estimates) {
    s << "\n  calibration " << e.name << ": ";
    if (e.observable)
      s << e.value << " ± " << e.std;
    else
      s << "not observable (σ " << e.std << " against the prior's " << e.prior_std << ")";
  }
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
      << accuracy.map.completeness * 100 << " % of the touched wall ("
      << accuracy.map.swept_completeness * 100
      << " % of the swept), free voxels inside the wall " << accuracy.map.free_inside_wall
      << "\n";
    s << "  trajectory RMS " << accuracy.trajectory_error_rms_m * 1e3
      << " mm, pose NEES mean " << accuracy.pose_nees_mean << " (6 dof), "
      << accuracy.pose_nees_in_95_bounds * 100 << " % of frames in the 95 % bounds\n";
  }
  return s.str();
}

bool Reconstruct(const ReconstructOptions& options, ReconstructSummary* summary) {
  *summary = ReconstructSummary();
  const auto t0 = std::chrono::steady_clock::now();
  // Everything is written into a staging directory and moved into
  // output_dir at the end: a failed run leaves the old outputs as they were.
  io::StagedOutput stage;
  if (!stage.Begin(options.output_dir, &summary->error)) {
    summary->output_error = true;
    return false;
  }
  const std::string out = stage.dir() + "/";
  io::CsvWriter contacts_csv, frames_csv, tum(' ');
  std::string open_error;
  if (!contacts_csv.Open(out + "contacts.csv",
                         "stamp_ns,x,y,z,cxx,cxy,cxz,cyy,cyz,czz,tap,flags",
                         &open_error) ||
      !frames_csv.Open(out + "frames.csv",
                       "stamp_ns,theta,gamma,gamma_free,sigma,contact,tap,error_m",
                       &open_error) ||
      !tum.Open(out + "trajectory.tum", "", &open_error)) {
    summary->error = stage.InTarget(open_error);
    summary->output_error = true;
    return false;
  }

  evaluation::ReconstructionEvaluator* evaluator = options.evaluator;
  summary->evaluated = evaluator != nullptr;

  summary->estimator.requested = options.poses;
  std::unique_ptr<estimation::BatchSmoother> smoother;
  int64_t estimator_mocap_outliers = 0;
  const auto t_estimation = std::chrono::steady_clock::now();
  if (options.poses == PoseMode::kBatch) {
    std::string error;
    if (!RunBatchSmoother(options, &summary->estimator, &smoother,
                          &estimator_mocap_outliers, &error)) {
      summary->error = error;
      return false;
    }
  }
  if (options.poses == PoseMode::kWindow) {
    std::string error;
    if (!RunWindowReplay(options, &summary->estimator, &smoother,
                         &estimator_mocap_outliers, &error)) {
      summary->error = error;
      return false;
    }
  }
  const double estimation_seconds = SecondsSince(t_estimation);

  mapping::WallMap map;
  mapping::WallMap::PreloadSurfaceModule();  // While the log is read.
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
  if (summary->estimator.used == PoseMode::kBatch)
    ApplyCalibration(summary->estimator.calibration, &lo.config);
  lo.progress = options.progress;
  const auto consume = [&](const contact::FrameResult& f) {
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
  // The map, the evaluation and the files take the frames in a second
  // thread while the localiser goes on.
  internal::FramePipe pipe(consume);
  lo.on_frame = [&pipe](const contact::FrameResult& f) { pipe.Push(f); };
  const bool localised = LocaliseLog(lo, &summary->localise);
  pipe.Finish();
  if (!localised) {
    summary->error = summary->localise.error;
    return false;
  }
  // With the smoother's poses the localiser gates no mocap sample: the count
  // is the estimator input's gate (summary.json mocap_outliers).
  if (smoother) summary->localise.counts.mocap_outliers = estimator_mocap_outliers;
  summary->taps = summary->localise.counts.taps;
  summary->log_seconds = summary->localise.log_seconds;
  std::string error;
  const auto t_surface = std::chrono::steady_clock::now();
  if (!map.BuildSurface(&error)) summary->report_note = "surface: " + error;
  // The evaluation reads the finished map in a second thread while the
  // files are written.
  map.Finalize();
  bool evaluation_ok = true;
  std::string evaluation_error;
  double evaluation_seconds = 0.0;
  std::thread evaluation;
  if (evaluator)
    evaluation = std::thread([&] {
      const auto t_evaluation = std::chrono::steady_clock::now();
      evaluation_ok = evaluator->Finish(map, &summary->accuracy, &evaluation_error);
      evaluation_seconds = SecondsSince(t_evaluation);
    });
  struct Join {
    std::thread& thread;
    ~Join() {
      if (thread.joinable()) thread.join();
    }
  } join_evaluation{evaluation};
  if (!map.Write(stage.dir(), &error)) {
    summary->error = stage.InTarget(error);
    summary->output_error = true;
    return false;
  }
  for (io::CsvWriter* w : {&contacts_csv, &frames_csv, &tum}) {
    if (!w->Close(&error)) {
      summary->error = stage.InTarget(error);
      summary->output_error = true;
      return false;
    }
  }
  const auto t_done = std::chrono::steady_clock::now();
  summary->processing_seconds = std::chrono::duration<double>(t_done - t0).count();
  const double surface_seconds =
      std::chrono::duration<double>(t_done - t_surface).count();
  if (evaluation.joinable()) evaluation.join();
  if (!evaluation_ok)
    summary->report_note += (summary->report_note.empty() ? "" : "; ") + evaluation_error;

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
  frames["missing_estimate"] = l.frames_missing;
  frames["ft_spikes"] = l.ft_spikes;
  frames["resets"] = l.resets;
  frames["rezeroes"] = l.rezeroes;
  j["mocap_outliers"] = l.counts.mocap_outliers;
  j["warnings"] = l.warnings;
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
                      {"covariance", r.covariance_seconds},
                      {"contact_pass", r.contact_pass_seconds}};
      e["patch_radius_m"] = options.patch_radius_m;
      e["contact_factors"] = r.contact_factors;
      e["contacts_unused"] = r.contacts_unused;
      e["patch_merges"] = r.patch_merges;
      // Each patch: plane n·x = d (n out of the wall), centroid, touched
      // radius, contacts, and the fit's standard deviations of the offset at
      // the centroid (m) and of the normal's tilt (rad, the larger axis).
      e["patches"] = PatchesJson(r.patches);
      if (r.calibration_states != "none")
        e["calibration"] = CalibrationJson(r.calibration_states, r.calibration);
    }
    if (r.used == PoseMode::kWindow) {
      e["keyframes"] = r.keyframes;
      e["imu_samples"] = r.imu_samples;
      e["mocap_factors"] = r.mocap_factors;
      e["depth_factors"] = r.depth_factors;
      e["solves"] = r.window_solves;
      e["capped_solves"] = r.window_capped;
      e["iterations"] = r.iterations;
      e["solve_ms"] = {{"median", r.solve_ms_median},
                       {"p99", r.solve_ms_p99},
                       {"max", r.solve_ms_max}};
      e["seconds"] = {{"read", r.read_seconds},
                      {"replay", r.replay_seconds},
                      {"solve", r.solve_seconds}};
      // Each solve's time (ms, µs resolution), for report.html.
      nlohmann::ordered_json each = nlohmann::ordered_json::array();
      for (double ms : r.window_solve_ms) each.push_back(std::round(ms * 1e3) * 1e-3);
      e["solve_ms_each"] = std::move(each);
      e["patches"] = PatchesJson(r.patches);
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
    a["contact_error_z_rms_m"] = e.error_z_rms;
    a["surface_error_rms_m"] = m.rms_m;
    a["surface_error_p95_m"] = m.p95_m;
    a["completeness"] = m.completeness;
    a["swept_completeness"] = m.swept_completeness;
    a["touched_area_m2"] = m.touched_area_m2;
    a["swept_area_m2"] = m.swept_area_m2;
    a["detection_precision"] = e.precision;
    a["detection_recall"] = e.recall;
    a["true_contact_frames"] = e.true_contact_frames;
    a["true_contacts_not_decoded"] = e.missed_not_decoded;
    // Over the decoded frames alone (the former definition of recall).
    a["detection_recall_decoded"] =
        e.true_positive + e.false_negative > 0
            ? double(e.true_positive) / double(e.true_positive + e.false_negative)
            : NAN;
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
  js.close();  // A full disk shows at the flush: the state is checked after it.
  if (!js) {
    summary->error = options.output_dir + "/summary.json: cannot write";
    summary->output_error = true;
    return false;
  }

  if (options.write_report) {
    std::string report_error;
    const std::string script = config::FindScript("report.py");
    if (script.empty())
      report_error = "scripts/report.py not found (set FEELER_SCRIPTS_DIR)";
    if (!report_error.empty() ||
        !common::RunScript(script, {stage.dir(), options.log_dir}, out + "report.log",
                           &report_error))
      summary->report_note = "report.html not written: " + stage.InTarget(report_error);
  }
  // The files of earlier runs that this one did not write go (report.html
  // after --no-report); summary.json is moved in last.
  if (!stage.Commit(
          {"contacts.csv", "frames.csv", "trajectory.tum", "map.pcd", "surface.ply",
           "map.bt", "summary.json", "report.html", "report.log"},
          "summary.json", &summary->error)) {
    summary->output_error = true;
    return false;
  }
  return true;
}

}  // namespace feeler::pipeline

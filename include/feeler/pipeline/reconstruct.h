// `feeler reconstruct`: a log → contacts, trajectory, fused map, surface,
// OctoMap, summary and report (issue "Offline reconstruction").
//
// Streams the log once: haptic frames are decoded and localised
// (pipeline::LocaliseLog), every frame's rod geometry carves free space and
// every contact is fused into the mapping::WallMap; memory is bounded by the
// map. Poses come from the smoothed motion capture (PoseMode::kMocap), or from
// the batch smoother (estimation::BatchSmoother: IMU, motion capture and depth
// over the whole log, a first pass before the stream) at each frame's true
// instant with its covariance, velocity and rate (PoseMode::kBatch; with
// patch_radius_m > 0 a first pass localises the tip contacts with the motion
// capture and the smoother estimates the poses jointly with wall patches made
// from them; the stream then re-localises every contact with the estimated
// poses, and the map is fused from those), or from the sliding window
// streamed over the log (PoseMode::kWindow: IMU, motion capture, depth and,
// with patch_radius_m > 0, the contacts localised with the motion capture on
// wall patches; each keyframe final when it leaves the window). A log without
// IMU falls back to the motion capture with a warning. With an evaluator
// (evaluation::ReconstructionEvaluator, for simulated logs) each result is also handed to
// it and its accuracy goes into summary.json; the reconstruction itself never reads
// ground truth.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <map>
#include <string>

#include "feeler/config/system_config.h"
#include "feeler/estimation/calibration.h"
#include "feeler/estimation/mocap_free.h"
#include "feeler/estimation/wall_patches.h"
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_source.h"
#include "feeler/pipeline/localise_log.h"

namespace feeler::pipeline {

/// Where the poses of the frames come from.
/// kFree: mocap-free, the window over IMU, depth and contacts with the motion
/// capture of the first ReconstructOptions::mocap_start_s only.
enum class PoseMode { kMocap, kBatch, kWindow, kFree };
const char* ToString(PoseMode mode);
/// "mocap", "batch", "window" or "free"; false with `*error` otherwise.
bool ParsePoseMode(const std::string& name, PoseMode* mode, std::string* error);

/// The pose estimator's run (summary.json `estimator`).
struct EstimatorReport {
  PoseMode requested = PoseMode::kMocap;
  PoseMode used = PoseMode::kMocap;
  std::string warning;  ///< Why the requested mode was not used, if it was not.
  int keyframes = 0;
  int imu_samples = 0;
  int mocap_factors = 0;
  int depth_factors = 0;
  int iterations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  bool converged = false;
  bool covariance_ok = false;
  double read_seconds = 0.0;  ///< Reading the IMU, mocap and depth streams.
  double build_seconds = 0.0;
  double solve_seconds = 0.0;
  double covariance_seconds = 0.0;
  // Contacts and wall patches in the batch smoother (patch_radius_m > 0):
  int contact_factors = 0;
  int contacts_unused = 0;
  int patch_merges = 0;
  double contact_pass_seconds = 0.0;  ///< The first localisation, for the factors.
  std::vector<estimation::WallPatch> patches;
  /// Calibration states (ReconstructOptions::calibrate): the
  /// batch's estimates; the observed ones are applied to the config of the
  /// re-localisation (ApplyCalibration).
  std::string calibration_states = "none";
  estimation::CalibrationResult calibration;
  /// Batch solves with the contacts re-localised by the calibration so far
  /// (1: the first alone); converged: the encoder zero's last correction
  /// rounded to no tick (docs/calibration.md).
  int calibration_passes = 1;
  bool calibration_converged = true;
  // Window (the log streamed through estimation::WindowEstimator, one Solve
  // per keyframe; each keyframe's pose and covariance as they were when it
  // left the window, smoothed by the keyframes after it; the ones still in
  // the window at the end as they last were):
  int window_solves = 0;
  int window_capped = 0;  ///< Solves stopped by the iteration or time cap.
  double solve_ms_median = 0.0, solve_ms_p99 = 0.0, solve_ms_max = 0.0;
  double replay_seconds = 0.0;
  /// The newest keyframe's pose covariance after the last solve, over
  /// (φ in W, p; rad², m²) (window and free).
  Eigen::Matrix<double, 6, 6> final_pose_covariance = Eigen::Matrix<double, 6, 6>::Zero();
  /// Free: the motion-capture samples after the start phase (ignored) and the
  /// walls fitted in it, held fixed after.
  int mocap_ignored = 0;
  std::vector<estimation::StartWall> free_walls;
};

struct ReconstructOptions {
  std::string log_dir;  ///< A log directory or a .bag file.
  io::BagTopics topics;
  std::string output_dir;
  PoseMode poses = PoseMode::kMocap;
  /// Batch: the wall-patch size (estimation::WallPatchMap::Options::
  /// patch_radius_m); 0 leaves the contacts out of the smoother.
  double patch_radius_m = 0.1;
  /// Batch: the calibration states estimated with the poses
  /// (estimation::CalibrationOptions::SetStates: none, all or a comma list);
  /// empty: the config's estimation.calibration.states.
  std::string calibrate;
  /// Free: the motion capture used from its first sample (s); the rest is
  /// ignored. The walls touched in it are fitted with its poses and then held
  /// fixed: it must cover a few sweeps on every wall the log touches.
  double mocap_start_s = 20.0;
  config::SystemConfig config;
  /// Optional: receives every frame and the map (not owned).
  evaluation::ReconstructionEvaluator* evaluator = nullptr;
  bool write_report = true;  ///< report.html through scripts/report.py.
  std::function<void(double)> progress;
  /// The caller ends the process after the job (the CLI): the map is kept
  /// until the exit (a static holder), not freed node by node at the end of
  /// the job.
  bool keep_map_until_exit = false;
};

struct ReconstructSummary {
  LocaliseLogSummary localise;
  EstimatorReport estimator;
  int64_t contacts = 0;
  int64_t taps = 0;
  double processing_seconds = 0.0;
  double log_seconds = 0.0;
  bool evaluated = false;  ///< An evaluator was given: `accuracy` is filled.
  evaluation::ReconstructionAccuracy accuracy;
  std::string report_note;  ///< Why no report was written, if none was.
  std::string error;
  bool output_error = false;  ///< `error` is about writing the outputs (not the input).

  std::string BriefReport() const;
};

/// False with `*error` when `states` (ReconstructOptions::calibrate) names an
/// unknown state.
bool CheckCalibrationStates(const std::string& states, std::string* error);

/// The observed calibration estimates applied to a config: stiffness_scale
/// multiplies model.stiffness_scale (switched on), encoder_offset_rad moves
/// motor.zero_ticks by the nearest whole tick, time_offset_s adds to
/// contact.time_offset_s. The lever arm needs no change (the poses come from
/// the smoother); the Mz zero is the contact filter's to track. Estimates
/// the log did not observe leave the config as it was.
void ApplyCalibration(const estimation::CalibrationResult& calibration,
                      config::SystemConfig* config);

/// False with summary->error when the log cannot be read or the output not
/// written; corrupt records are counted in the summary, never fatal. The
/// outputs are moved into output_dir only when all were written (a failed run
/// leaves its old contents); a rerun removes the outputs it did not write.
bool Reconstruct(const ReconstructOptions& options, ReconstructSummary* summary);

}  // namespace feeler::pipeline

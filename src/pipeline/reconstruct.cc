#include "feeler/pipeline/reconstruct.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <exception>
#include <filesystem>
#include <fstream>
#include <future>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <vector>

#include "feeler/common/run_script.h"
#include "feeler/config/resources.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/estimation/batch_calibration.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/window_estimator.h"
#include "feeler/evaluation/error_accumulator.h"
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

// Joins `thread` when the scope ends: an exception of this thread must not
// meet a running one.
struct JoinOnExit {
  std::thread& thread;
  ~JoinOnExit() {
    if (thread.joinable()) thread.join();
  }
};

// Mocap-free: one plane per wall in the start phase (the association by
// normal and point-to-plane gate only), a wall with at least this many
// contacts (a few sweeps), and the ROV's velocity through still water as
// Gauss–Markov of σ and τ (the along-wall motion's only bound).
constexpr double kFreeWallRadiusM = 1e3;
constexpr int kFreeMinWallContacts = 30;
// The association gate to a fixed wall: the walls are told apart by their
// normals; the distance keeps the far-off detections out. The position along
// one wall drifts while the other is followed (corner_long: σ ≈ 1 m after
// 30 s, the along-wall velocity held by the motion prior only), so the gate
// is 3σ of the distance at the newest pose's covariance (99.7 %), never less
// than 0.3 m (the fixed gate before, which lost both walls of corner_long
// within two minutes: 2500–2900 of 3200 contacts unmatched).
constexpr double kFreeWallGateM = 0.3;
constexpr double kFreeWallGateSigmas = 3.0;
constexpr double kFreeVelocityStdMS = 0.1;
constexpr double kFreeVelocityTimeS = 10.0;
constexpr double kFreeMaxSolveTimeS = 0.1;
constexpr int kFreeMaxIterations = 50;
// The contact factor's unmodelled error (its σ's constant part) in the
// mocap-free pass, in place of contact.patches.model_std_m (0.3 mm). The
// fixed-wall factor divides the distance by its σ at the state
// (FixedPlaneContactFactor: the angles' noise is an error in the variables,
// which with σ frozen turned the yaw by −7.3° in 180 s and −54° in 600 s,
// pool_wall_long seed 1). That cancels the pull only for the white error the
// factor's σ(x) describes: a constant part off the contacts' actual white
// error by Δ leaves the fraction |Δ| / σ² of it, its sign that of Δ (a log
// whose contacts carry more unmodelled white error than this gets the pull
// reversed). The value is set on the simulator, whose contacts have no such
// error; on real logs it is to be measured (the contacts' scatter beyond the
// angles'). The simulated contacts' error
// is the angles' (ψ 1.8 mrad RMS, 0.45 mm along the normal; the angle part of
// σ is 0.49 mm): with 0.3 mm (28 % of σ²) the yaw still ran to −2.3° in 180 s
// and −12.4° in 600 s (seeds 1–3 alike, one sign); with 0.01 mm and with this
// 0.05 mm (1 % of σ²) it wanders with both signs within the gyro's drift
// (600 s: −10.2 / 7.0 / −7.3 mm, 1.20 / −0.27 / −0.13°, seeds 1–3). This
// replaces the former workaround of all contact σ × 10, which held the yaw by
// taking the contacts' weight off it.
constexpr double kFreeContactModelStdM = 5e-5;

// ReconstructOptions::keep_map_until_exit: the maps kept until the process
// exits (freed by the static destructors of a normal exit; a process that
// ends with std::_Exit leaves them to the OS).
void KeepUntilExit(mapping::WallMap map) {
  static std::mutex mutex;
  static std::vector<mapping::WallMap> kept;
  const std::lock_guard<std::mutex> lock(mutex);
  kept.push_back(std::move(map));
}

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
  if (!c.covariance_method.empty()) j["covariance_method"] = c.covariance_method;
  nlohmann::ordered_json& est = j["estimates"];
  est = nlohmann::ordered_json::object();
  for (const estimation::CalibrationEstimate& e : c.estimates) {
    nlohmann::ordered_json v;
    v["status"] = e.observable ? "observed" : "not observable";
    v["source"] = e.source;
    v["value"] =
        e.observable ? nlohmann::ordered_json(e.value) : nlohmann::ordered_json();
    // The contact filter's σ does not come from the batch's covariance.
    const bool has_std = c.covariance_ok || e.source == "contact_filter";
    v["std"] = has_std ? nlohmann::ordered_json(e.std) : nlohmann::ordered_json();
    v["model_std"] =
        has_std ? nlohmann::ordered_json(e.model_std) : nlohmann::ordered_json();
    v["prior"] = e.prior;
    v["prior_std"] = e.prior_std;
    v["std_over_prior"] = has_std && e.prior_std > 0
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

// The localisation pass that places the contacts for the contact factors:
// the job's log, topics and config, the motion capture's poses.
LocaliseLogOptions ContactPassOptions(const ReconstructOptions& options) {
  LocaliseLogOptions lo;
  lo.log_dir = options.log_dir;
  lo.topics = options.topics;
  lo.config = options.config;
  return lo;
}

// The tip contacts localised with the motion capture: the contact factors'
// measurements (θ, ψ, instant) and the association's points. False with
// `*error` when the log cannot be read.
bool CollectContacts(const ReconstructOptions& options, EstimatorReport* report,
                     estimation::SmootherInput* input, std::string* error) {
  const auto t_contacts = std::chrono::steady_clock::now();
  LocaliseLogOptions lo = ContactPassOptions(options);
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
  // The contact pass (the log localised with the motion capture) runs in a
  // second thread while this one reads the IMU, motion-capture and depth
  // streams and builds their factors: the solve takes its contacts once
  // those are built (SmootherInput::pending_contacts). With self-calibration
  // the contacts are needed before (the lever-arm pass, the second pass),
  // so they are waited for first. Both passes read the log on their own.
  estimation::SmootherInput collected;
  EstimatorReport pass_report;
  std::string pass_error;
  bool pass_ok = true;
  std::exception_ptr pass_failure;
  std::thread contact_pass;
  const JoinOnExit join_contact_pass{contact_pass};
  if (options.patch_radius_m > 0)
    contact_pass = std::thread([&] {
      try {
        pass_ok = CollectContacts(options, &pass_report, &collected, &pass_error);
      } catch (...) {
        pass_failure = std::current_exception();
      }
    });
  // Joins the contact pass once; false with `*error` when it failed.
  bool pass_joined = options.patch_radius_m <= 0;
  auto join_pass = [&]() -> bool {
    if (!pass_joined) {
      pass_joined = true;
      contact_pass.join();
      report->contact_pass_seconds += pass_report.contact_pass_seconds;
    }
    if (pass_failure) std::rethrow_exception(pass_failure);
    if (!pass_ok) *error = pass_error;
    return pass_ok;
  };
  if (!ReadEstimatorInput(options, report, &input, mocap_outliers, error)) return false;
  // Without the smoother (no IMU, invalid options) the contact pass's
  // failure is still the run's: reported before the warning.
  if (input.imu.size() < 2) return join_pass();
  // A failed contact pass stops the solve when it takes the contacts
  // (thrown through BatchSmoother::Solve, caught below): its error is
  // reported without the solve run to the end first.
  struct ContactPassFailed {};
  if (!options.calibrate.empty()) {
    if (!join_pass()) return false;
    input.contacts = std::move(collected.contacts);
  } else if (options.patch_radius_m > 0) {
    input.pending_contacts = [&] {
      if (!join_pass()) throw ContactPassFailed();
      return std::move(collected.contacts);
    };
  }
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
    if (!join_pass()) return false;
    report->warning = "batch smoother: " + invalid + ": poses from the motion capture";
    return true;
  }
  // The calibrating solve (estimation::SolveCalibrating: the lever arm's own
  // pass, the contact solve and the re-localised passes), or the solve.
  std::unique_ptr<estimation::BatchSmoother> s;
  estimation::BatchSmoother::Summary ss;
  bool ok = false;
  if (!options.calibrate.empty()) {
    estimation::RelocaliseContacts relocalise;
    if (options.patch_radius_m > 0)
      relocalise = [&](const config::SystemConfig& next,
                       std::vector<estimation::ContactMeasurement>* contacts,
                       std::string* relocalise_error) {
        ReconstructOptions r = options;
        r.config = next;
        estimation::SmootherInput again;
        if (!CollectContacts(r, report, &again, relocalise_error)) return false;
        *contacts = std::move(again.contacts);
        return true;
      };
    estimation::CalibratingSolve cs;
    if (!estimation::SolveCalibrating(o, options.config, input, relocalise, &cs, error))
      return false;
    ok = cs.solved;
    s = std::move(cs.smoother);
    ss = std::move(cs.summary);
    if (cs.passes_run) {
      report->calibration_passes = cs.passes;
      report->calibration_converged = cs.converged;
      if (!cs.warning.empty()) report->warning = cs.warning;
    }
    report->build_seconds += cs.build_seconds - ss.build_time_s;
    report->solve_seconds += cs.solve_seconds - ss.solve_time_s;
    report->calibration_states = cs.states;
  } else {
    s = std::make_unique<estimation::BatchSmoother>(o);
    try {
      ok = s->Solve(input, &ss);
    } catch (const ContactPassFailed&) {
      return false;  // *error set by join_pass
    }
    report->calibration_states = o.calibration.StatesString();
  }
  input.pending_contacts = nullptr;
  if (!join_pass()) return false;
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

// The sliding window streamed over the log while the frames are localised
// with its poses. A producer thread reads the IMU, motion-capture and depth
// streams (their own LogSource) and, with contacts, localises the frames with
// the motion capture (a LocaliseLog pass) for the contact factors; each
// frame moves the window on to the IMU samples before its instant, so that
// every sample is pushed in the order of a whole-log replay (per IMU sample:
// the motion capture and depth up to its stamp, the contacts up to it, then
// the sample) with a Solve at every new keyframe. A keyframe is final when it
// leaves the window (its state and smoothed covariance, marginalized()); the
// keyframes still in the window at the end of the log are final as they last
// were. The caller's localisation asks PoseEstimateAt for each sample's pose:
// it waits until the keyframe after the instant is final and serves it as a
// BatchSmoother over the final keyframes held (SetKeyframes), dropping the
// ones before. The producer waits when kMaxHeldKeyframes are held, so memory
// stays bounded whatever the log's length.
// Mocap-free (PoseMode::kFree): the replay's motion capture ends at
// mocap_end_ns (stamps), and its contacts are these, localised in the body
// frame, instead of a contact pass with the motion capture.
struct MocapFreeInput {
  int64_t mocap_end_ns = 0;
  std::vector<estimation::ContactMeasurement> contacts_B;  // in time order
};

class WindowReplay {
 public:
  WindowReplay(const ReconstructOptions& options,
               const estimation::WindowEstimator::Options& window_options,
               std::unique_ptr<MocapFreeInput> free = nullptr)
      : options_(options),
        free_(std::move(free)),
        window_(window_options),
        gate_(contact::PoseBuffer::Options::FromConfig(options.config)),
        segment_(estimation::BatchSmoother::Options::FromConfig(options.config)),
        compute_covariance_(window_options.compute_covariance) {}
  ~WindowReplay() {
    abort_flag_.store(true, std::memory_order_relaxed);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      abort_ = true;
    }
    changed_.notify_all();
    if (thread_.joinable()) thread_.join();
  }
  WindowReplay(const WindowReplay&) = delete;
  WindowReplay& operator=(const WindowReplay&) = delete;

  // False with `*error` when the log cannot be opened or `solve_csv` (each
  // solve's time, written as the replay goes) cannot be created.
  bool Start(const std::string& solve_csv, std::string* error) {
    if (!solve_csv_.Open(solve_csv, "keyframe_stamp_ns,solve_ms,iterations,capped",
                         error))
      return false;
    source_ = io::OpenLog(options_.log_dir, options_.topics, error);
    if (!source_) return false;
    t_start_ = std::chrono::steady_clock::now();
    ReadUntilImu();
    thread_ = std::thread([this] { Run(); });
    return true;
  }

  // The pose at `t_ns` (the localisation's thread; instants non-decreasing
  // but for small steps back): as BatchSmoother::PoseEstimateAt over every
  // final keyframe.
  bool PoseEstimateAt(int64_t t_ns, contact::PoseEstimate* pose) {
    if (!free_) return WindowPoseAt(t_ns, pose);
    // Mocap-free: without the velocity, which along a wall is not observed
    // (the window's contacts were localised with the base at rest too).
    if (!WindowPoseAt(t_ns, pose)) return false;
    pose->v_WB.setZero();
    return true;
  }

  bool WindowPoseAt(int64_t t_ns, contact::PoseEstimate* pose) {
    if (segment_ok_ && t_ns >= segment_begin_ns_ && t_ns < segment_end_ns_)
      return segment_.PoseEstimateAt(t_ns, pose);
    if (t_ns < first_keyframe_ns_) return false;
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      changed_.wait(lock, [&] {
        return done_ || abort_ || final_.size() >= kMaxHeldKeyframes ||
               (!final_.empty() && final_.back().state.stamp_ns > t_ns);
      });
      if (failure_) std::rethrow_exception(failure_);
      if (done_ || abort_ || final_.back().state.stamp_ns > t_ns) break;
      // Every keyframe held is before the instant (a gap in the frames):
      // room for the producer.
      DropBefore(t_ns);
      changed_.notify_all();
    }
    segment_ok_ = false;
    if (final_.empty()) return false;
    if (first_keyframe_ns_ == std::numeric_limits<int64_t>::min())
      first_keyframe_ns_ = final_.front().state.stamp_ns;
    DropBefore(t_ns);
    const int64_t begin_ns = final_.front().state.stamp_ns;
    std::vector<estimation::ImuSample> imu(imu_.begin(), imu_.end());
    std::vector<estimation::BatchSmoother::KeyframeEstimate> kf(final_.begin(),
                                                                final_.end());
    segment_begin_ns_ = begin_ns;
    segment_end_ns_ =
        done_ ? std::numeric_limits<int64_t>::max() : final_.back().state.stamp_ns;
    lock.unlock();
    changed_.notify_all();
    segment_ok_ = segment_.SetKeyframes(std::move(imu), std::move(kf));
    return segment_ok_ && segment_.PoseEstimateAt(t_ns, pose);
  }

  // Waits for the end of the replay and fills `report` as the whole-log
  // replay did. False with `*error` when the contact pass failed or the solve
  // times could not be written; an exception of the producer thread is
  // rethrown here (or by PoseEstimateAt, if that comes first).
  bool Finish(EstimatorReport* report, int64_t* mocap_outliers, std::string* error) {
    {
      // No more poses asked for: the producer need not hold its keyframes.
      std::lock_guard<std::mutex> lock(mutex_);
      localised_ = true;
    }
    changed_.notify_all();
    if (thread_.joinable()) thread_.join();
    if (failure_) std::rethrow_exception(failure_);
    if (!error_.empty()) {
      *error = error_;
      return false;
    }
    if (!solve_csv_.Close(error)) return false;
    report->read_seconds = read_seconds_;
    report->replay_seconds = replay_seconds_;
    report->window_solves = static_cast<int>(solve_ms_.count());
    report->keyframes = static_cast<int>(keyframes_);
    report->imu_samples = static_cast<int>(imu_samples_);
    report->mocap_factors = window_.statistics().mocap_factors;
    report->depth_factors = window_.statistics().depth_factors;
    report->contact_factors = window_.statistics().contact_factors;
    report->contacts_unused = window_.statistics().contacts_unused;
    report->patches = window_.Patches();
    report->solve_seconds = solve_seconds_;
    if (solve_ms_.count() > 0) {
      // The value of rank ⌊q n⌋ (exact up to 8192 solves, then within 1/2048
      // relative: ErrorAccumulator).
      auto at = [this](double q) {
        return solve_ms_.AtRank(
            static_cast<int64_t>(q * static_cast<double>(solve_ms_.count())));
      };
      report->solve_ms_median = at(0.5);
      report->solve_ms_p99 = at(0.99);
      report->solve_ms_max = solve_ms_.max();
    }
    *mocap_outliers = gate_.outliers();
    if (keyframes_ == 0)
      report->warning = "window: no keyframe solved: frames without a pose";
    report->iterations = iterations_;
    report->window_capped = capped_;
    report->converged = capped_ == 0;
    report->covariance_ok = compute_covariance_;
    report->used = free_ ? PoseMode::kFree : PoseMode::kWindow;
    report->final_pose_covariance = final_pose_covariance_;
    report->mocap_ignored = mocap_ignored_;
    return true;
  }

 private:
  static constexpr size_t kMaxHeldKeyframes = 400;  // 40 s at 10 Hz.

  // Drops the final keyframes before the one at or before `t_ns` but two
  // (for a step back), and the IMU samples before them. Under mutex_.
  void DropBefore(int64_t t_ns) {
    size_t k = 0;
    while (k + 1 < final_.size() && final_[k + 1].state.stamp_ns <= t_ns) ++k;
    const size_t drop = k >= 2 ? k - 2 : 0;
    final_.erase(final_.begin(), final_.begin() + static_cast<std::ptrdiff_t>(drop));
    if (final_.empty()) return;
    const int64_t begin_ns = final_.front().state.stamp_ns;
    while (!imu_.empty() && imu_.front().stamp_ns < begin_ns) imu_.pop_front();
  }

  // The producer thread. An exception ends the replay: it is kept for the
  // caller's thread (failure_), never left to escape this one.
  void Run() {
    try {
      Replay();
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      failure_ = std::current_exception();
      done_ = true;
    }
    changed_.notify_all();
  }

  void Replay() {
    if (free_) {
      for (const estimation::ContactMeasurement& c : free_->contacts_B) {
        contacts_.push_back(c);
        Advance(c.t_ns);
      }
    } else if (options_.patch_radius_m > 0) {
      LocaliseLogOptions lo = ContactPassOptions(options_);
      lo.on_frame = [this](const contact::FrameResult& f) {
        estimation::ContactMeasurement c;
        if (estimation::ContactFromFrame(f, &c)) contacts_.push_back(c);
        Advance(f.sample_time_ns);
      };
      LocaliseLogSummary ls;
      if (!LocaliseLog(lo, &ls)) error_ = ls.error;
    }
    if (error_.empty()) Advance(std::numeric_limits<int64_t>::max());
    // The keyframes still in the window, as they last were.
    std::vector<estimation::BatchSmoother::KeyframeEstimate> rest;
    for (auto& [stamp, e] : pending_) rest.push_back(e);
    pending_.clear();
    Publish(&rest);
    replay_seconds_ = SecondsSince(t_start_);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done_ = true;
    }
    changed_.notify_all();
  }

  // Reads the streams up to the next IMU sample (next_imu_, have_next_imu_),
  // queueing the motion capture (through the outlier gate of --poses mocap)
  // and the depth on the way.
  void ReadUntilImu() {
    const auto t0 = std::chrono::steady_clock::now();
    have_next_imu_ = false;
    io::LogEvent e;
    while (source_->Next(&e)) {
      if (e.stream == io::LogStreamId::kImu) {
        next_imu_.stamp_ns = e.stamp_ns;
        next_imu_.w_B_rad_s = e.imu.w_B;
        next_imu_.f_B_m_s2 = e.imu.a_B;
        have_next_imu_ = true;
        break;
      }
      if (e.stream == io::LogStreamId::kMocap) {
        if (free_ && e.stamp_ns > free_->mocap_end_ns) {
          ++mocap_ignored_;
          continue;
        }
        if (!gate_.Push(e.stamp_ns, e.mocap.p_WM, e.mocap.q_WM)) continue;
        estimation::MocapSample m;
        m.stamp_ns = e.stamp_ns;
        m.p_WM = e.mocap.p_WM;
        m.q_WM = e.mocap.q_WM;
        mocap_.push_back(m);
      } else if (e.stream == io::LogStreamId::kDepth) {
        estimation::DepthSample d;
        d.stamp_ns = e.stamp_ns;
        d.depth_m = e.depth.depth_m;
        depth_.push_back(d);
      }
    }
    read_seconds_ += SecondsSince(t0);
  }

  // Pushes every IMU sample before `until_ns`, each after the motion capture,
  // depth and contacts up to its stamp, and solves at each new keyframe.
  void Advance(int64_t until_ns) {
    while (have_next_imu_ && next_imu_.stamp_ns < until_ns) {
      if (abort_flag_.load(std::memory_order_relaxed)) return;
      const estimation::ImuSample s = next_imu_;
      ReadUntilImu();  // The samples at s's stamp that follow it in the log too.
      while (!mocap_.empty() && mocap_.front().stamp_ns <= s.stamp_ns) {
        window_.Push(mocap_.front());
        mocap_.pop_front();
      }
      while (!depth_.empty() && depth_.front().stamp_ns <= s.stamp_ns) {
        window_.Push(depth_.front());
        depth_.pop_front();
      }
      while (!contacts_.empty() && contacts_.front().t_ns <= s.stamp_ns) {
        window_.Push(contacts_.front());
        contacts_.pop_front();
      }
      window_.Push(s);
      imu_pushed_.push_back(s);
      ++imu_samples_;
      if (window_.SolveDue()) Solve();
    }
  }

  void Solve() {
    estimation::WindowEstimator::Summary ws;
    if (!window_.Solve(&ws)) return;
    solve_ms_.Add(ws.total_time_s * 1e3);
    solve_seconds_ += ws.total_time_s;
    iterations_ += ws.iterations;
    if (ws.hit_cap) ++capped_;
    // µs resolution.
    const int64_t newest_ns = window_.num_keyframes() > 0
                                  ? window_.keyframe(window_.num_keyframes() - 1).stamp_ns
                                  : int64_t{-1};
    solve_csv_.Int(newest_ns)
        .Fixed(ws.total_time_s * 1e3, 3)
        .Int(ws.iterations)
        .Int(ws.hit_cap ? 1 : 0)
        .EndRow();
    for (int k = 0; k < window_.num_keyframes(); ++k) {
      const estimation::KeyframeState st = window_.keyframe(k);
      pending_[st.stamp_ns].state = st;
    }
    // A keyframe that left the window: its last state and its covariance
    // then (smoothed by the window after it).
    std::vector<estimation::BatchSmoother::KeyframeEstimate> left;
    for (const estimation::BatchSmoother::KeyframeEstimate& e : window_.marginalized()) {
      auto it = pending_.find(e.state.stamp_ns);
      if (e.pose_covariance.trace() > 0) {
        left.push_back(e);
      } else if (it != pending_.end()) {
        left.push_back(it->second);
      }
      if (it != pending_.end()) pending_.erase(it);
    }
    Eigen::Isometry3d X_WB;
    Eigen::Matrix<double, 6, 6> cov;
    int64_t stamp = 0;
    if (window_.num_keyframes() > 0 && window_.LatestPose(&X_WB, &cov, &stamp)) {
      const estimation::KeyframeState newest =
          window_.keyframe(window_.num_keyframes() - 1);
      pending_[newest.stamp_ns].pose_covariance = cov;
      final_pose_covariance_ = cov;
    }
    Publish(&left);
  }

  // Hands the final keyframes (oldest first) and the IMU samples pushed so
  // far to the localisation; waits while it holds kMaxHeldKeyframes.
  void Publish(std::vector<estimation::BatchSmoother::KeyframeEstimate>* keyframes) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait(
        lock, [&] { return abort_ || localised_ || final_.size() < kMaxHeldKeyframes; });
    if (abort_) {
      abort_flag_.store(true, std::memory_order_relaxed);
      return;
    }
    for (estimation::BatchSmoother::KeyframeEstimate& e : *keyframes) {
      if (e.state.stamp_ns <= last_final_ns_) continue;
      last_final_ns_ = e.state.stamp_ns;
      ++keyframes_;
      if (!localised_) final_.push_back(e);
    }
    if (localised_) {
      imu_pushed_.clear();
      return;
    }
    for (const estimation::ImuSample& s : imu_pushed_) imu_.push_back(s);
    imu_pushed_.clear();
    lock.unlock();
    changed_.notify_all();
  }

  const ReconstructOptions& options_;
  std::unique_ptr<MocapFreeInput> free_;  // null: not mocap-free
  int mocap_ignored_ = 0;
  Eigen::Matrix<double, 6, 6> final_pose_covariance_ =
      Eigen::Matrix<double, 6, 6>::Zero();
  estimation::WindowEstimator window_;
  contact::PoseBuffer gate_;
  std::unique_ptr<io::LogSource> source_;
  std::thread thread_;
  std::chrono::steady_clock::time_point t_start_;
  // Producer state.
  estimation::ImuSample next_imu_;
  bool have_next_imu_ = false;
  std::deque<estimation::MocapSample> mocap_;
  std::deque<estimation::DepthSample> depth_;
  std::deque<estimation::ContactMeasurement> contacts_;
  std::vector<estimation::ImuSample> imu_pushed_;  // Since the last Publish.
  std::map<int64_t, estimation::BatchSmoother::KeyframeEstimate> pending_;
  // Each solve's time (ms): the quantiles, and solve_ms.csv.
  evaluation::ErrorAccumulator solve_ms_;
  double solve_seconds_ = 0.0;
  io::CsvWriter solve_csv_;
  int iterations_ = 0, capped_ = 0;
  int64_t imu_samples_ = 0;
  double read_seconds_ = 0.0, replay_seconds_ = 0.0;
  std::string error_;
  std::atomic<bool> abort_flag_{false};
  // Shared, under mutex_.
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<estimation::BatchSmoother::KeyframeEstimate> final_;
  std::deque<estimation::ImuSample> imu_;
  int64_t keyframes_ = 0;
  int64_t last_final_ns_ = std::numeric_limits<int64_t>::min();
  bool done_ = false, abort_ = false;
  bool localised_ = false;      // Finish: the localisation is over.
  std::exception_ptr failure_;  // What ended the producer thread, if it threw.
  // The localisation's segment.
  estimation::BatchSmoother segment_;
  bool segment_ok_ = false;
  int64_t segment_begin_ns_ = 0, segment_end_ns_ = 0;
  int64_t first_keyframe_ns_ = std::numeric_limits<int64_t>::min();
  const bool compute_covariance_;
};

// Starts the window replay over the log (WindowReplay), or leaves `*replay`
// null with report->warning when the log has no IMU or the window's options
// are invalid. False with `*error` when the log cannot be read.
bool RunWindowReplay(const ReconstructOptions& options, const std::string& solve_csv,
                     EstimatorReport* report, std::unique_ptr<WindowReplay>* replay,
                     std::string* error) {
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
  {
    // Two IMU samples, else the motion capture (a log without IMU is read to
    // its end here).
    std::unique_ptr<io::LogSource> probe =
        io::OpenLog(options.log_dir, options.topics, error);
    if (!probe) return false;
    io::LogEvent e;
    int imu = 0;
    while (imu < 2 && probe->Next(&e)) imu += e.stream == io::LogStreamId::kImu;
    if (imu < 2) {
      report->warning = "the log has no IMU samples: poses from the motion capture";
      return true;
    }
  }
  auto r = std::make_unique<WindowReplay>(options, wo);
  if (!r->Start(solve_csv, error)) return false;
  *replay = std::move(r);
  return true;
}

// Mocap-free (PoseMode::kFree): the contacts localised in the body frame (the
// identity pose, the gyro's rate, the base at rest: its velocity along a wall
// is not observed); the walls touched in the first options.mocap_start_s of
// motion capture fitted with its poses; then the window replayed over IMU,
// depth, that motion capture and the contacts on those walls, held fixed.
// Leaves `*replay` null with report->warning when the log has no IMU or no
// motion capture or no wall was touched in the start phase. False with
// `*error` when the log cannot be read.
bool RunMocapFree(const ReconstructOptions& options, const std::string& solve_csv,
                  EstimatorReport* report, std::unique_ptr<WindowReplay>* replay,
                  std::string* error) {
  estimation::SmootherInput input;
  int64_t outliers = 0;
  if (!ReadEstimatorInput(options, report, &input, &outliers, error)) return false;
  if (input.imu.size() < 2) return true;  // warning set
  if (input.mocap.empty()) {
    report->warning = "mocap-free: no motion capture for the start: poses from it";
    return true;
  }
  auto by_stamp = [](const auto& a, const auto& b) { return a.stamp_ns < b.stamp_ns; };
  std::stable_sort(input.imu.begin(), input.imu.end(), by_stamp);
  std::stable_sort(input.mocap.begin(), input.mocap.end(), by_stamp);
  auto free = std::make_unique<MocapFreeInput>();
  free->mocap_end_ns =
      input.mocap.front().stamp_ns + std::llround(options.mocap_start_s * 1e9);
  size_t kept = 0;
  while (kept < input.mocap.size() && input.mocap[kept].stamp_ns <= free->mocap_end_ns)
    ++kept;
  input.mocap.resize(kept);

  const auto t_contacts = std::chrono::steady_clock::now();
  LocaliseLogOptions lo = ContactPassOptions(options);
  // In the start phase the motion capture gives the body's velocity, and the
  // contacts are localised with the drag of the ROV's motion on the rod
  // (SYSTEM.md §6, quadratic_drag): taken at rest, the taps going forward at
  // 0.08 m/s came out 1.9 mm (first wall) and 1.0 mm (second) inside the
  // wall, those going backward 0.5 mm outside, and the start walls fitted to
  // them were 1.4 mm and 2.0 mm off, the second turned by 2.8 mrad
  // (corner_dwell seed 1), biasing every later contact of a ROV at rest.
  // Afterwards the velocity is unknown: the base at rest.
  auto start_poses = std::make_shared<contact::PoseBuffer>([&] {
    contact::PoseBuffer::Options po =
        contact::PoseBuffer::Options::FromConfig(options.config);
    po.capacity = static_cast<int>(input.mocap.size()) + 1;
    return po;
  }());
  for (const estimation::MocapSample& m : input.mocap)
    start_poses->Push(m.stamp_ns, m.p_WM, m.q_WM);
  lo.pose_source = [start_poses](int64_t t_ns, contact::PoseEstimate* pose) {
    *pose = contact::PoseEstimate();  // B; the localiser adds the gyro's rate
    contact::PoseEstimate m;
    if (start_poses->size() >= 2 && t_ns <= start_poses->newest_ns() &&
        start_poses->Query(t_ns, &m) == contact::PoseBuffer::Status::kOk)
      pose->v_WB = m.q_WB.conjugate() * m.v_WB;  // in B, the pose's frame
    return true;
  };
  lo.base_velocity_known = false;  // after the start, the drag is in the push
  std::vector<estimation::ContactMeasurement>& contacts = free->contacts_B;
  lo.on_frame = [&contacts](const contact::FrameResult& f) {
    estimation::ContactMeasurement c;
    if (estimation::ContactFromFrame(f, &c)) contacts.push_back(c);
  };
  LocaliseLogSummary ls;
  if (!LocaliseLog(lo, &ls)) {
    *error = ls.error;
    return false;
  }
  report->contact_pass_seconds += SecondsSince(t_contacts);
  {
    // The body-frame contacts, beside solve_ms.csv: what the window placed.
    io::CsvWriter csv;
    const std::string path =
        std::filesystem::path(solve_csv).replace_filename("contacts_body.csv").string();
    if (!csv.Open(path, "t_ns,theta,psi,x,y,z,nx,ny,nz", error)) return false;
    for (const estimation::ContactMeasurement& c : contacts) {
      csv.Int(c.t_ns).Fixed(c.theta_rad, 6).General(c.psi_rad, 7);
      for (int a = 0; a < 3; ++a) csv.Fixed(c.p_WC[a], 6);
      for (int a = 0; a < 3; ++a) csv.Fixed(c.normal_W[a], 6);
      csv.EndRow();
    }
    if (!csv.Close(error)) return false;
  }

  estimation::WindowEstimator::Options wo =
      estimation::WindowEstimator::Options::FromConfig(options.config);
  estimation::WallPatchMap::Options walls = wo.contact.patches;
  walls.patch_radius_m = kFreeWallRadiusM;
  report->free_walls = estimation::WallsFromStart(
      contacts, input.mocap, wo.mocap_latency_s, wo.p_BM_m, walls, kFreeMinWallContacts);
  if (report->free_walls.empty()) {
    report->warning =
        "mocap-free: no wall touched in the first --mocap-start seconds: poses from "
        "the motion capture";
    return true;
  }
  for (const estimation::StartWall& w : report->free_walls)
    wo.fixed_planes.push_back({w.n_W, w.d_m, w.offset_std_m});
  wo.fixed_plane_gate_m = kFreeWallGateM;
  wo.fixed_plane_gate_sigmas = kFreeWallGateSigmas;
  wo.contact.patches.model_std_m = kFreeContactModelStdM;
  wo.velocity_gauss_markov_std_m_s = kFreeVelocityStdMS;
  wo.velocity_gauss_markov_time_s = kFreeVelocityTimeS;
  // Offline: each solve converges (the online caps are for the robot).
  wo.max_solve_time_s = kFreeMaxSolveTimeS;
  wo.max_iterations = kFreeMaxIterations;
  std::string invalid;
  if (!wo.IsValid(&invalid)) {
    report->warning = "window: " + invalid + ": poses from the motion capture";
    return true;
  }
  auto r = std::make_unique<WindowReplay>(options, wo, std::move(free));
  if (!r->Start(solve_csv, error)) return false;
  *replay = std::move(r);
  return true;
}

// summary.json estimator.mocap_free: the start phase, its walls (held fixed),
// the estimator's own σ at the end (φ_z and the position in W), and with a
// ground truth the final pose's wall-normal / along-wall / yaw errors with
// their σ (from the estimator's covariance) and one sample a minute.
nlohmann::ordered_json MocapFreeJson(const ReconstructOptions& options,
                                     const ReconstructSummary& summary) {
  const EstimatorReport& r = summary.estimator;
  nlohmann::ordered_json f;
  f["mocap_start_s"] = options.mocap_start_s;
  f["mocap_ignored"] = r.mocap_ignored;
  f["contact_factors"] = r.contact_factors;
  f["contacts_unused"] = r.contacts_unused;
  nlohmann::ordered_json walls = nlohmann::ordered_json::array();
  for (const estimation::StartWall& w : r.free_walls)
    walls.push_back({{"n", {w.n_W.x(), w.n_W.y(), w.n_W.z()}},
                     {"d_m", w.d_m},
                     {"contacts", w.contacts},
                     {"offset_std_m", w.offset_std_m},
                     {"yaw_std_rad", w.yaw_std_rad}});
  f["walls"] = std::move(walls);
  const Eigen::Matrix<double, 6, 6>& C = r.final_pose_covariance;
  f["final_position_std_m"] = {std::sqrt(std::max(0.0, C(3, 3))),
                               std::sqrt(std::max(0.0, C(4, 4))),
                               std::sqrt(std::max(0.0, C(5, 5)))};
  f["final_yaw_std_rad"] = std::sqrt(std::max(0.0, C(2, 2)));
  if (!summary.evaluated) return f;
  auto sample = [](const evaluation::PoseErrorSample& p) {
    nlohmann::ordered_json o;
    o["t_s"] = p.t_s;
    o["position_error_m"] = {p.error_W.x(), p.error_W.y(), p.error_W.z()};
    o["position_std_m"] = {p.std_W.x(), p.std_W.y(), p.std_W.z()};
    o["yaw_error_rad"] = p.yaw_error_rad;
    o["yaw_std_rad"] = p.yaw_std_rad;
    o["wall_normal"] = {p.wall_normal_W.x(), p.wall_normal_W.y(), p.wall_normal_W.z()};
    o["wall_normal_error_m"] = p.wall_normal_error_m;
    o["wall_normal_std_m"] = p.wall_normal_std_m;
    o["along_wall_error_m"] = p.along_wall_error_m;
    o["along_wall_std_m"] = p.along_wall_std_m;
    return o;
  };
  const evaluation::ReconstructionAccuracy& a = summary.accuracy;
  f["final"] = sample(a.final_pose);
  f["late_contacts"] = a.late_contacts;
  f["late_contact_wall_offset_mean_m"] = a.late_contact_offset_mean_m;
  f["late_contact_wall_offset_rms_m"] = a.late_contact_offset_rms_m;
  nlohmann::ordered_json series = nlohmann::ordered_json::array();
  for (const evaluation::PoseErrorSample& p : a.pose_series) series.push_back(sample(p));
  f["series"] = std::move(series);
  return f;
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
    case PoseMode::kFree:
      return "free";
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
  if (name == "free") {
    *mode = PoseMode::kFree;
    return true;
  }
  *error = "--poses " + name + ": must be mocap, batch or window, or free";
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
  if (estimator.used == PoseMode::kWindow || estimator.used == PoseMode::kFree)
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
    if (estimator.used == PoseMode::kFree) {
      const evaluation::PoseErrorSample& f = accuracy.final_pose;
      s << "  mocap-free, at " << f.t_s << " s: wall-normal error "
        << f.wall_normal_error_m * 1e3 << " ± " << f.wall_normal_std_m * 1e3
        << " mm, along-wall " << f.along_wall_error_m * 1e3 << " ± "
        << f.along_wall_std_m * 1e3 << " mm, x/y/z " << f.error_W.x() * 1e3 << " / "
        << f.error_W.y() * 1e3 << " / " << f.error_W.z() * 1e3 << " mm, yaw "
        << f.yaw_error_rad * 180 / M_PI << " ± " << f.yaw_std_rad * 180 / M_PI
        << " deg; last 60 s of contacts off the wall by "
        << accuracy.late_contact_offset_mean_m * 1e3 << " mm (mean), "
        << accuracy.late_contact_offset_rms_m * 1e3 << " mm RMS\n";
    }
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
  std::unique_ptr<WindowReplay> window_replay;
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
    if (!RunWindowReplay(options, out + "solve_ms.csv", &summary->estimator,
                         &window_replay, &error)) {
      summary->error = error;
      return false;
    }
  }
  if (options.poses == PoseMode::kFree) {
    std::string error;
    if (!RunMocapFree(options, out + "solve_ms.csv", &summary->estimator, &window_replay,
                      &error)) {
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
  if (window_replay) {
    // The window runs alongside: each pose once its keyframes are final.
    WindowReplay* r = window_replay.get();
    lo.pose_source = [r](int64_t t_ns, contact::PoseEstimate* pose) {
      return r->PoseEstimateAt(t_ns, pose);
    };
  }
  lo.log_dir = options.log_dir;
  lo.topics = options.topics;
  lo.config = options.config;
  if (summary->estimator.used == PoseMode::kBatch)
    ApplyCalibration(summary->estimator.calibration, &lo.config);
  lo.progress = options.progress;
  // With ft_bias_drift calibrated, the contact filter's zero on the free
  // frames: the drift it removed (estimation::TrackedFtBiasDrift). Only
  // after a calibrating batch: CalibrationResult lives in the solver module,
  // and a call into it would load Ceres on the default path (≈ 10 ms).
  const bool track_ft_bias =
      options.config.contact.track_ft_bias &&
      summary->estimator.used == PoseMode::kBatch && !options.calibrate.empty() &&
      summary->estimator.calibration.Find("ft_bias_residual_drift_N_m_s") != nullptr;
  std::vector<estimation::TrackedFtBiasSample> ft_bias_free;
  const auto consume = [&](const contact::FrameResult& f) {
    if (track_ft_bias && !f.in_contact)
      ft_bias_free.push_back(
          {f.stamp_ns, f.ft_bias, f.ft_bias_cov(0, 0), f.ft_bias_cov(1, 1)});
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
  if (track_ft_bias) {
    const config::ContactConfig& cc = lo.config.contact;
    estimation::AddTrackedFtBias(
        estimation::TrackedFtBiasDrift(
            ft_bias_free, cc.ft_bias_rate_prior_N_m_s, cc.ft_bias_rate_walk,
            lo.config.estimation.calibration.observable_std_ratio),
        &summary->estimator.calibration);
  }
  if (window_replay) {
    std::string error;
    if (!window_replay->Finish(&summary->estimator, &estimator_mocap_outliers, &error)) {
      summary->error = error;
      return false;
    }
  }
  // With the smoother's poses the localiser gates no mocap sample: the count
  // is the estimator input's gate (summary.json mocap_outliers).
  if (smoother || window_replay)
    summary->localise.counts.mocap_outliers = estimator_mocap_outliers;
  summary->taps = summary->localise.counts.taps;
  summary->log_seconds = summary->localise.log_seconds;
  std::string error;
  const auto t_surface = std::chrono::steady_clock::now();
  // The octree's finish (the free space not yet in the tree, the inner
  // nodes, the pruning) in a second thread while this one builds the
  // surface: they write disjoint parts of the map (BuildSurface reads and
  // writes the cloud's side only, Finalize the octree's). The evaluation
  // starts on the cloud, the surface and the tip path as soon as the surface
  // is built, in a third thread, and reads the octree once `octree_done` is
  // set (this thread sets it after the finish is joined; a failure on the
  // way breaks the promise, which releases the evaluation too).
  bool evaluation_ok = true;
  std::string evaluation_error;
  double evaluation_seconds = 0.0;
  std::thread evaluation;
  std::exception_ptr evaluation_failure;  // Rethrown in this thread.
  const JoinOnExit join_evaluation{evaluation};
  std::promise<void> octree_done;  // Destroyed before the join: never waits forever.
  // The evaluation's copy outlives this one.
  const std::shared_future<void> octree_final = octree_done.get_future().share();
  bool surface_built = false;
  auto start_evaluation = [&] {
    if (!evaluator) return;
    evaluation = std::thread([&, octree_final] {
      try {
        const auto t_evaluation = std::chrono::steady_clock::now();
        evaluation_ok = evaluator->Finish(map, &summary->accuracy, &evaluation_error,
                                          [&octree_final] { octree_final.wait(); });
        evaluation_seconds = SecondsSince(t_evaluation);
      } catch (...) {
        evaluation_failure = std::current_exception();
      }
    });
  };
  {
    std::exception_ptr finalize_failure;
    std::thread finalize;
    if (std::thread::hardware_concurrency() > 1)
      finalize = std::thread([&map, &finalize_failure] {
        try {
          map.Finalize();
        } catch (...) {
          finalize_failure = std::current_exception();
        }
      });
    const JoinOnExit join_finalize{finalize};
    surface_built = map.BuildSurface(&error);
    if (!surface_built) summary->report_note = "surface: " + error;
    // A surface that failed is built again by map.Write, which rewrites what
    // the evaluation reads: then the evaluation starts after the write.
    if (surface_built) start_evaluation();
    if (finalize.joinable()) finalize.join();
    if (finalize_failure) std::rethrow_exception(finalize_failure);
  }
  map.Finalize();
  octree_done.set_value();
  // The map's counts (a walk of the finished octree's leaves) and the CSV
  // files' last writes in another thread while this one writes the map's
  // files: the octree is only read from here on (Write's and Summary's syncs
  // find nothing pending), and the CSV writers are no longer used here. Not
  // when the surface failed: Write builds it again, and Summary reads it.
  // The errors are reported as before: the map's files' first, then the CSV
  // files' in their order.
  mapping::MapSummary ms;
  std::string close_error;
  const auto finish_files = [&] {
    ms = map.Summary();
    for (io::CsvWriter* w : {&contacts_csv, &frames_csv, &tum})
      if (!w->Close(&close_error)) return;
  };
  std::thread files;
  std::exception_ptr files_failure;
  {
    const JoinOnExit join_files{files};
    const bool overlap = surface_built && std::thread::hardware_concurrency() > 1;
    if (overlap)
      files = std::thread([&] {
        try {
          finish_files();
        } catch (...) {
          files_failure = std::current_exception();
        }
      });
    if (!map.Write(stage.dir(), &error)) {
      summary->error = stage.InTarget(error);
      summary->output_error = true;
      return false;
    }
    if (!surface_built) start_evaluation();
    if (!overlap) finish_files();
  }
  if (files_failure) std::rethrow_exception(files_failure);
  if (!close_error.empty()) {
    summary->error = stage.InTarget(close_error);
    summary->output_error = true;
    return false;
  }
  const auto t_done = std::chrono::steady_clock::now();
  summary->processing_seconds = std::chrono::duration<double>(t_done - t0).count();
  const double surface_seconds =
      std::chrono::duration<double>(t_done - t_surface).count();
  if (evaluation.joinable()) evaluation.join();
  if (evaluation_failure) std::rethrow_exception(evaluation_failure);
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
      if (r.calibration_states != "none") {
        e["calibration"] = CalibrationJson(r.calibration_states, r.calibration);
        e["calibration"]["passes"] = r.calibration_passes;
        e["calibration"]["converged"] = r.calibration_converged;
      }
    }
    if (r.used == PoseMode::kWindow || r.used == PoseMode::kFree) {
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
      // Each solve's time (ms, µs resolution), for report.html: a file
      // beside this one, written as the replay went.
      e["solve_ms_file"] = "solve_ms.csv";
      e["patches"] = PatchesJson(r.patches);
    }
    if (r.used == PoseMode::kFree) e["mocap_free"] = MocapFreeJson(options, *summary);
    if (summary->evaluated) {
      const evaluation::ReconstructionAccuracy& a = summary->accuracy;
      e["trajectory_error_rms_m"] = a.trajectory_error_rms_m;
      e["pose_nees_mean"] = a.pose_nees_mean;
      e["pose_nees_in_95_bounds"] = a.pose_nees_in_95_bounds;
      e["position_nees_mean"] = a.position_nees_mean;
      e["nees_frames"] = a.nees_frames;
    }
  }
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
  if (!stage.Commit({"contacts.csv", "frames.csv", "trajectory.tum", "map.pcd",
                     "surface.ply", "map.bt", "summary.json", "report.html", "report.log",
                     "solve_ms.csv", "contacts_body.csv"},
                    "summary.json", &summary->error)) {
    summary->output_error = true;
    return false;
  }
  if (options.keep_map_until_exit) KeepUntilExit(std::move(map));
  return true;
}

}  // namespace feeler::pipeline

// The online pipeline: the raw sensor streams of a running system in, the
// contacts, the wall, the pose and the map out, for a controller or a ROS node.
//
// Inputs, as they arrive (each stream in increasing stamp order): haptic frame
// strings with their receive stamps (LOG_FORMAT.md: the 45-character frame),
// motor commands, motion-capture poses, IMU samples and depth.
//
// Per haptic frame (PushHaptic, the frame path): the frame is decoded
// (sensors::HapticDecoder); each decoded sample is run through the contact
// detector and localiser (contact::ContactEstimator) with the pose at its true
// sampling instant from the motion capture (contact::PoseBuffer, interpolated
// between the two samples around it; when the instant is newer than the
// newest motion-capture sample, the newest pose moved on by its velocity, for
// at most max_extrapolation_s; the velocity over velocity_baseline_s; the
// angular rate the gyro's, when an IMU sample is within 20 ms). The latest
// contact, the wall estimate and the rod's geometry are updated at once; the contact and
// the rod sample are queued for the map, the IMU, motion-capture and depth samples for
// the window. The frame path and the other Push calls do not allocate and do not throw
// once the buffers have reached their steady size (after the decoder's zero); a full
// queue drops its oldest entries and counts them (Stats::queue_dropped).
//
// Deferred work (Solve): the queue is drained: the contacts are fused into
// the map (mapping::WallMap, free space carved along the rod of every queued
// sample), the estimator's samples pushed into the sliding window
// (estimation::WindowEstimator), which solves when a keyframe was created
// (10 Hz by default). Solve allocates (Ceres, the map's growth) and takes up
// to a few milliseconds.
//
// Threading: with Options::solve_thread false (the default) the caller runs
// the deferred work: it calls Solve() when SolveDue() (or on a timer), from
// the same thread as the Push calls; the object is then not thread-safe, and
// LatestPose() is the window's estimate as of the last Solve(). With
// solve_thread true a worker thread owned by the object runs it whenever work
// is queued (woken by the Push calls, at least every solve_period_s); the Push
// calls and the accessors may then come from one thread while the worker
// solves, and LatestPose() is the estimate after the worker's last pass.
// Solve() must not be called then.
//
// The contact path does not wait for the window: contacts are placed with the
// motion-capture pose, as a controller needs them within the frame. Each
// localised tip contact (θ, ψ at its true instant, estimation::ContactFromFrame)
// is also queued for the window, which fuses it as a contact factor on a wall
// patch: the window's pose (with its covariance) and its patches
// (WallPatches()) are outputs of their own.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/contact/contact_types.h"
#include "feeler/estimation/estimation_types.h"
#include "feeler/estimation/imu_preintegration.h"
#include "feeler/estimation/wall_patches.h"
#include "feeler/mapping/wall_map.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::pipeline {

class Online {
 public:
  struct Options {
    config::SystemConfig system;  ///< The system description (defaults of SYSTEM.md §3).
    mapping::MapOptions map;
    /// Run the sliding-window estimator (it needs the IMU; without IMU samples
    /// it never creates a keyframe and LatestPose falls back to the mocap).
    bool use_window = true;
    /// Push the localised tip contacts into the window as contact factors
    /// (its pose and wall patches fuse them); false: IMU, motion capture and
    /// depth only.
    bool window_contacts = true;
    /// LatestWindowContact: the longest time between the window's newest pose
    /// and the contact's instant (s); beyond it the contact is not placed
    /// with the window.
    double window_contact_max_age_s = 0.5;
    /// Carve the free space along the rod of every sample into the octree
    /// (≈ 3 µs per sample in Solve); contacts are mapped either way.
    bool carve_free_space = true;
    /// Longest extrapolation of the newest motion-capture pose to a haptic
    /// sample's instant (s); beyond it the sample has no pose.
    double max_extrapolation_s = 0.05;
    /// The pose's velocity (for the free rod's drag) is its difference over
    /// this span (s; 0: between the two samples around the instant).
    double velocity_baseline_s = 0.1;
    /// Entries of the queue (contacts, rod samples and the estimator's
    /// inputs) between two deferred passes (≈ 300 per second).
    int queue_capacity = 4096;
    bool solve_thread = false;     ///< See "Threading" above.
    double solve_period_s = 0.01;  ///< The worker's longest sleep.

    /// The system config; the rest at its defaults.
    static Options FromConfig(const config::SystemConfig& system);
    /// False with `*error` naming the first field out of range.
    bool IsValid(std::string* error) const;
  };

  /// The body pose with its covariance.
  struct Pose {
    bool valid = false;
    bool from_window = false;  ///< The window estimator's, else the motion capture's.
    int64_t stamp_ns = 0;      ///< The true instant it holds at.
    Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
    /// Covariance of (φ, δp): R_WB = Exp(φ) R̂_WB (φ in W, rad), p = p̂ + δp (m).
    Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
  };

  /// Counts since construction (haptic_rejected: since the last Reset).
  struct Stats {
    int64_t haptic_frames = 0;    ///< Pushed.
    int64_t haptic_rejected = 0;  ///< Refused by the decoder (any reason).
    int64_t samples = 0;          ///< Decoded samples run through the detector.
    int64_t contacts = 0;         ///< Samples in contact with a pose (localised).
    int64_t window_contacts = 0;  ///< ... of which placed with the window's pose.
    int64_t no_pose = 0;          ///< Samples without a usable pose.
    int64_t extrapolated = 0;     ///< Samples placed with an extrapolated pose.
    int64_t motor_commands = 0;
    int64_t mocap = 0, mocap_rejected = 0;  ///< Not after the previous stamp.
    int64_t imu = 0, depth = 0;
    int64_t queue_dropped = 0;  ///< Queue entries dropped when full.
    int64_t solves = 0;         ///< Window solves.
    int64_t solve_failures = 0;
    double last_solve_s = 0.0;  ///< Wall time of the last deferred pass.
    double max_solve_s = 0.0;
    double total_solve_s = 0.0;
    int64_t map_points =
        0;  ///< Fused points (updated once a second by the deferred pass).
  };

  /// Aborts on invalid options (a programmer error: check IsValid first).
  explicit Online(const Options& options);
  ~Online();
  Online(const Online&) = delete;
  Online& operator=(const Online&) = delete;

  /// One haptic frame as received (a trailing '\r' is tolerated), stamped
  /// with its receive time. Returns the number of samples it released
  /// (0 for a rejected frame or while the decoder's zero is collected; the
  /// first zeroed frame releases the held ones).
  int PushHaptic(int64_t stamp_ns, std::string_view frame);
  /// A sample decoded elsewhere (the same path from the detector on).
  void PushHapticSample(const sensors::HapticSample& sample);
  /// The motor references sent (ticks, LOG_FORMAT.md motor_cmd.csv).
  void PushMotorCommand(int64_t stamp_ns, int ticks1, int ticks2);
  /// A motion-capture pose of M in W, stamped at receive time. False when it
  /// is not after the previous one (ignored, counted).
  bool PushMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
                 const Eigen::Quaterniond& q_WM);
  /// An IMU sample (stamped at its true instant). Its rate is the body rate
  /// of the frames within 20 ms of it (the free-rod model answers a yaw-rate
  /// step faster than a mocap difference shows it), and it goes to the window.
  void PushImu(const estimation::ImuSample& sample);
  void PushDepth(int64_t stamp_ns, double depth_m);

  /// True when deferred work is waiting (caller mode; false with the worker).
  bool SolveDue() const;
  /// Runs the deferred work (see above). False when the window's solve
  /// failed (the estimate is left as it was; the map work is done anyway).
  bool Solve();

  /// The detector's state after the newest sample: in_contact, ψ, the wall
  /// estimate of §9, the rod. Valid until the next PushHaptic.
  const contact::ContactState& state() const;
  /// The newest localised contact; false before the first.
  bool LatestContact(contact::ContactPoint* out) const;
  /// Localised contacts since construction (their index + 1 is the count).
  int64_t contact_count() const;
  /// The newest localised contact placed with the window's pose instead of
  /// the motion capture's: the window's newest pose (LatestPose: the newest
  /// keyframe propagated by the IMU, as of the last deferred pass) moved to
  /// the contact's instant by the motion capture's velocity and rate, the
  /// body-frame contact of the motion-capture placement kept (point, tip,
  /// normal and covariance moved rigidly). Set by the PushHaptic that
  /// localised the contact when the window has a pose within
  /// window_contact_max_age_s of its instant (window_contact_count() then
  /// grows with contact_count()); false before the first.
  bool LatestWindowContact(contact::ContactPoint* out) const;
  int64_t window_contact_count() const;
  /// The wall estimate for the wall-following loop (distance, normal, heading).
  contact::WallEstimate Wall() const;
  /// The yaw of the pose used for the newest sample (rad); `fallback` before any.
  double yaw(double fallback) const;
  /// The pose: the window's newest keyframe propagated by the IMU when the
  /// window has one, else the newest motion-capture pose.
  Pose LatestPose() const;

  /// The window's wall patches (estimation::WindowEstimator::Patches) as of
  /// its last Solve; empty without the window. Allocates; takes the deferred
  /// state's lock.
  std::vector<estimation::WallPatch> WallPatches() const;
  /// A copy of the fused cloud (allocates; takes the map's lock).
  std::vector<mapping::FusedPoint> MapSnapshot() const;
  mapping::MapSummary MapSummary() const;
  /// Writes map.pcd, surface.ply and map.bt into `dir` (see WallMap::Write).
  bool WriteMap(const std::string& dir, std::string* error);

  Stats stats() const;
  const sensors::HapticDecoder::Stats& decoder_stats() const;
  const Options& options() const;

  /// Forgets every stream's state (a restarted publisher, time going back):
  /// a new zero, new poses, a new window; the map is kept. Allocates.
  void Reset();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace feeler::pipeline

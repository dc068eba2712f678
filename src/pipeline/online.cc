#include "feeler/pipeline/online.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "feeler/common/check.h"
#include "feeler/common/so3.h"
#include "feeler/contact/log_localiser.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/window_estimator.h"

namespace feeler::pipeline {
namespace {

contact::PoseBuffer::Options OnlinePoseOptions(const config::SystemConfig& system) {
  contact::PoseBuffer::Options o = contact::PoseBuffer::Options::FromConfig(system);
  o.half_window_s = 0.0;  // online: interpolation between the two newest samples
  return o;
}

// A gyro sample older (or newer) than this is not the rate at a frame's
// instant: two IMU periods at 100 Hz, half a mocap smoother's window.
constexpr double kGyroMaxAge_s = 0.02;

double Seconds(std::chrono::steady_clock::time_point a,
               std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// One entry of the deferred-work queue.
struct Event {
  enum Kind { kContact, kRod, kImu, kMocap, kDepth, kWindowContact } kind = kContact;
  contact::ContactPoint contact;
  estimation::ContactMeasurement measurement;  // kWindowContact
  contact::RodSample rod;
  estimation::ImuSample imu;
  estimation::MocapSample mocap;
  estimation::DepthSample depth;
};

}  // namespace

Online::Options Online::Options::FromConfig(const config::SystemConfig& system) {
  Options o;
  o.system = system;
  return o;
}

bool Online::Options::IsValid(std::string* error) const {
  if (!system.IsValid(error)) return false;
  if (!map.IsValid(error)) return false;
  if (!(max_extrapolation_s >= 0.0 && max_extrapolation_s <= 1.0)) {
    *error = "max_extrapolation_s: must be in [0, 1] s";
    return false;
  }
  if (!(velocity_baseline_s >= 0.0 && velocity_baseline_s <= 1.0)) {
    *error = "velocity_baseline_s: must be in [0, 1] s";
    return false;
  }
  if (queue_capacity < 16) {
    *error = "queue_capacity: must be >= 16";
    return false;
  }
  if (!(window_contact_max_age_s >= 0.0 && window_contact_max_age_s <= 10.0)) {
    *error = "window_contact_max_age_s: must be in [0, 10] s";
    return false;
  }
  if (!(solve_period_s > 0.0 && solve_period_s <= 1.0)) {
    *error = "solve_period_s: must be in (0, 1] s";
    return false;
  }
  if (use_window) {
    if (!estimation::WindowEstimator::Options::FromConfig(system).IsValid(error))
      return false;
  }
  return true;
}

struct Online::Impl {
  explicit Impl(const Options& o)
      : options(o),
        decoder(std::make_unique<sensors::HapticDecoder>(
            sensors::HapticDecoder::Options::FromConfig(o.system))),
        poses(OnlinePoseOptions(o.system)),
        estimator(o.system),
        map(o.map),
        queue(static_cast<size_t>(o.queue_capacity)),
        batch(static_cast<size_t>(o.queue_capacity)) {
    if (o.use_window) window = MakeWindow();
  }

  std::unique_ptr<estimation::WindowEstimator> MakeWindow() const {
    return std::make_unique<estimation::WindowEstimator>(
        estimation::WindowEstimator::Options::FromConfig(options.system));
  }

  // ---- the queue (queue_mu)
  Event* Enqueue(Event::Kind kind) {
    // Called with queue_mu held.
    if (queue_size == queue.size()) {
      queue_head = (queue_head + 1) % queue.size();
      --queue_size;
      ++counts.queue_dropped;
    }
    Event& e = queue[(queue_head + queue_size) % queue.size()];
    ++queue_size;
    e.kind = kind;
    return &e;
  }
  void Notify() {
    if (options.solve_thread) wake.notify_one();
  }

  // ---- deferred work (state_mu held)
  void Apply(const Event& e) {
    switch (e.kind) {
      case Event::kContact:
        map.AddContact(e.contact);
        break;
      case Event::kRod:
        map.AddRodSample(e.rod);
        break;
      case Event::kImu:
        if (window) window->Push(e.imu);
        break;
      case Event::kMocap:
        if (window) window->Push(e.mocap);
        break;
      case Event::kDepth:
        if (window) window->Push(e.depth);
        break;
      case Event::kWindowContact:
        if (window) window->Push(e.measurement);
        break;
    }
  }
  // Moves the queue into `batch`; returns the count.
  size_t Drain() {
    std::lock_guard<std::mutex> lock(queue_mu);
    const size_t n = queue_size;
    for (size_t i = 0; i < n; ++i) batch[i] = queue[(queue_head + i) % queue.size()];
    queue_head = (queue_head + n) % queue.size();
    queue_size = 0;
    return n;
  }
  bool RunDeferred() {
    const auto t0 = std::chrono::steady_clock::now();
    const size_t n = Drain();
    bool ok = true;
    std::lock_guard<std::mutex> lock(state_mu);
    for (size_t i = 0; i < n; ++i) Apply(batch[i]);
    if (window && window->SolveDue()) {
      estimation::WindowEstimator::Summary summary;
      ok = window->Solve(&summary);
      ++counts.solves;
      if (!ok) ++counts.solve_failures;
    }
    // The map's summary walks the octree and flushes its batched rays: once a
    // second, not on every pass.
    if (t0 - last_summary >= std::chrono::seconds(1)) {
      counts.map_points = static_cast<int64_t>(map.Summary().fused_points);
      last_summary = t0;
    }
    if (options.solve_thread) CacheWindowPose();
    const double s = Seconds(t0, std::chrono::steady_clock::now());
    counts.last_solve_s = s;
    counts.max_solve_s = std::max(counts.max_solve_s, s);
    counts.total_solve_s += s;
    return ok;
  }
  // state_mu held.
  bool WindowPose(Pose* out) const {
    if (!window) return false;
    Eigen::Isometry3d X_WB;
    Eigen::Matrix<double, 6, 6> cov;
    int64_t stamp_ns = 0;
    if (!window->LatestPose(&X_WB, &cov, &stamp_ns)) return false;
    out->valid = true;
    out->from_window = true;
    out->stamp_ns = stamp_ns;
    out->X_WB = X_WB;
    out->cov = cov;
    return true;
  }
  void CacheWindowPose() {
    Pose p;
    if (!WindowPose(&p)) return;
    std::lock_guard<std::mutex> lock(pose_mu);
    cached_pose = p;
  }

  void WorkerLoop() {
    const auto period = std::chrono::duration<double>(options.solve_period_s);
    while (true) {
      {
        std::unique_lock<std::mutex> lock(queue_mu);
        wake.wait_for(lock, period, [this] { return stop || queue_size > 0; });
        if (stop) return;
      }
      RunDeferred();
    }
  }

  // ---- the frame path
  // The pose at true time t_ns: interpolated between the two motion-capture
  // samples around it, or the newest moved on by its velocity. The velocity
  // is the difference over velocity_baseline_s (the two samples' own
  // difference carries the mocap noise: 1 mm over 10 ms is 0.14 m/s, which
  // the free-rod model's drag would see as a load).
  bool PoseAt(int64_t t_ns, contact::PoseEstimate* pose) {
    using Status = contact::PoseBuffer::Status;
    const Status status = poses.Query(t_ns, pose);
    int64_t at_ns = t_ns;
    bool extrapolate = false;
    if (status != Status::kOk) {
      if (status != Status::kNotYet || poses.size() < 2) return false;
      at_ns = poses.newest_ns();
      if ((t_ns - at_ns) * 1e-9 > options.max_extrapolation_s ||
          poses.Query(at_ns, pose) != Status::kOk)
        return false;
      extrapolate = true;
    }
    const int64_t baseline_ns = static_cast<int64_t>(options.velocity_baseline_s * 1e9);
    contact::PoseEstimate before;
    if (baseline_ns > 0 && poses.Query(at_ns - baseline_ns, &before) == Status::kOk) {
      const double dt = baseline_ns * 1e-9;
      pose->v_WB = (pose->p_WB - before.p_WB) / dt;
      pose->w_WB =
          before.q_WB *
          common::so3::Log(Eigen::Quaterniond(before.q_WB.conjugate() * pose->q_WB)) / dt;
    }
    // The body rate from the gyro when its newest sample is near t: the
    // mocap difference lags by half its baseline, and the free-rod model
    // answers a yaw-rate step within a frame or two.
    if (has_gyro && std::abs(t_ns - gyro.stamp_ns) * 1e-9 <= kGyroMaxAge_s)
      pose->w_WB = pose->q_WB * gyro.w_B_rad_s;
    if (extrapolate) {
      const double dt = (t_ns - at_ns) * 1e-9;
      pose->p_WB += pose->v_WB * dt;
      pose->q_WB =
          (common::so3::Exp(Eigen::Vector3d(pose->w_WB * dt)) * pose->q_WB).normalized();
      ++counts.extrapolated;
    }
    return true;
  }

  // The window's pose at the frame path (no wait for a solve; without its
  // covariance): the cached one with the worker, else the window's own (the
  // caller's thread).
  bool FrameWindowPose(Pose* out) {
    if (options.solve_thread) {
      std::lock_guard<std::mutex> lock(pose_mu);
      *out = cached_pose;
      return out->valid;
    }
    return window->LatestPose(&out->X_WB, nullptr, &out->stamp_ns);
  }
  // `c`, placed with the motion-capture pose `pose` at t_ns, placed again
  // with the window's: its newest pose moved to t_ns by the motion capture's
  // velocity and rate, the contact rigid with the body.
  void PlaceWithWindow(int64_t t_ns, const contact::PoseEstimate& pose,
                       const contact::ContactPoint& c) {
    Pose w;
    if (!FrameWindowPose(&w)) return;
    const double dt = (t_ns - w.stamp_ns) * 1e-9;
    if (!(std::abs(dt) <= options.window_contact_max_age_s)) return;
    Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
    X_WB.linear() = common::so3::Exp(Eigen::Vector3d(pose.w_WB * dt)).toRotationMatrix() *
                    w.X_WB.linear();
    X_WB.translation() = w.X_WB.translation() + pose.v_WB * dt;
    const Eigen::Isometry3d D = X_WB * pose.X_WB().inverse();
    const Eigen::Matrix3d R = D.linear();
    window_contact = c;
    window_contact.p_WC = D * c.p_WC;
    window_contact.p_WT = D * c.p_WT;
    window_contact.normal_W = R * c.normal_W;
    window_contact.cov_W = R * c.cov_W * R.transpose();
    ++counts.window_contacts;
  }

  void Process(const sensors::HapticSample& sample) {
    ++counts.samples;
    contact::PoseEstimate pose;
    const int64_t t_ns = estimator.SampleTime(sample.stamp_ns);
    const bool has_pose = PoseAt(t_ns, &pose);
    const contact::ContactState& st =
        has_pose ? estimator.Update(sample, pose) : estimator.UpdateWithoutPose(sample);
    if (has_pose) last_yaw = pose.yaw(), has_yaw = true;
    if (!has_pose) ++counts.no_pose;
    const bool localised = has_pose && st.in_contact;
    if (localised) {
      latest_contact = st.point;
      ++counts.contacts;
      if (window) PlaceWithWindow(t_ns, pose, st.point);
    }
    if (!localised && !(options.carve_free_space && has_pose)) return;
    // The window's contact factor (θ, ψ at the sample's true instant; the tip
    // contacts only, as estimation::ContactFromFrame).
    estimation::ContactMeasurement measurement;
    bool to_window = false;
    if (localised && window && options.window_contacts) {
      contact::FrameResult f;
      f.sample_time_ns = t_ns;
      f.pose_valid = true;
      f.in_contact = true;
      f.point = st.point;
      f.theta = st.theta;
      to_window = estimation::ContactFromFrame(f, &measurement);
    }
    std::lock_guard<std::mutex> lock(queue_mu);
    if (localised) Enqueue(Event::kContact)->contact = st.point;
    if (to_window) Enqueue(Event::kWindowContact)->measurement = measurement;
    if (options.carve_free_space && has_pose) Enqueue(Event::kRod)->rod = st.rod;
  }

  Options options;
  std::unique_ptr<sensors::HapticDecoder> decoder;
  contact::PoseBuffer poses;
  contact::ContactEstimator estimator;
  std::unique_ptr<estimation::WindowEstimator> window;  // state_mu with the worker
  mapping::WallMap map;                                 // state_mu

  // Frame-path results and counters (the Push thread).
  contact::ContactPoint latest_contact;
  contact::ContactPoint window_contact;  // latest_contact placed with the window
  double last_yaw = 0.0;
  bool has_yaw = false;
  estimation::ImuSample gyro;  // the newest IMU sample (its rate used)
  bool has_gyro = false;
  Stats counts;  // the frame path's counters (its thread), the deferred ones (state_mu)
  int64_t last_motor_ns = 0;
  int last_ticks1 = 0, last_ticks2 = 0;

  // The queue.
  mutable std::mutex queue_mu;
  std::vector<Event> queue;
  size_t queue_head = 0, queue_size = 0;
  std::vector<Event> batch;  // the deferred pass's copy (its thread only)

  // Deferred state and counters.
  mutable std::mutex state_mu;

  mutable std::mutex pose_mu;
  Pose cached_pose;                                    // the worker's last window pose
  std::chrono::steady_clock::time_point last_summary;  // state_mu

  std::condition_variable wake;
  bool stop = false;  // queue_mu
  std::thread worker;
};

Online::Online(const Options& options) {
  std::string error;
  FEELER_CHECK(options.IsValid(&error)) << "Online: invalid options: " << error;
  impl_ = std::make_unique<Impl>(options);
  if (options.solve_thread) impl_->worker = std::thread([this] { impl_->WorkerLoop(); });
}

Online::~Online() {
  if (impl_->worker.joinable()) {
    {
      std::lock_guard<std::mutex> lock(impl_->queue_mu);
      impl_->stop = true;
    }
    impl_->wake.notify_one();
    impl_->worker.join();
  }
}

int Online::PushHaptic(int64_t stamp_ns, std::string_view frame) {
  Impl& m = *impl_;
  ++m.counts.haptic_frames;
  if (m.decoder->Push(stamp_ns, frame) != sensors::FrameError::kNone) return 0;
  int released = 0;
  sensors::HapticSample sample;
  while (m.decoder->Pop(&sample)) {
    m.Process(sample);
    ++released;
  }
  if (released > 0) m.Notify();
  return released;
}

void Online::PushHapticSample(const sensors::HapticSample& sample) {
  ++impl_->counts.haptic_frames;
  impl_->Process(sample);
  impl_->Notify();
}

void Online::PushMotorCommand(int64_t stamp_ns, int ticks1, int ticks2) {
  Impl& m = *impl_;
  ++m.counts.motor_commands;
  m.last_motor_ns = stamp_ns;
  m.last_ticks1 = ticks1;
  m.last_ticks2 = ticks2;
}

bool Online::PushMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
                       const Eigen::Quaterniond& q_WM) {
  Impl& m = *impl_;
  if (!m.poses.Push(stamp_ns, p_WM, q_WM)) {
    ++m.counts.mocap_rejected;
    return false;
  }
  ++m.counts.mocap;
  if (!m.window) return true;
  estimation::MocapSample s;
  s.stamp_ns = stamp_ns;
  s.p_WM = p_WM;
  s.q_WM = q_WM;
  {
    std::lock_guard<std::mutex> lock(m.queue_mu);
    m.Enqueue(Event::kMocap)->mocap = s;
  }
  m.Notify();
  return true;
}

void Online::PushImu(const estimation::ImuSample& sample) {
  Impl& m = *impl_;
  ++m.counts.imu;
  if (sample.w_B_rad_s.allFinite()) {
    m.gyro = sample;
    m.has_gyro = true;
  }
  if (!m.window) return;
  {
    std::lock_guard<std::mutex> lock(m.queue_mu);
    m.Enqueue(Event::kImu)->imu = sample;
  }
  m.Notify();
}

void Online::PushDepth(int64_t stamp_ns, double depth_m) {
  Impl& m = *impl_;
  ++m.counts.depth;
  if (!m.window) return;
  estimation::DepthSample s;
  s.stamp_ns = stamp_ns;
  s.depth_m = depth_m;
  {
    std::lock_guard<std::mutex> lock(m.queue_mu);
    m.Enqueue(Event::kDepth)->depth = s;
  }
  m.Notify();
}

bool Online::SolveDue() const {
  const Impl& m = *impl_;
  if (m.options.solve_thread) return false;
  {
    std::lock_guard<std::mutex> lock(m.queue_mu);
    if (m.queue_size > 0) return true;
  }
  return m.window && m.window->SolveDue();
}

bool Online::Solve() {
  FEELER_CHECK(!impl_->options.solve_thread)
      << "Online::Solve: the worker thread runs the deferred work (solve_thread)";
  return impl_->RunDeferred();
}

const contact::ContactState& Online::state() const { return impl_->estimator.state(); }

bool Online::LatestContact(contact::ContactPoint* out) const {
  if (impl_->counts.contacts == 0) return false;
  *out = impl_->latest_contact;
  return true;
}

int64_t Online::contact_count() const { return impl_->counts.contacts; }

bool Online::LatestWindowContact(contact::ContactPoint* out) const {
  if (impl_->counts.window_contacts == 0) return false;
  *out = impl_->window_contact;
  return true;
}

int64_t Online::window_contact_count() const { return impl_->counts.window_contacts; }

contact::WallEstimate Online::Wall() const { return impl_->estimator.state().wall; }

double Online::yaw(double fallback) const {
  return impl_->has_yaw ? impl_->last_yaw : fallback;
}

Online::Pose Online::LatestPose() const {
  const Impl& m = *impl_;
  Pose p;
  if (m.options.solve_thread) {
    std::lock_guard<std::mutex> lock(m.pose_mu);
    if (m.cached_pose.valid) return m.cached_pose;
  } else if (m.WindowPose(&p)) {
    return p;
  }
  // The newest motion-capture pose.
  const int64_t newest_ns = m.poses.newest_ns();
  contact::PoseEstimate e;
  if (m.poses.size() < 2 ||
      m.poses.Query(newest_ns, &e) != contact::PoseBuffer::Status::kOk)
    return p;
  p.valid = true;
  p.stamp_ns = newest_ns;
  p.X_WB = e.X_WB();
  const Eigen::Matrix3d R_WB = e.q_WB.toRotationMatrix();
  p.cov.setZero();
  p.cov.topLeftCorner<3, 3>() = R_WB * e.cov_rot * R_WB.transpose();  // δ in B → φ in W
  p.cov.bottomRightCorner<3, 3>() = e.cov_p;
  return p;
}

std::vector<estimation::WallPatch> Online::WallPatches() const {
  std::lock_guard<std::mutex> lock(impl_->state_mu);
  if (!impl_->window) return {};
  return impl_->window->Patches();
}

std::vector<mapping::FusedPoint> Online::MapSnapshot() const {
  std::lock_guard<std::mutex> lock(impl_->state_mu);
  return impl_->map.FusedPoints();
}

mapping::MapSummary Online::MapSummary() const {
  std::lock_guard<std::mutex> lock(impl_->state_mu);
  return impl_->map.Summary();
}

bool Online::WriteMap(const std::string& dir, std::string* error) {
  std::lock_guard<std::mutex> lock(impl_->state_mu);
  return impl_->map.Write(dir, error);
}

Online::Stats Online::stats() const {
  // The frame path's fields are written by the caller's thread (this one),
  // the deferred ones under state_mu.
  std::lock_guard<std::mutex> lock(impl_->state_mu);
  Stats s = impl_->counts;
  s.haptic_rejected = impl_->decoder->stats().rejected;
  return s;
}

const sensors::HapticDecoder::Stats& Online::decoder_stats() const {
  return impl_->decoder->stats();
}

const Online::Options& Online::options() const { return impl_->options; }

void Online::Reset() {
  Impl& m = *impl_;
  m.decoder = std::make_unique<sensors::HapticDecoder>(
      sensors::HapticDecoder::Options::FromConfig(m.options.system));
  m.poses.Clear();
  m.estimator.Reset();
  m.has_yaw = false;
  {
    // Queued estimator inputs belong to the old streams; map entries stay.
    std::lock_guard<std::mutex> qlock(m.queue_mu);
    size_t kept = 0;
    for (size_t i = 0; i < m.queue_size; ++i) {
      const Event& e = m.queue[(m.queue_head + i) % m.queue.size()];
      if (e.kind == Event::kContact || e.kind == Event::kRod)
        m.queue[(m.queue_head + kept++) % m.queue.size()] = e;
    }
    m.queue_size = kept;
  }
  std::lock_guard<std::mutex> lock(m.state_mu);
  if (m.window) m.window = m.MakeWindow();
  std::lock_guard<std::mutex> plock(m.pose_mu);
  m.cached_pose = Pose();
}

}  // namespace feeler::pipeline

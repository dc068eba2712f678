#include "feeler/pipeline/simulate_scenario.h"

#include <algorithm>
#include <cstdint>

#include "feeler/contact/contact_estimator.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/control/wall_follower.h"
#include "feeler/sensors/haptic_decoder.h"

namespace feeler::pipeline {
namespace {

contact::PoseBuffer::Options OnlinePoseOptions(const config::SystemConfig& system) {
  contact::PoseBuffer::Options o = contact::PoseBuffer::Options::FromConfig(system);
  o.half_window_s = 0.0;  // online: the newest pose, no smoothing window
  return o;
}

}  // namespace

struct WallFollowingLoop::Impl {
  Impl(sim::Simulator* s)
      : sim(s),
        decoder(sensors::HapticDecoder::Options::FromConfig(s->system())),
        estimator(s->system()),
        follower(s->scenario().motion.wall_follow, s->initial_theta_ref_rad()),
        poses(OnlinePoseOptions(s->system())),
        frame_period_s(1.0 / s->system().sensors.ft.rate_hz),
        start_yaw_rad(s->scenario().start.yaw_rad) {}

  void Command() {
    sim::ExternalCommand c;
    c.nu_ref_B = follower.command().nu_ref_B;
    c.theta_ref_rad = follower.command().theta_ref;
    sim->SetCommand(c);
  }

  sim::Simulator* sim;
  sensors::HapticDecoder decoder;
  contact::ContactEstimator estimator;
  control::WallFollower follower;
  contact::PoseBuffer poses;  // the latest mocap, as received
  double frame_period_s;
  double start_yaw_rad;
  int64_t last_control_ns = INT64_MIN;  // the sample of the last control step
  Eigen::Vector3d gyro_B = Eigen::Vector3d::Zero();  // the newest gyro sample
  bool has_gyro = false;
};

WallFollowingLoop::WallFollowingLoop(sim::Simulator* simulator)
    : impl_(std::make_unique<Impl>(simulator)) {
  simulator->AddListener(this);
  impl_->Command();
}

WallFollowingLoop::~WallFollowingLoop() = default;

void WallFollowingLoop::OnHaptic(int64_t stamp_ns, const char* frame,
                                 const sim::AntennaTruth& /*truth*/) {
  Impl& m = *impl_;
  m.decoder.Push(stamp_ns, frame);
  // Every decoded sample goes through the estimator, in order; the controller
  // acts once, on the newest: samples the decoder held back (until its zero
  // was known) are history, and a command integrated over each of them would
  // jump by the whole backlog at once.
  sensors::HapticSample sample;
  bool decoded = false;
  double yaw = m.start_yaw_rad;
  while (m.decoder.Pop(&sample)) {
    contact::PoseEstimate pose;
    const bool has_pose =
        m.poses.Query(m.poses.newest_ns(), &pose) == contact::PoseBuffer::Status::kOk;
    if (has_pose && m.has_gyro) pose.w_WB = pose.q_WB * m.gyro_B;
    if (has_pose)
      m.estimator.Update(sample, pose);
    else
      m.estimator.UpdateWithoutPose(sample);
    yaw = has_pose ? pose.yaw() : m.start_yaw_rad;
    decoded = true;
  }
  if (!decoded) return;
  // The time since the last control step, from the frame stamps (the first
  // step: one frame period).
  const double dt = m.last_control_ns == INT64_MIN
                        ? m.frame_period_s
                        : std::clamp((sample.stamp_ns - m.last_control_ns) * 1e-9, 0.0,
                                     10.0 * m.frame_period_s);
  m.last_control_ns = sample.stamp_ns;
  m.follower.Update(m.estimator.state(), yaw, dt);
  m.Command();
}

void WallFollowingLoop::OnMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
                                const Eigen::Quaterniond& q_WM) {
  impl_->poses.Push(stamp_ns, p_WM, q_WM);
}

void WallFollowingLoop::OnImu(int64_t /*stamp_ns*/, const Eigen::Vector3d& w_B,
                              const Eigen::Vector3d& /*f_B*/) {
  if (!w_B.allFinite()) return;
  impl_->gyro_B = w_B;
  impl_->has_gyro = true;
}

bool WallFollowingLoop::wall_found() const { return impl_->follower.wall_found(); }

bool SimulateScenario(const sim::Scenario& scenario, const config::SystemConfig& system,
                      const sim::SimulationOptions& options,
                      sim::SimulationSummary* summary) {
  *summary = sim::SimulationSummary();
  std::unique_ptr<sim::Simulator> simulator =
      sim::Simulator::Create(scenario, system, options.scenario_dir, &summary->error);
  if (!simulator) return false;
  std::unique_ptr<WallFollowingLoop> loop;
  if (simulator->externally_commanded())
    loop = std::make_unique<WallFollowingLoop>(simulator.get());
  return sim::RecordLog(simulator.get(), options, summary);
}

}  // namespace feeler::pipeline

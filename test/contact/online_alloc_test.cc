// The online path allocates nothing in steady state: the global allocation
// functions of this test executable count their calls (they forward to
// malloc/free, so every other test is unaffected).
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>

#include "common/scenario_run.h"
#include "feeler/config/system_config.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/contact/pose_buffer.h"
#include "feeler/control/wall_follower.h"
#include "feeler/pipeline/online.h"
#include "feeler/sensors/haptic_decoder.h"
#include "feeler/sim/simulator.h"
#include "pipeline/online_feeder.h"

namespace {
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace feeler::contact {
namespace {

TEST(ContactEstimatorOnline, UpdateDoesNotAllocateInSteadyState) {
  config::SystemConfig c;
  const long at_start = g_allocations.load();
  ContactEstimator estimator(c);
  ASSERT_GT(g_allocations.load() - at_start, 0);  // the counter sees the constructor's
  PoseEstimate pose;
  pose.p_WB = Eigen::Vector3d(0.5, 0.0, -0.5);
  pose.cov_p = Eigen::Matrix3d::Identity() * 1e-6;
  pose.cov_rot = Eigen::Matrix3d::Identity() * 4e-6;
  pose.v_WB = Eigen::Vector3d(0.0, 0.08, 0.0);
  // A sweep with a tap every 2 s: free, onset, loaded, release, free.
  auto sample = [](int k) {
    sensors::HapticSample s;
    const double t = k / 77.0;
    s.stamp_ns = static_cast<int64_t>(t * 1e9);
    s.theta1 = -0.8 + 0.25 * std::sin(2 * M_PI * t / 2.0);
    const double push = std::max(0.0, -0.9 - s.theta1);  // past the wall at θ = −0.9
    s.wrench_A[5] = 0.552 * push;
    s.wrench_A[1] = s.wrench_A[5] / 0.491;
    return s;
  };
  int contacts = 0;
  for (int k = 0; k < 500; ++k) contacts += estimator.Update(sample(k), pose).in_contact;
  ASSERT_GT(contacts, 20);  // the warm-up saw taps and the wall estimate
  const long before = g_allocations.load();
  for (int k = 500; k < 3000; ++k)
    contacts += estimator.Update(sample(k), pose).in_contact;
  EXPECT_EQ(g_allocations.load() - before, 0);
}

}  // namespace
}  // namespace feeler::contact

namespace feeler {
namespace {

// The whole online chain of a controller, fed by the simulator's own frames
// and motion capture in the closed wall-following loop: decoder → pose
// buffer → contact estimator → wall follower → commands. Allocations are
// counted around the chain's calls only (the simulator is not the online path).
class CountingChain : public sim::SimulationListener {
 public:
  explicit CountingChain(sim::Simulator* s)
      : sim_(s),
        decoder_(sensors::HapticDecoder::Options::FromConfig(s->system())),
        poses_(PoseOptions(s->system())),
        estimator_(s->system()),
        follower_(s->scenario().motion.wall_follow, s->initial_theta_ref_rad()),
        period_s_(1.0 / s->system().sensors.ft.rate_hz) {
    Command();
  }
  void OnHaptic(int64_t stamp_ns, const char* frame, const sim::AntennaTruth&) override {
    const long before = g_allocations.load();
    decoder_.Push(stamp_ns, frame);
    sensors::HapticSample sample;
    while (decoder_.Pop(&sample)) {
      contact::PoseEstimate pose;
      const bool has_pose =
          poses_.Query(poses_.newest_ns(), &pose) == contact::PoseBuffer::Status::kOk;
      const contact::ContactState& cs = has_pose ? estimator_.Update(sample, pose)
                                                 : estimator_.UpdateWithoutPose(sample);
      follower_.Update(cs, has_pose ? pose.yaw() : 0.0, period_s_);
      contacts += cs.in_contact;
      ++samples;
    }
    Command();
    if (stamp_ns > sim::kLogEpochNs + 5'000'000'000)
      allocations += g_allocations - before;
  }
  void OnMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
               const Eigen::Quaterniond& q_WM) override {
    const long before = g_allocations.load();
    poses_.Push(stamp_ns, p_WM, q_WM);
    if (stamp_ns > sim::kLogEpochNs + 5'000'000'000)
      allocations += g_allocations - before;
  }
  bool wall_found() const { return follower_.wall_found(); }

  long allocations = 0;
  int samples = 0, contacts = 0;

 private:
  static contact::PoseBuffer::Options PoseOptions(const config::SystemConfig& c) {
    contact::PoseBuffer::Options o = contact::PoseBuffer::Options::FromConfig(c);
    o.half_window_s = 0.0;
    return o;
  }
  void Command() {
    sim::ExternalCommand c;
    c.nu_ref_B = follower_.command().nu_ref_B;
    c.theta_ref_rad = follower_.command().theta_ref;
    sim_->SetCommand(c);
  }
  sim::Simulator* sim_;
  sensors::HapticDecoder decoder_;
  contact::PoseBuffer poses_;
  contact::ContactEstimator estimator_;
  control::WallFollower follower_;
  double period_s_;
};

TEST(OnlineChain, DecoderPosesEstimatorAndFollowerDoNotAllocateInSteadyState) {
  sim::Scenario sc;
  config::SystemConfig sys;
  std::string error;
  ASSERT_TRUE(sim::LoadScenario(testing::ScenarioPath("wall_follow"), {"duration_s=25"},
                                &sc, &sys, &error))
      << error;
  auto simulator = sim::Simulator::Create(sc, sys, "", &error);
  ASSERT_NE(simulator, nullptr) << error;
  CountingChain chain(simulator.get());
  simulator->AddListener(&chain);
  while (simulator->Step()) {
  }
  ASSERT_TRUE(simulator->error().empty()) << simulator->error();
  // The loop ran: ≈ 77 Hz for 25 s, the wall found and touched most of the time.
  EXPECT_GT(chain.samples, 1800);
  EXPECT_TRUE(chain.wall_found());
  EXPECT_GT(chain.contacts, chain.samples / 2);
  EXPECT_EQ(chain.allocations, 0);
}

}  // namespace
}  // namespace feeler

namespace feeler::pipeline {
namespace {

// The online object's per-frame path (every Push: haptic frames, motor,
// mocap, IMU, depth) in steady state, on pool_wall with the window and the
// map running: the deferred work (Solve) is outside the count.
TEST(OnlineAllocation, PushCallsDoNotAllocateInSteadyState) {
  sim::Scenario sc;
  config::SystemConfig sys;
  std::string error;
  ASSERT_TRUE(sim::LoadScenario(testing::ScenarioPath("pool_wall"), {"duration_s=20"},
                                &sc, &sys, &error))
      << error;
  auto simulator = sim::Simulator::Create(sc, sys, "", &error);
  ASSERT_NE(simulator, nullptr) << error;
  Online::Options options = Online::Options::FromConfig(sys);
  Online online(options);
  testing::OnlineFeeder feeder(&online);
  long allocations = 0, counted_calls = 0, before = 0;
  bool steady = false;
  feeder.bracket = [&](bool start) {
    if (!steady) return;
    if (start) {
      before = g_allocations.load();
    } else {
      allocations += g_allocations.load() - before;
      ++counted_calls;
    }
  };
  simulator->AddListener(&feeder);
  while (simulator->Step()) {
    // Steady state after 5 s: the zero, the window's first keyframes and
    // marginalizations, the pose buffer full.
    steady = feeder.true_stamp_ns > sim::kLogEpochNs + 5'000'000'000;
  }
  ASSERT_TRUE(simulator->error().empty()) << simulator->error();
  const Online::Stats s = online.stats();
  EXPECT_GT(s.contacts, 100);      // the taps were localised
  EXPECT_GT(s.solves, 100);        // and the window solved at 10 Hz
  EXPECT_GT(counted_calls, 4000);  // ≈ 350 calls per second for 15 s
  EXPECT_EQ(allocations, 0);
}

}  // namespace
}  // namespace feeler::pipeline

// The wall estimate of the contact estimator forgets in seconds, whatever the
// frame rate.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "feeler/config/system_config.h"
#include "feeler/contact/contact_estimator.h"

namespace feeler::contact {
namespace {

// One long contact (a steady moment from t = 1 s) against a wall whose normal
// is +y_W; at t = 10 s the ROV (and with it the contact point) steps 0.1 m
// along the normal. The wall distance then relaxes from the step back to its
// value before, as exp(−t/wall_memory_s). Returns the fraction of the step
// left wall_memory_s after it.
double FractionLeftAfterOneMemory(double rate_hz) {
  config::SystemConfig c;
  c.sensors.ft.rate_hz = rate_hz;
  c.contact.wall_memory_s = 2.0;
  ContactEstimator estimator(c);
  PoseEstimate pose;
  pose.p_WB = Eigen::Vector3d(0.5, 0.0, -0.5);
  const double step_m = 0.1;
  double before = NAN;
  for (int k = 0;; ++k) {
    const double t = k / rate_hz;
    sensors::HapticSample s;
    s.stamp_ns = static_cast<int64_t>(std::llround(t * 1e9));
    s.theta1 = 0.0;
    s.wrench_A[5] = t >= 1.0 ? 0.05 : 0.0;
    s.wrench_A[1] = s.wrench_A[5] / 0.491;
    if (t >= 10.0) pose.p_WB.y() = step_m;
    const ContactState& st = estimator.Update(s, pose);
    if (t > 1.5) EXPECT_TRUE(st.in_contact) << "t " << t;
    if (!st.wall.valid) continue;
    EXPECT_NEAR(st.wall.normal_W.y(), 1.0, 1e-9);
    if (t < 10.0) before = st.wall.distance_m;
    if (t >= 10.0 + c.contact.wall_memory_s)
      return (st.wall.distance_m - before) / step_m;
  }
}

TEST(ContactEstimator, WallMemoryIsInSecondsAtAnyFrameRate) {
  // The fraction left is exp(−1) = 0.368 up to the sampling of the step and
  // of the read-out (one frame, 13 ms of a 2 s memory: < 0.3 %). Forgetting
  // by a fixed 1/77 s per sample would leave exp(−200/77) = 0.074 at 200 Hz.
  const double at_77 = FractionLeftAfterOneMemory(77.0);
  const double at_200 = FractionLeftAfterOneMemory(200.0);
  std::printf(
      "fraction of a step left after wall_memory_s: %.4f at 77 Hz, %.4f at "
      "200 Hz\n",
      at_77, at_200);
  EXPECT_NEAR(at_77, std::exp(-1.0), 0.01);
  EXPECT_NEAR(at_200, std::exp(-1.0), 0.01);
  EXPECT_NEAR(at_77, at_200, 0.01);
}

}  // namespace
}  // namespace feeler::contact

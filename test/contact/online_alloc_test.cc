// The online path allocates nothing in steady state: the global allocation
// functions of this test executable count their calls (they forward to
// malloc/free, so every other test is unaffected).
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>

#include "feeler/config/system_config.h"
#include "feeler/contact/contact_estimator.h"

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

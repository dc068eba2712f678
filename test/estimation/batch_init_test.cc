// The batch smoother's construction helpers (src/estimation/batch_init.h).
#include "../../src/estimation/batch_init.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <random>
#include <vector>

namespace feeler::estimation::internal {
namespace {

// 100 Hz samples with a 0.1 ms jitter and two samples sharing a stamp (a
// duplicated message), random rates and forces.
std::vector<ImuSample> RandomImu() {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  std::uniform_int_distribution<int64_t> jitter(-100000, 100000);
  std::vector<ImuSample> imu;
  for (int i = 0; i < 60; ++i) {
    ImuSample s;
    s.stamp_ns = 1000000000 + 10000000 * static_cast<int64_t>(i) + (i ? jitter(rng) : 0);
    s.w_B_rad_s = 0.5 * Eigen::Vector3d(n(rng), n(rng), n(rng));
    s.f_B_m_s2 = Eigen::Vector3d(n(rng), n(rng), 9.81 + n(rng));
    imu.push_back(s);
    if (i == 23) imu.push_back(s);
  }
  return imu;
}

void ExpectSame(const ImuPreintegration& a, const ImuPreintegration& b) {
  // Bit for bit: the same steps in the same order.
  EXPECT_EQ(a.dt_s(), b.dt_s());
  EXPECT_TRUE(a.delta_R() == b.delta_R());
  EXPECT_TRUE(a.delta_v() == b.delta_v());
  EXPECT_TRUE(a.delta_p() == b.delta_p());
  EXPECT_TRUE(a.dR_dbg() == b.dR_dbg());
  EXPECT_TRUE(a.dv_dbg() == b.dv_dbg());
  EXPECT_TRUE(a.dv_dba() == b.dv_dba());
  EXPECT_TRUE(a.dp_dbg() == b.dp_dbg());
  EXPECT_TRUE(a.dp_dba() == b.dp_dba());
}

TEST(PreintegrationToSample, EqualsIntegratingFromTheKeyframeBitForBit) {
  const std::vector<ImuSample> imu = RandomImu();
  const ImuNoise noise;
  PreintegrationToSample incremental(imu, noise);
  ImuPreintegration scratch(noise, ImuBias());
  // Keyframes at samples 0, 10 and 20 (the duplicate stamp lies in the
  // third); instants at the keyframe, between samples, on samples, on the
  // duplicate, and one before the previous instant (out of order).
  struct Query {
    size_t keyframe;
    size_t keyframe_sample;
    int64_t offset_ns;  // from the keyframe's stamp
  };
  const Query queries[] = {{0, 0, 0},         {0, 0, 2500000},   {0, 0, 10000000},
                           {0, 0, 37000000},  {0, 0, 37000001},  {0, 0, 95000000},
                           {0, 0, 41000000},  {1, 10, 0},        {1, 10, 5000000},
                           {1, 10, 99999999}, {2, 20, 30000000}, {2, 20, 31000000},
                           {2, 20, 45000000}};
  int compared = 0;
  for (const Query& q : queries) {
    const int64_t t_k = imu[q.keyframe_sample].stamp_ns;
    const int64_t t = t_k + q.offset_ns;
    scratch.Reset(ImuBias(), false);
    if (t > t_k) scratch.IntegrateSamples(imu, t_k, t);
    SCOPED_TRACE(::testing::Message()
                 << "keyframe " << q.keyframe << " +" << q.offset_ns);
    ExpectSame(incremental.To(q.keyframe, t_k, t), scratch);
    ++compared;
  }
  EXPECT_EQ(compared, 13);
}

TEST(PreintegrationToSample, ReturnsAnEmptyPreintegrationAtTheKeyframe) {
  const std::vector<ImuSample> imu = RandomImu();
  PreintegrationToSample incremental(imu, ImuNoise());
  incremental.To(0, imu[0].stamp_ns, imu[5].stamp_ns);
  const ImuPreintegration& at = incremental.To(3, imu[30].stamp_ns, imu[30].stamp_ns);
  EXPECT_EQ(at.dt_s(), 0.0);
  EXPECT_TRUE(at.delta_R() == Eigen::Matrix3d::Identity());
  EXPECT_TRUE(at.delta_p() == Eigen::Vector3d::Zero());
}

}  // namespace
}  // namespace feeler::estimation::internal

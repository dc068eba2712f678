// The batch smoother's problem construction helpers (src-private): the
// pose-only preintegration from a keyframe to each of its measurements.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "feeler/estimation/estimation_types.h"
#include "feeler/estimation/imu_preintegration.h"

namespace feeler::estimation::internal {

/// The pose-only preintegration (no covariance, zero linearisation bias) from
/// a keyframe's instant, an IMU sample's, to the instants of its
/// measurements, visited in time order: the part up to the last IMU sample at
/// or before an instant is kept and extended, so each instant costs the IMU
/// steps since the previous one and its last partial step instead of every
/// step from the keyframe (100 Hz motion capture with 0.1 s keyframes: ~12
/// steps per keyframe in place of ~55). The steps are those of
/// ImuPreintegration::IntegrateSamples(imu, t_keyframe, t) after a reset, in
/// the same order: the same result, bit for bit. An instant before the
/// previous one, or of another keyframe, starts again from the keyframe.
/// Holds a reference to `imu` (sorted by stamp), which must outlive it.
class PreintegrationToSample {
 public:
  PreintegrationToSample(const std::vector<ImuSample>& imu, const ImuNoise& noise)
      : imu_(imu), prefix_(noise, ImuBias()), out_(noise, ImuBias()) {
    prefix_.Reset(ImuBias(), false);
  }

  /// The preintegration over [t_keyframe_ns, t_ns] of keyframe `keyframe`
  /// (t_keyframe_ns an IMU sample's stamp, t_ns ≥ t_keyframe_ns). Valid until
  /// the next call.
  const ImuPreintegration& To(size_t keyframe, int64_t t_keyframe_ns, int64_t t_ns) {
    const auto it =
        std::upper_bound(imu_.begin(), imu_.end(), t_ns,
                         [](int64_t t, const ImuSample& s) { return t < s.stamp_ns; });
    const int64_t last_sample_ns =
        it == imu_.begin() ? t_keyframe_ns : std::max(t_keyframe_ns, (it - 1)->stamp_ns);
    if (keyframe != keyframe_ || last_sample_ns < t_prefix_ns_) {
      prefix_.Reset(ImuBias(), false);
      keyframe_ = keyframe;
      t_prefix_ns_ = t_keyframe_ns;
    }
    if (last_sample_ns > t_prefix_ns_) {
      prefix_.IntegrateSamples(imu_, t_prefix_ns_, last_sample_ns);
      t_prefix_ns_ = last_sample_ns;
    }
    out_ = prefix_;
    if (t_ns > t_prefix_ns_) out_.IntegrateSamples(imu_, t_prefix_ns_, t_ns);
    return out_;
  }

 private:
  const std::vector<ImuSample>& imu_;
  size_t keyframe_ = static_cast<size_t>(-1);
  int64_t t_prefix_ns_ = 0;
  ImuPreintegration prefix_, out_;
};

}  // namespace feeler::estimation::internal

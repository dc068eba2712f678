#include "feeler/sensors/haptic_decoder.h"

#include <Eigen/LU>
#include <cmath>
#include <sstream>

#include "feeler/common/stamp.h"
#include "feeler/sensors/encoder.h"

namespace feeler::sensors {

HapticDecoder::Options HapticDecoder::Options::FromConfig(const config::SystemConfig& c) {
  Options o;
  o.calibration = c.sensors.ft.calibration;
  o.mounting = c.sensors.ft.mounting;
  o.limits.adc_range_v = c.sensors.ft.adc_range_v;
  o.limits.ticks_min = c.sensors.ft.ticks_min;
  o.limits.ticks_max = c.sensors.ft.ticks_max;
  o.zero_ticks = c.motor.zero_ticks;
  o.ticks_per_rev = c.motor.ticks_per_rev;
  o.bias_samples = c.decoder.bias_samples;
  o.rezero_on_reset = c.decoder.on_reset == "rezero";
  o.filter = c.decoder.filter == "first_order";
  o.cutoff_hz = c.decoder.cutoff_hz;
  return o;
}

bool HapticDecoder::Options::IsValid(std::string* error) const {
  std::string why;
  if (bias_samples < 1)
    why = "bias_samples must be >= 1";
  else if (ticks_per_rev < 2)
    why = "ticks_per_rev must be >= 2";
  else if (!(cutoff_hz > 0))
    why = "cutoff_hz must be > 0";
  else if (!(spike_threshold.array() >= 0).all())
    why = "spike_threshold must be >= 0";
  else if (!calibration.allFinite())
    why = "calibration must be finite";
  else if (std::abs(std::abs(mounting.determinant()) - 1.0) > 1e-6)
    why = "mounting must be a rotation or signed permutation";
  if (error) *error = why;
  return why.empty();
}

HapticDecoder::HapticDecoder(const Options& options) : options_(options) {
  Eigen::Matrix<double, 6, 6> R = Eigen::Matrix<double, 6, 6>::Zero();
  R.topLeftCorner<3, 3>() = options_.mounting;
  R.bottomRightCorner<3, 3>() = options_.mounting;
  volts_to_A_ = R * options_.calibration;
  const size_t n = static_cast<size_t>(std::max(1, options_.bias_samples));
  held_.reserve(n);
  ready_.resize(2 * n + 2);
}

Wrench HapticDecoder::RawWrench(const RawHapticFrame& f) const {
  Eigen::Matrix<double, 6, 1> v;
  for (int c = 0; c < kNumFtChannels; ++c) v[c] = f.volts(c);
  return volts_to_A_ * v;
}

FrameError HapticDecoder::Push(int64_t stamp_ns, std::string_view frame, int* bad_index) {
  ++stats_.pushed;
  RawHapticFrame raw;
  const FrameError e = ParseHapticFrame(frame, options_.limits, &raw, bad_index);
  if (e != FrameError::kNone) {
    ++stats_.rejected;
    ++stats_.by_error[static_cast<int>(e)];
    return e;
  }
  Held h{stamp_ns, RawWrench(raw),
         TicksToAngle(raw.ticks1, options_.zero_ticks, options_.ticks_per_rev),
         TicksToAngle(raw.ticks2, options_.zero_ticks, options_.ticks_per_rev),
         raw.reset};
  if (!(options_.spike_threshold.array() > 0).any()) {
    Accept(h);
    return e;
  }
  if (has_waiting_) {
    if (has_prev_ && IsSpike(prev_, waiting_, h)) {
      ++stats_.spikes;
    } else {
      Accept(waiting_);
      prev_ = waiting_;
      has_prev_ = true;
    }
  }
  waiting_ = h;
  has_waiting_ = true;
  return e;
}

bool HapticDecoder::IsSpike(const Held& before, const Held& h, const Held& after) const {
  if (before.reset || h.reset || after.reset) return false;
  for (int c = 0; c < 6; ++c) {
    const double thr = options_.spike_threshold[c];
    if (!(thr > 0)) continue;
    const double out =
        std::min(std::abs(h.raw[c] - before.raw[c]), std::abs(h.raw[c] - after.raw[c]));
    if (out > thr && std::abs(after.raw[c] - before.raw[c]) < 0.5 * out) return true;
  }
  return false;
}

void HapticDecoder::Accept(const Held& h) {
  if (h.reset) {
    ++stats_.resets;
    if (options_.rezero_on_reset && has_bias_) {
      ReleaseHeld();  // Anything still held from an earlier rezero keeps its zero.
      collecting_ = true;
    }
  }
  if (!collecting_) {
    Emit(h);
    return;
  }
  held_.push_back(h);
  if (static_cast<int>(held_.size()) == options_.bias_samples) {
    Wrench sum = Wrench::Zero();
    for (const Held& x : held_) sum += x.raw;
    if (has_bias_) ++stats_.rezeroes;
    bias_ = sum / static_cast<double>(held_.size());
    has_bias_ = true;
    collecting_ = false;
    ReleaseHeld(++zeros_);
  }
}

void HapticDecoder::ReleaseHeld(int zero_window) {
  for (const Held& x : held_) Emit(x, zero_window);
  held_.clear();
}

void HapticDecoder::Emit(const Held& h, int zero_window) {
  HapticSample s;
  s.zero_window = zero_window;
  s.stamp_ns = h.stamp_ns;
  s.wrench_A = h.raw - bias_;
  s.theta1 = h.theta1;
  s.theta2 = h.theta2;
  s.reset = h.reset;
  if (options_.filter) {
    if (!filter_init_) {
      filtered_ = s.wrench_A;
      filter_init_ = true;
    } else {
      // Exact discretisation of dy/dt = ω_c (x − y) with x held over the interval.
      const double dt =
          std::max(0.0, common::StampDiffSeconds(h.stamp_ns, last_stamp_ns_));
      const double alpha = 1.0 - std::exp(-2.0 * M_PI * options_.cutoff_hz * dt);
      filtered_ += alpha * (s.wrench_A - filtered_);
    }
    last_stamp_ns_ = h.stamp_ns;
    s.wrench_A = filtered_;
  }
  const size_t cap = ready_.size();
  if (ready_size_ == cap) {  // Caller did not Pop(): drop the oldest.
    ready_head_ = (ready_head_ + 1) % cap;
    --ready_size_;
  }
  ready_[(ready_head_ + ready_size_) % cap] = s;
  ++ready_size_;
}

bool HapticDecoder::Pop(HapticSample* out) {
  if (ready_size_ == 0) return false;
  *out = ready_[ready_head_];
  ready_head_ = (ready_head_ + 1) % ready_.size();
  --ready_size_;
  ++stats_.decoded;
  return true;
}

bool HapticDecoder::Finish(std::string* error) {
  if (has_waiting_) {  // The last frame has no successor: not judged.
    Accept(waiting_);
    has_waiting_ = false;
  }
  if (!held_.empty() && has_bias_) {
    ReleaseHeld();
    collecting_ = false;
  }
  if (!has_bias_) {
    std::ostringstream s;
    s << "only " << held_.size() << " valid haptic frames, " << options_.bias_samples
      << " are needed to zero the wrench (decoder.bias_samples)";
    if (error) *error = s.str();
    return false;
  }
  return true;
}

}  // namespace feeler::sensors

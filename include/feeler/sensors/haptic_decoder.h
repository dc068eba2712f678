// Haptic frames → zeroed wrench in A and motor angles (SYSTEM.md §4).
//
// Per valid frame: channel volts → wrench with the calibration matrix C, rotated
// into A by the mounting R_AS (force and moment alike), zeroed by the mean of
// the first `bias_samples` valid frames, optionally low-pass filtered, and the
// encoder ticks → angles.
//
// Streaming: Push() one frame at a time; decoded samples come out of Pop() in
// order. The first `bias_samples` frames are held until the zero is known, then
// released; after that every accepted frame comes out at once. The decoder holds
// at most `bias_samples` frames; all memory is allocated in the constructor, so
// Push/Pop do not allocate and do not throw.
//
// Reset frames (flag '1'): counted. With on_reset = keep_bias the zero stays
// (the strain-gauge offset is the sensor's, not the board's); with rezero the
// frames from the reset frame on are held again until `bias_samples` of them
// give a new zero (if the log ends first, they are released with the old one).
// Each frame whose mean formed a zero comes out with that zero's index
// (HapticSample::zero_window: 1 for the first, 2 for the first rezero, ...).
//
// Spike gate (Options::spike_threshold; off by default, on in the offline
// reconstruction): each valid frame is judged once the next one is known, so
// output lags one frame. A frame whose wrench differs from both neighbours by more
// than decoder.spike_fraction of a component's measuring range, while the neighbours
// agree with each other to within half that excursion, is a single-frame
// excursion that returns: the rod (a mass on a spring, first mode well below
// the frame rate) cannot do that, so it is dropped and counted (`spikes`). A
// step (a tap's onset) is kept: it does not return. Frames with the reset
// flag are not judged, nor judged against.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/sensors/haptic_frame.h"

namespace feeler::sensors {

using Wrench = Eigen::Matrix<double, 6, 1>;  ///< [Fx Fy Fz Mx My Mz] in A (N, N·m).

struct HapticSample {
  int64_t stamp_ns = 0;
  Wrench wrench_A = Wrench::Zero();  ///< Zeroed (and filtered) wrench in A.
  double theta1 = 0.0;               ///< Motor 1 angle (rad, (−π, π]).
  double theta2 = 0.0;               ///< Motor 2 angle.
  bool reset = false;                ///< The frame carried the reset flag.
  /// k ≥ 1: the frame is one of those whose mean is the decoder's k-th zero
  /// (the first bias_samples valid frames, then each rezero window after a
  /// reset), so that a user can tell what the zero holds of the rod's own
  /// moment then (contact::ContactEstimator, model::FreeRodZero); 0: not.
  int zero_window = 0;

  /// Bending moment Γ: the z-moment in A (SYSTEM.md §2).
  double gamma() const { return wrench_A[5]; }
};

class HapticDecoder {
 public:
  struct Options {
    Eigen::Matrix<double, 6, 6> calibration;                 ///< Volts → wrench.
    Eigen::Matrix3d mounting = Eigen::Matrix3d::Identity();  ///< R_AS.
    FrameLimits limits;
    int zero_ticks = 2048;
    int ticks_per_rev = 4096;
    int bias_samples = 50;
    bool rezero_on_reset = false;
    bool filter = false;  ///< First-order low-pass on the zeroed wrench.
    double cutoff_hz = 10.0;
    /// Spike threshold per wrench component (N, N·m); zero: gate off (the
    /// default, and FromConfig's: the online path takes each frame at once).
    /// The offline reconstruction sets decoder.spike_fraction of
    /// sensors.ft.range.
    Wrench spike_threshold = Wrench::Zero();

    static Options FromConfig(const config::SystemConfig& c);
    bool IsValid(std::string* error) const;
  };

  // Counters over everything pushed so far.
  struct Stats {
    int64_t pushed = 0;
    int64_t decoded = 0;       ///< Released through Pop().
    int64_t rejected = 0;      ///< Invalid frames (by reason in `by_error`).
    int64_t resets = 0;        ///< Valid frames with the reset flag.
    int64_t rezeroes = 0;      ///< Zeros estimated after the first.
    int64_t spikes = 0;        ///< Valid frames dropped by the spike gate.
    int64_t by_error[8] = {};  ///< Indexed by FrameError.
  };

  explicit HapticDecoder(const Options& options);

  /// Parses one frame. Returns kNone if it was accepted (a sample will come out
  /// of Pop(), once the next frame has cleared it of being a spike and the zero
  /// is known, unless the spike gate drops it), else why it was rejected.
  /// `bad_index` as for ParseHapticFrame.
  FrameError Push(int64_t stamp_ns, std::string_view frame, int* bad_index = nullptr);

  /// Takes the next decoded sample; false when none is ready.
  bool Pop(HapticSample* out);

  /// End of stream: releases held frames if a zero is known. Returns false and
  /// sets `*error` when no zero could ever be formed (fewer than bias_samples
  /// valid frames): then nothing is released.
  bool Finish(std::string* error);

  bool has_bias() const { return has_bias_; }
  const Wrench& bias() const { return bias_; }
  const Stats& stats() const { return stats_; }
  const Options& options() const { return options_; }

  /// Volts → wrench in A without zeroing (the decoder's linear map).
  Wrench RawWrench(const RawHapticFrame& f) const;

 private:
  struct Held {
    int64_t stamp_ns;
    Wrench raw;
    double theta1, theta2;
    bool reset;
  };
  void Emit(const Held& h, int zero_window = 0);
  void ReleaseHeld(int zero_window = 0);
  void Accept(const Held& h);  ///< After the spike gate: zeroing and output.
  bool IsSpike(const Held& before, const Held& h, const Held& after) const;

  Options options_;
  Eigen::Matrix<double, 6, 6> volts_to_A_;  ///< blkdiag(R, R) · C.
  Stats stats_;
  bool has_bias_ = false;
  Wrench bias_ = Wrench::Zero();
  int zeros_ = 0;           ///< Zeros formed so far (the last one's index).
  bool collecting_ = true;  ///< Holding frames for a zero.
  std::vector<Held> held_;  ///< Capacity bias_samples.
  // Output ring (capacity bias_samples + 1).
  std::vector<HapticSample> ready_;
  size_t ready_head_ = 0, ready_size_ = 0;
  // Spike gate: the last frame passed on and the frame waiting for its successor.
  bool has_prev_ = false, has_waiting_ = false;
  Held prev_{}, waiting_{};
  // Filter state.
  bool filter_init_ = false;
  Wrench filtered_ = Wrench::Zero();
  int64_t last_stamp_ns_ = 0;
};

}  // namespace feeler::sensors

// The free rod's share of the FT zero (SYSTEM.md §4, §6).
//
// The decoder zeroes the wrench by the mean of its zero frames (the first
// decoder.bias_samples valid frames, and each rezero window after a reset;
// sensors::HapticSample::zero_window). The zero assumes the rod at rest then;
// a rod bent by its drag and inertia (the ROV turning from the start, as in
// calib_yaw) leaves its mean moment Γ̄ and base force F̄ in the zero, so every
// later frame reads Γ − Γ̄ and F − F̄. A user that models the free rod over
// the same frames adds Γ̄ and F̄ back (the contact filter starts its zero's
// error at b = −Γ̄; the diagnosis replay takes Γ̄ off its prediction).
//
// FreeRodZero accumulates the model's moment and base force
// (FreeRodBaseForce) over one window's frames, and the model's error of
// their mean: the model's per-frame σ averaged, as if fully correlated (the
// free-rod model's errors are a drag or an inertia off over the whole
// window, not white), plus the decoder mean's own noise σ_M² / n.
#pragma once

#include <Eigen/Core>

#include "feeler/model/rod_dynamics.h"

namespace feeler::model {

class FreeRodZero {
 public:
  /// A new window: forgets the frames so far.
  void Restart() { *this = FreeRodZero(); }

  /// One zero frame: the model's free-rod moment Γ (N·m) at chord angle ψ
  /// (rad) of a rod of length L (m), with the model's error σ (N·m) there.
  void Add(double gamma_N_m, double psi_rad, double length_m,
           double model_std_N_m = 0.0) {
    moment_sum_ += gamma_N_m;
    force_sum_ += FreeRodBaseForce(gamma_N_m, psi_rad, length_m);
    model_std_sum_ += model_std_N_m;
    ++count_;
  }

  int count() const { return count_; }
  /// Γ̄: the model's mean moment over the frames so far (N·m; 0 without any).
  double moment() const { return count_ > 0 ? moment_sum_ / count_ : 0.0; }
  /// F̄: the model's mean base force (Fx, Fy) in A (N; 0 without any).
  Eigen::Vector2d force() const {
    return count_ > 0 ? Eigen::Vector2d(force_sum_ / count_) : Eigen::Vector2d::Zero();
  }
  /// The variance of Γ̄ against the zero's true share (N²·m²): the model's
  /// σ averaged over the frames, squared, plus the decoder mean's noise
  /// moment_noise_std² / n (moment_noise_std the FT moment's per-frame σ).
  double moment_var(double moment_noise_std_N_m) const {
    if (count_ == 0) return moment_noise_std_N_m * moment_noise_std_N_m;
    const double e = model_std_sum_ / count_;
    return e * e + moment_noise_std_N_m * moment_noise_std_N_m / count_;
  }

 private:
  double moment_sum_ = 0.0;
  Eigen::Vector2d force_sum_ = Eigen::Vector2d::Zero();
  double model_std_sum_ = 0.0;
  int count_ = 0;
};

}  // namespace feeler::model

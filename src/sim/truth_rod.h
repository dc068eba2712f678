// The simulator's truth rod (src-private to sim).
#pragma once

#include <cmath>
#include <optional>

#include "feeler/config/system_config.h"
#include "feeler/model/modal.h"
#include "feeler/model/rod.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/sim/rod_contact.h"

namespace feeler::sim {

// The truth rod: the single-mode lumped model, or with the higher_modes
// effect the modal model (its chord angle and base moment) for the free rod.
// In contact the state follows the contact solve (the modal model through
// StepConstrained at the load point, so that it leaves the contact with a
// consistent shape).
class TruthRod {
 public:
  TruthRod(const config::SystemConfig& sys, const config::TipConfig& tip,
           const config::ModelEffects& fx)
      : single_(sys.rod, tip, fx, sys.fluid_density()) {
    if (fx.higher_modes.enabled) {
      modal_.emplace(sys.rod, tip, fx, sys.fluid_density());
      model::ModalRodDynamics unit = *modal_;
      unit.SetStaticTipLoad(1.0);
      tip_per_newton_ = unit.Deflection(single_.statics().length());
    }
  }
  const model::RodStatics& statics() const { return single_.statics(); }
  bool modal() const { return modal_.has_value(); }
  double psi() const { return modal_ ? modal_->ChordAngle() : single_.psi(); }
  /// Γ of the free rod.
  double FreeMoment() const {
    return modal_ ? modal_->BaseMoment() : single_.BaseMoment();
  }
  void Reset() {
    single_.Reset();
    if (modal_) modal_->Reset();
  }
  /// Keeps the state before a step (for Constrain / Restore).
  void Save() {
    psi_saved_ = single_.psi();
    if (modal_) modal_saved_ = *modal_;
  }
  void Restore() {
    single_.SetState(psi_saved_, 0.0);
    if (modal_) *modal_ = *modal_saved_;
  }
  void Step(double dt, const model::RodBaseMotion& base) {
    if (modal_)
      modal_->Step(dt, base);
    else
      single_.Step(dt, base);
  }
  /// A finger holds the tip at the chord ψ (static shape).
  void Hold(double psi, double psi_dot) {
    single_.SetState(psi, psi_dot);
    if (modal_)
      modal_->SetStaticTipLoad(statics().length() * std::tan(psi) / tip_per_newton_);
  }
  /// The step from the saved state with the contact `c` holding the rod.
  /// ψ̇ is the contact's rate at the step's end: the step's mean rate
  /// (c.psi − the saved ψ) / dt lags it by dt/2, and a held chord turns with
  /// the base, ψ̈ = −θ̈_abs (SYSTEM.md §6), so the rate at the end is the mean
  /// rate − θ̈_abs dt / 2. With the mean rate alone the next free step started
  /// θ̈_abs dt / 2 too slow, and the tip left the wall while the rod still
  /// pressed on it (ψ ≈ θ̈_abs / ω², 2–4.5 mrad for a servo still speeding up
  /// at 2 rad/s² after a turnaround), touching again a step later.
  void Constrain(double dt, const model::RodBaseMotion& base, const RodContact& c) {
    single_.SetState(c.psi,
                     (c.psi - psi_saved_) / dt - 0.5 * dt * base.angular_acceleration);
    if (modal_) {
      *modal_ = *modal_saved_;
      const double a = c.load_distance;
      const double y_a = c.kind == ContactKind::kShaft
                             ? c.shaft_deflection
                             : statics().length() * std::tan(c.psi);
      // The same end-of-step rate for a tip held on the wall: y = L tan ψ,
      // ẏ = L ψ̇ / cos² ψ.
      const double y_rate_lag = c.kind == ContactKind::kShaft
                                    ? 0.0
                                    : -0.5 * dt * base.angular_acceleration *
                                          statics().length() /
                                          (std::cos(c.psi) * std::cos(c.psi));
      modal_->StepConstrained(dt, base, a, y_a,
                              (y_a - modal_->Deflection(a)) / dt + y_rate_lag);
    }
  }

 private:
  model::RodDynamics single_;
  std::optional<model::ModalRodDynamics> modal_;
  std::optional<model::ModalRodDynamics> modal_saved_;
  double tip_per_newton_ = 1.0;
  double psi_saved_ = 0.0;
};

}  // namespace feeler::sim

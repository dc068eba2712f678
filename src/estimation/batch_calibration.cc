#include "feeler/estimation/batch_calibration.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace feeler::estimation {
namespace {

// The stiffness scale a config applies (1 when the switch is off).
double StiffnessScaleOf(const config::SystemConfig& c) {
  return c.model.stiffness_scale.enabled ? c.model.stiffness_scale.value : 1.0;
}

}  // namespace

bool SolveCalibrating(const BatchSmoother::Options& options,
                      const config::SystemConfig& config, const SmootherInput& input,
                      const RelocaliseContacts& relocalise, CalibratingSolve* out,
                      std::string* error) {
  *out = CalibratingSolve();
  out->states = options.calibration.StatesString();
  BatchSmoother::Options o = options;
  o.ApplyCalibrationSolveSettings();
  // Step 1: one solve of every state with the contacts.
  auto s = std::make_unique<BatchSmoother>(o);
  BatchSmoother::Summary ss;
  bool ok = s->Solve(input, &ss);
  // Step 2. The contacts were localised with the configured stiffness,
  // encoder zero and delay, and carry errors that the factor's first-order
  // corrections (ψ/s, θ − δθ, t − τ) do not undo: on calib_wall with
  // stiffness_scale 1.1 the first pass gave 1.093 (spread 0.004 over seeds
  // 1–8, every seed short) and the contact error stayed at 1.1–1.6 mm against
  // 1.08 clean. A stiffness observed re-localises the contacts with the
  // observed states, and a second solve estimates what is left (the totals
  // are reported).
  //
  // The encoder zero is corrected in whole ticks (motor.zero_ticks) and
  // solved again until the correction rounds to no tick
  // (docs/calibration.md): the contacts localised with a zero off by δθ lie
  // 2 δθ l apart where one place is touched with mirrored levers ±l (3.5 mm
  // at 3 ticks on calib_encoder_mirror), beyond the patches' association
  // gate, so the legs fall on different patches and one pass comes out
  // short (2.46, 2.74, 2.56 ± 0.34, 0.30, 0.42 mrad for 4.60). A correction
  // is at least one tick while the estimate is beyond 2σ of zero (seed 1's
  // second pass: 0.70 ± 0.13 mrad with 1.53 left); a zero tried before ends
  // the passes as not converged. Seeds 1–3: 4.55, 4.61, 4.63 mrad in 3
  // passes; a clean log's estimate stays within 2σ and keeps one pass.
  constexpr int kMaxCalibrationPasses = 6;
  const double tick = 2.0 * M_PI / config.motor.ticks_per_rev;
  // Whole ticks to add to the zero after a pass's estimate (0: converged).
  // Only an estimate beyond 2σ of the pass's zero moves it: with σ above a
  // quarter tick (calib_encoder, σ ≈ 1.1 mrad against a 1.53 mrad tick) a
  // clean log's estimate would round to a tick about half the time and move
  // a zero that was right.
  auto zero_correction = [&](const CalibrationResult& c) {
    const CalibrationEstimate* e = c.Find("encoder_offset_rad");
    if (e == nullptr || !e->observable || std::abs(e->value) <= 2.0 * e->std) return 0;
    const int k = static_cast<int>(std::lround(e->value / tick));
    return k != 0 ? k : (e->value > 0 ? 1 : -1);
  };
  if (ok && relocalise && ss.calibration.covariance_ok) {
    out->passes_run = true;
    const CalibrationResult first = ss.calibration;
    // A stiffness error moves the localised contacts by more than the
    // factor's linearisation holds (8 mm RMS for 10 %). A delay does not move
    // θ or ψ, but the contacts localised at the configured instant are off
    // by the tip's normal speed × τ (≈ 1.4 mm at 8 ms on calib_yaw), and the
    // patches are split and fitted from those points: the first pass came
    // out 0.3–1.6 ms short of the delay (calib_yaw 8 ms, seeds 1–3: 6.84,
    // 6.65, 8.33 ms), while contacts localised at the true delay gave the
    // clean logs' residuals (−0.84, +0.25, +0.54 ± 0.5 ms). A delay beyond
    // 3σ of the configured one is re-localised and solved again (6.98, 8.37,
    // 7.81 ± 0.46 ms); a clean log's estimate stays within 3σ and keeps one
    // pass.
    const CalibrationEstimate* stiffness = first.Find("stiffness_scale");
    const CalibrationEstimate* delay = first.Find("time_offset_s");
    bool again =
        (stiffness && stiffness->observable) ||
        (delay && delay->observable && std::abs(delay->value) > 3.0 * delay->std) ||
        zero_correction(first) != 0;
    // The configuration the last pass localised with, and the zeros tried.
    config::SystemConfig current = config;
    std::vector<int> zeros_tried{current.motor.zero_ticks};
    CalibrationResult last = first;
    int passes = 1;
    bool cycled = false, pass_failed = false, between_ticks = false;
    while (again && passes < kMaxCalibrationPasses) {
      // The observed stiffness and delay applied (pipeline::ApplyCalibration);
      // the zero by the rule above, not the nearest tick.
      config::SystemConfig next = current;
      if (const CalibrationEstimate* e = last.Find("stiffness_scale");
          e && e->observable) {
        config::EffectSwitch& sw = next.model.stiffness_scale;
        sw.value = (sw.enabled ? sw.value : 1.0) * e->value;
        sw.enabled = true;
      }
      if (const CalibrationEstimate* e = last.Find("time_offset_s"); e && e->observable)
        next.contact.time_offset_s += e->value;
      next.motor.zero_ticks = current.motor.zero_ticks + zero_correction(last);
      if (std::find(zeros_tried.begin(), zeros_tried.end(), next.motor.zero_ticks) !=
              zeros_tried.end() &&
          next.motor.zero_ticks != current.motor.zero_ticks) {
        // Back to the neighbouring tick with less than half a tick left: the
        // zero lies between the two, and this pass's estimate is the
        // fraction (the one-tick nudge beyond 2σ has nowhere better to go;
        // calib_encoder_mirror with ζ 0.3, seed 1: 2 → 3 → 2 ticks, the
        // 3-tick pass reading −0.31 ± 0.14 mrad).
        const CalibrationEstimate* e = last.Find("encoder_offset_rad");
        between_ticks = std::abs(next.motor.zero_ticks - current.motor.zero_ticks) == 1 &&
                        e != nullptr && std::abs(e->value) <= 0.5 * tick;
        cycled = !between_ticks;
        break;
      }
      zeros_tried.push_back(next.motor.zero_ticks);
      SmootherInput again_input = input;
      again_input.contacts.clear();
      if (!relocalise(next, &again_input.contacts, error)) return false;
      // The configured priors, expressed against this pass's config (the
      // states are corrections to it): not re-centred on the last estimate,
      // which would count the data again as prior at every pass.
      BatchSmoother::Options o2 = o;
      config::CalibrationConfig& pr = o2.calibration.priors;
      const double scale_ratio = StiffnessScaleOf(config) / StiffnessScaleOf(next);
      pr.stiffness_scale_prior *= scale_ratio;
      pr.stiffness_scale_std *= scale_ratio;
      pr.encoder_offset_prior_rad -=
          tick * (next.motor.zero_ticks - config.motor.zero_ticks);
      pr.time_offset_prior_s -= next.contact.time_offset_s - config.contact.time_offset_s;
      auto s2 = std::make_unique<BatchSmoother>(o2);
      BatchSmoother::Summary ss2;
      if (!s2->Solve(again_input, &ss2) || !ss2.calibration.covariance_ok) {
        pass_failed = true;
        break;
      }
      out->build_seconds += ss.build_time_s;
      out->solve_seconds += ss.solve_time_s;
      ++passes;
      current = next;
      last = ss2.calibration;
      s = std::move(s2);
      ss = ss2;
      // After the first re-localisation only the zero's whole ticks go on.
      again = zero_correction(last) != 0;
    }
    out->passes = passes;
    out->converged =
        !cycled && !pass_failed && (between_ticks || zero_correction(last) == 0);
    if (passes > 1) {
      // Totals against the configured values: the corrections applied,
      // composed with the last pass's estimate, σ the last pass's.
      for (CalibrationEstimate& e : ss.calibration.estimates) {
        const CalibrationEstimate* f = first.Find(e.name);
        if (f == nullptr || !f->observable) continue;
        if (e.name == "stiffness_scale") {
          const double s1 = StiffnessScaleOf(current) / StiffnessScaleOf(config);
          e.value *= s1;
          e.std *= s1;
          e.model_std *= s1;
        } else if (e.name == "encoder_offset_rad") {
          e.value += tick * (current.motor.zero_ticks - config.motor.zero_ticks);
        } else if (e.name == "time_offset_s") {
          e.value += current.contact.time_offset_s - config.contact.time_offset_s;
        }
        e.prior = f->prior;
        e.observable = true;
      }
    }
    if (pass_failed)
      out->warning = "calibration: the solve of pass " + std::to_string(passes + 1) +
                     " failed; the estimates of pass " + std::to_string(passes) +
                     " are kept";
    else if (!out->converged)
      out->warning = "calibration: the encoder zero's correction did not converge in " +
                     std::to_string(passes) + " passes" +
                     (cycled ? " (a zero tried before came back)" : "");
  }
  out->build_seconds += ss.build_time_s;
  out->solve_seconds += ss.solve_time_s;
  out->solved = ok;
  out->summary = std::move(ss);
  out->smoother = std::move(s);
  return true;
}

}  // namespace feeler::estimation

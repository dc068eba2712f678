// The calibrating batch solve: what `feeler reconstruct --poses batch
// --calibrate X` runs (pipeline/reconstruct.cc) and its benchmark
// (bench/calibration_bench.cc) times, in one place.
//   1. One solve of every state chosen with the contacts, at the configured
//      tolerance (Options::ApplyCalibrationSolveSettings: the line patches'
//      turn about their line of contacts held, so that the solve converges
//      in 2–4 iterations where it converged by ≈ 7 % per iteration along
//      that turn). The lever arm is estimated with the contacts: on calib_yaw
//      80 s (seeds 1–3) within 0.13 mm (0.3σ) of a solve without them; on
//      clean calib_wall 25 s, whose attitude hardly varies (σ 2.4–2.6 mm),
//      x reads 1.9–3.0 mm (≈ 1σ) above it (docs/calibration.md).
//   2. With a re-localiser: passes that localise the contacts again with the
//      observed states and solve again (an observed stiffness, a delay beyond
//      3σ, an encoder zero off by a tick or more), the zero in whole ticks
//      until its correction rounds to none (docs/calibration.md; at most 6
//      passes, a zero tried before ends them).
// Ceres stays out of this header.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/estimation/batch_smoother.h"
#include "feeler/estimation/calibration.h"

namespace feeler::estimation {

/// Localises the log's contacts again with `config` (the last pass's
/// corrections applied) into `*contacts` (empty on entry); false with
/// `*error`.
using RelocaliseContacts =
    std::function<bool(const config::SystemConfig& config,
                       std::vector<ContactMeasurement>* contacts, std::string* error)>;

struct CalibratingSolve {
  /// The last successful contact pass's smoother (the first pass's when a
  /// later one failed); null only before SolveCalibrating.
  std::unique_ptr<BatchSmoother> smoother;
  /// Its summary. calibration: with several passes the totals against the
  /// configured values (the corrections applied composed with the last
  /// estimate, σ the last pass's).
  BatchSmoother::Summary summary;
  /// The last contact solve returned true (BatchSmoother::Solve).
  bool solved = false;
  /// Step 2 ran (a first pass solved with a covariance and a re-localiser).
  bool passes_run = false;
  int passes = 1;
  bool converged = true;
  /// Why the passes stopped short (empty otherwise).
  std::string warning;
  /// Over every pass kept.
  double build_seconds = 0.0;
  double solve_seconds = 0.0;
  /// The states asked for (CalibrationOptions::StatesString).
  std::string states;
};

/// Runs steps 1–2 on `input` (contacts localised with `config`) with
/// `options` (the calibration states chosen, the configured tolerance; Valid).
/// Without a re-localiser (empty) only step 1. False with `*error`
/// only when a re-localisation fails; a failed solve is `solved` false.
bool SolveCalibrating(const BatchSmoother::Options& options,
                      const config::SystemConfig& config, const SmootherInput& input,
                      const RelocaliseContacts& relocalise, CalibratingSolve* out,
                      std::string* error);

}  // namespace feeler::estimation

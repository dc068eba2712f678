// The calibrating batch solve: what `feeler reconstruct --poses batch
// --calibrate X` runs (pipeline/reconstruct.cc) and its benchmark
// (bench/calibration_bench.cc) times, in one place.
//   1. With the lever arm and contacts: the lever arm from the motion capture
//      and the IMU alone (no contacts, tolerance ≤ 1e-6,
//      Options::ApplyCalibrationSolveSettings), then held at its estimate. In
//      the joint solve the contacts' model errors (mm, along the
//      line-touched patches' free normals) pull the poses through it
//      (calib_wall seed 1: x −5.5 ± 1.9 mm on a clean log, −0.1 ± 2.6 mm
//      without the contacts).
//   2. The contact solve with the other states at the configured tolerance.
//   3. With a re-localiser: passes that localise the contacts again with the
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
  /// estimate, σ the last pass's); the lever arm's pass's estimates appended.
  BatchSmoother::Summary summary;
  /// The last contact solve returned true (BatchSmoother::Solve).
  bool solved = false;
  /// The lever arm came from its own pass (step 1).
  bool lever_pass = false;
  BatchSmoother::Summary lever_summary;
  /// Step 3 ran (a first pass solved with a covariance and a re-localiser).
  bool passes_run = false;
  int passes = 1;
  bool converged = true;
  /// Why the passes stopped short (empty otherwise).
  std::string warning;
  /// Over the lever-arm pass and every contact pass kept.
  double build_seconds = 0.0;
  double solve_seconds = 0.0;
  /// The states asked for (CalibrationOptions::StatesString).
  std::string states;
};

/// Runs steps 1–3 on `input` (contacts localised with `config`) with
/// `options` (the calibration states chosen, the configured tolerance; Valid).
/// Without a re-localiser (empty) only steps 1 and 2. False with `*error`
/// only when a re-localisation fails; a failed solve is `solved` false.
bool SolveCalibrating(const BatchSmoother::Options& options,
                      const config::SystemConfig& config, const SmootherInput& input,
                      const RelocaliseContacts& relocalise, CalibratingSolve* out,
                      std::string* error);

}  // namespace feeler::estimation

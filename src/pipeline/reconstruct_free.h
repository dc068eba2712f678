// The mocap-free pose mode of `feeler reconstruct` (PoseMode::kFree): the
// contacts localised in the body frame, estimation::FreeSmoother over IMU,
// depth, the start's motion capture and the contacts, and its part of
// summary.json. Private to src/pipeline.
#pragma once

#include <cstdint>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "feeler/estimation/batch_smoother.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::pipeline::internal {

/// Solves the mocap-free smoother over the log of `options`. The contacts are
/// detected and localised with the identity pose, the IMU's rate and no base
/// velocity (the along-wall velocity is not observed), so in B. Null
/// *smoother with report->warning when the log has no IMU or no motion
/// capture at its start, or a solve fails (the caller then uses the motion
/// capture); false with `*error` only when the log cannot be read.
bool RunFreeSmoother(const ReconstructOptions& options, EstimatorReport* report,
                     std::unique_ptr<estimation::BatchSmoother>* smoother,
                     int64_t* mocap_outliers, std::string* error);

/// summary.json estimator.mocap_free: the start, the estimator's own σ at the
/// end (position per axis of W, yaw), and with truth the final pose's errors
/// decomposed along the wall (evaluation::PoseErrorSample) with a series.
nlohmann::ordered_json FreeJson(const ReconstructOptions& options,
                                const ReconstructSummary& summary);

/// One line of ReconstructSummary::BriefReport for the mode (with truth).
std::string FreeBriefReport(const ReconstructSummary& summary);

}  // namespace feeler::pipeline::internal

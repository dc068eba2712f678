// Evaluation of contact localisation against a simulated log's truth/
// (truth/antenna.csv). Only evaluation reads truth/; the localisation never
// does (LOG_FORMAT.md).
//
// Per haptic frame (matched by stamp): detection against the true contact
// flag (precision, recall), the contact-point error |p̂ − p| for true
// positives, its normalised error squared e ᵀ Σ⁻¹ e against the 95 %
// chi-square bounds of 3 degrees of freedom, and the error binned by
// deflection, sweep speed and ROV speed. Shaft contacts are those whose true
// contact point is farther than the tip radius (+1 mm) from the tip centre.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "feeler/contact/log_localiser.h"
#include "feeler/evaluation/error_accumulator.h"

namespace feeler::evaluation {

struct TruthAntennaRow {
  double theta = 0.0, psi = 0.0, gamma = 0.0;
  bool contact = false;
  Eigen::Vector3d p_WC = Eigen::Vector3d::Zero();  ///< NaN when not in contact.
  Eigen::Vector3d p_WT = Eigen::Vector3d::Zero();
};

/// Reads truth/antenna.csv keyed by stamp_ns. False with a one-line error.
bool ReadTruthAntenna(const std::string& path,
                      std::unordered_map<int64_t, TruthAntennaRow>* rows,
                      std::string* error);

struct ErrorStats {
  int64_t count = 0;
  double rms = 0.0, median = 0.0, p95 = 0.0, max = 0.0;
};
ErrorStats ComputeErrorStats(std::vector<double> errors);
/// The same from an accumulator (exact while it holds every value, else the
/// median and p95 within its relative bound of 1/2048).
ErrorStats ComputeErrorStats(const ErrorAccumulator& errors);

struct BinnedError {
  std::string variable;       ///< "psi_rad", "sweep_speed_rad_s", "rov_speed_m_s".
  std::vector<double> edges;  ///< Bin i is [edges[i], edges[i+1]).
  std::vector<ErrorStats> bins;
};

struct ContactEvaluation {
  int64_t frames = 0, matched = 0;
  int64_t true_positive = 0, false_positive = 0, false_negative = 0, true_negative = 0;
  /// Recall is over every true contact frame of the log (truth/antenna.csv),
  /// decoded or not: frames lost before the contact filter count as missed.
  double precision = 0.0, recall = 0.0;
  int64_t true_contact_frames = 0;  ///< True contact rows in truth/antenna.csv.
  int64_t missed_not_decoded = 0;   ///< Of those, the ones no frame result matched.
  ErrorStats error;                 ///< Tip contacts (true positives with a pose).
  ErrorStats shaft_error;           ///< True shaft contacts.
  int64_t shaft_true = 0,
          shaft_flagged = 0;    ///< Shaft contacts and how many were flagged.
  double nees_in_bounds = 0.0;  ///< Share of contacts with NEES in [0.216, 9.35].
  double nees_mean = 0.0;
  /// RMS of the tip contacts' vertical error (m, z_W): the part a planar
  /// contact model misses on a wall tilted out of the vertical.
  double error_z_rms = 0.0;
  std::vector<BinnedError> binned;

  std::string BriefReport() const;
};

class ContactEvaluator {
 public:
  /// With the whole truth in memory: frames in any order.
  explicit ContactEvaluator(std::unordered_map<int64_t, TruthAntennaRow> truth,
                            double tip_radius);
  /// Streaming: truth/antenna.csv is read alongside the frames, which must come
  /// in increasing stamp order (as the localiser gives them); memory stays flat.
  /// False with `*error` if the file cannot be opened.
  static std::unique_ptr<ContactEvaluator> Streaming(const std::string& antenna_csv,
                                                     double tip_radius,
                                                     std::string* error);
  ~ContactEvaluator();
  void Add(const contact::FrameResult& frame);
  /// The truth of the frame stamped stamp_ns, or null. Streaming: stamps not
  /// before the last one asked.
  const TruthAntennaRow* Truth(int64_t stamp_ns);
  /// Streaming: reads the rest of the truth (the true contacts never decoded).
  void Finish();
  ContactEvaluation Result() const;
  /// The true contact points of the truth rows passed so far (all of them
  /// after Finish()): the touched wall that completeness is measured over.
  /// One point per cube of kTouchedCell_m (the first in it): a log whose
  /// taps land on the same points again (the simulator's repeated passes)
  /// holds no more points than a short one, but in general the set grows with
  /// the distinct contact points (one Vector3d and one hash node each); the
  /// region within r of these points is within √3 kTouchedCell_m (1.7 µm) of
  /// the region within r of all of them.
  const std::vector<Eigen::Vector3d>& touched_W() const { return touched_W_; }
  /// The same, moved out (the evaluator keeps none).
  std::vector<Eigen::Vector3d> TakeTouched() { return std::move(touched_W_); }

 private:
  struct TruthCursor;
  ContactEvaluator(std::unique_ptr<TruthCursor> cursor, double tip_radius);
  std::unique_ptr<TruthCursor> cursor_;  ///< Streaming mode.
  std::unordered_map<int64_t, TruthAntennaRow> truth_;
  double tip_radius_;
  int64_t true_contacts_ = 0;
  static constexpr double kTouchedCell_m = 1e-6;
  struct CellHash {
    size_t operator()(const std::array<int64_t, 3>& k) const;
  };
  void NextTruth();  // Streaming: moves the cursor on a row and counts it.
  void CountTruth(const TruthAntennaRow& row);
  std::vector<Eigen::Vector3d> touched_W_;
  std::unordered_set<std::array<int64_t, 3>, CellHash> touched_cells_;
  ContactEvaluation eval_;
  // Streamed: memory does not grow with the contacts (ErrorAccumulator).
  ErrorAccumulator tip_errors_, shaft_errors_;
  int64_t nees_n_ = 0, nees_in_ = 0;
  double nees_sum_ = 0.0;
  double tip_z_sq_sum_ = 0.0;
  // The tip errors binned by deflection, sweep speed and ROV speed.
  struct Bins {
    std::string variable;
    std::vector<double> edges;
    std::vector<ErrorAccumulator> errors;  // One per bin.
    void Add(double x, double error);
  };
  std::vector<Bins> bins_;
};

}  // namespace feeler::evaluation

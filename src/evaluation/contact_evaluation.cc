#include "feeler/evaluation/contact_evaluation.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "feeler/io/csv_reader.h"

namespace feeler::evaluation {
namespace {

// 95 % two-sided bounds of the chi-square distribution with 3 degrees of
// freedom: its 2.5 % and 97.5 % quantiles.
constexpr double kChi2Low = 0.2158;
constexpr double kChi2High = 9.3484;

double Quantile(std::vector<double>& v, double q) {
  if (v.empty()) return 0.0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// The bins of ContactEvaluation::binned.
const std::vector<std::pair<const char*, std::vector<double>>>& BinEdges() {
  static const std::vector<std::pair<const char*, std::vector<double>>> kEdges = {
      {"psi_rad", {0, 0.01, 0.02, 0.04, 0.08, 0.16, 1.0}},
      {"sweep_speed_rad_s", {0, 0.05, 0.2, 0.4, 0.8, 10.0}},
      {"rov_speed_m_s", {0, 0.02, 0.05, 0.1, 0.2, 10.0}}};
  return kEdges;
}

}  // namespace

// truth/antenna.csv, row by row.
class TruthAntennaReader {
 public:
  bool Open(const std::string& path, std::string* error) {
    static const std::vector<std::string> kColumns = {"stamp_ns", "theta", "psi", "gamma",
                                                      "contact",  "cx",    "cy",  "cz",
                                                      "tx",       "ty",    "tz"};
    return reader_.Open(path, kColumns, error);
  }
  bool Next(int64_t* stamp, TruthAntennaRow* r) {
    while (reader_.Next(stamp, &f_, &rejections_)) {
      double v[10];
      bool ok = true;
      for (int i = 0; i < 10; ++i) ok = ok && io::ParseDouble(f_[i + 1], &v[i], true);
      if (!ok) continue;
      reader_.Accept(*stamp);
      r->theta = v[0];
      r->psi = v[1];
      r->gamma = v[2];
      r->contact = v[3] > 0.5;
      r->p_WC = Eigen::Vector3d(v[4], v[5], v[6]);
      r->p_WT = Eigen::Vector3d(v[7], v[8], v[9]);
      return true;
    }
    return false;
  }

 private:
  io::CsvReader reader_;
  std::vector<std::string_view> f_;
  io::RejectionLog rejections_;
};

bool ReadTruthAntenna(const std::string& path,
                      std::unordered_map<int64_t, TruthAntennaRow>* rows,
                      std::string* error) {
  TruthAntennaReader reader;
  if (!reader.Open(path, error)) return false;
  int64_t stamp = 0;
  TruthAntennaRow r;
  while (reader.Next(&stamp, &r)) (*rows)[stamp] = r;
  return true;
}

ErrorStats ComputeErrorStats(std::vector<double> e) {
  ErrorStats s;
  s.count = static_cast<int64_t>(e.size());
  if (e.empty()) return s;
  double ss = 0;
  for (double x : e) ss += x * x;
  s.rms = std::sqrt(ss / e.size());
  s.max = *std::max_element(e.begin(), e.end());
  s.median = Quantile(e, 0.5);
  s.p95 = Quantile(e, 0.95);
  return s;
}

ErrorStats ComputeErrorStats(const ErrorAccumulator& e) {
  ErrorStats s;
  s.count = e.count();
  if (s.count == 0) return s;
  s.rms = e.rms();
  s.max = e.max();
  s.median = e.Quantile(0.5);
  s.p95 = e.Quantile(0.95);
  return s;
}

void ContactEvaluator::Bins::Add(double x, double error) {
  for (size_t k = 0; k + 1 < edges.size(); ++k)
    if (x >= edges[k] && x < edges[k + 1]) errors[k].Add(error);
}

// The streaming reader's position: the first truth row not yet passed.
struct ContactEvaluator::TruthCursor {
  TruthAntennaReader reader;
  bool has_row = false;
  int64_t stamp = 0;
  TruthAntennaRow row;
  void Advance() { has_row = reader.Next(&stamp, &row); }
};

ContactEvaluator::ContactEvaluator(std::unordered_map<int64_t, TruthAntennaRow> truth,
                                   double tip_radius)
    : truth_(std::move(truth)), tip_radius_(tip_radius) {
  for (const auto& [name, edges] : BinEdges())
    bins_.push_back({name, edges, std::vector<ErrorAccumulator>(edges.size() - 1)});
  for (const auto& [stamp, row] : truth_) CountTruth(row);
}

ContactEvaluator::ContactEvaluator(std::unique_ptr<TruthCursor> cursor, double tip_radius)
    : cursor_(std::move(cursor)), tip_radius_(tip_radius) {
  for (const auto& [name, edges] : BinEdges())
    bins_.push_back({name, edges, std::vector<ErrorAccumulator>(edges.size() - 1)});
  NextTruth();
}

void ContactEvaluator::NextTruth() {
  cursor_->Advance();
  if (cursor_->has_row) CountTruth(cursor_->row);
}

void ContactEvaluator::CountTruth(const TruthAntennaRow& row) {
  true_contacts_ += row.contact;
  if (!row.contact || !row.p_WC.allFinite()) return;
  // One point per cell of kTouchedCell_m.
  const Eigen::Vector3d c = (row.p_WC / kTouchedCell_m).array().floor();
  if (c.cwiseAbs().maxCoeff() > 1e15) return;  // Beyond any wall.
  const std::array<int64_t, 3> key = {static_cast<int64_t>(c.x()),
                                      static_cast<int64_t>(c.y()),
                                      static_cast<int64_t>(c.z())};
  if (touched_cells_.insert(key).second) touched_W_.push_back(row.p_WC);
}

size_t ContactEvaluator::CellHash::operator()(const std::array<int64_t, 3>& k) const {
  uint64_t h = 1469598103934665603ull;
  for (int64_t v : k) h = (h ^ static_cast<uint64_t>(v)) * 1099511628211ull;
  return static_cast<size_t>(h ^ (h >> 29));
}

ContactEvaluator::~ContactEvaluator() = default;

std::unique_ptr<ContactEvaluator> ContactEvaluator::Streaming(
    const std::string& antenna_csv, double tip_radius, std::string* error) {
  auto cursor = std::make_unique<TruthCursor>();
  if (!cursor->reader.Open(antenna_csv, error)) return nullptr;
  return std::unique_ptr<ContactEvaluator>(
      new ContactEvaluator(std::move(cursor), tip_radius));
}

const TruthAntennaRow* ContactEvaluator::Truth(int64_t stamp_ns) {
  if (!cursor_) {
    const auto it = truth_.find(stamp_ns);
    return it == truth_.end() ? nullptr : &it->second;
  }
  while (cursor_->has_row && cursor_->stamp < stamp_ns) NextTruth();
  return cursor_->has_row && cursor_->stamp == stamp_ns ? &cursor_->row : nullptr;
}

void ContactEvaluator::Finish() {
  while (cursor_ && cursor_->has_row) NextTruth();
}

void ContactEvaluator::Add(const contact::FrameResult& frame) {
  ++eval_.frames;
  const TruthAntennaRow* found = Truth(frame.stamp_ns);
  if (!found) return;
  ++eval_.matched;
  const TruthAntennaRow& t = *found;
  if (t.contact && frame.in_contact)
    ++eval_.true_positive;
  else if (!t.contact && frame.in_contact)
    ++eval_.false_positive;
  else if (t.contact && !frame.in_contact)
    ++eval_.false_negative;
  else
    ++eval_.true_negative;
  if (!(t.contact && frame.in_contact && frame.pose_valid)) return;
  const Eigen::Vector3d e = frame.point.p_WC - t.p_WC;
  const double err = e.norm();
  const bool shaft = (t.p_WC - t.p_WT).norm() > tip_radius_ + 1e-3;
  if (shaft) {
    ++eval_.shaft_true;
    if (frame.point.flags & contact::kShaftContact) ++eval_.shaft_flagged;
    shaft_errors_.Add(err);
  } else {
    tip_errors_.Add(err);
    tip_z_sq_sum_ += e.z() * e.z();
    bins_[0].Add(std::abs(t.psi), err);
    bins_[1].Add(std::abs(frame.theta_dot), err);
    bins_[2].Add(frame.rov_speed_m_s, err);
  }
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(frame.point.cov_W);
  if (ldlt.info() == Eigen::Success && ldlt.isPositive()) {
    const double n = e.dot(ldlt.solve(e));
    nees_in_ += n >= kChi2Low && n <= kChi2High;
    nees_sum_ += n;
    ++nees_n_;
  }
}

ContactEvaluation ContactEvaluator::Result() const {
  ContactEvaluation r = eval_;
  const double tp = r.true_positive;
  r.precision = tp + r.false_positive > 0 ? tp / (tp + r.false_positive) : 0.0;
  // Over every true contact of the log: a frame lost before the filter is missed.
  r.true_contact_frames = std::max(true_contacts_, r.true_positive + r.false_negative);
  r.missed_not_decoded = r.true_contact_frames - r.true_positive - r.false_negative;
  r.recall = r.true_contact_frames > 0 ? tp / r.true_contact_frames : 0.0;
  r.error = ComputeErrorStats(tip_errors_);
  r.shaft_error = ComputeErrorStats(shaft_errors_);
  if (tip_errors_.count() > 0)
    r.error_z_rms = std::sqrt(tip_z_sq_sum_ / static_cast<double>(tip_errors_.count()));
  r.nees_in_bounds = nees_n_ ? double(nees_in_) / double(nees_n_) : 0.0;
  r.nees_mean = nees_n_ ? nees_sum_ / double(nees_n_) : 0.0;
  for (const Bins& b : bins_) {
    BinnedError out;
    out.variable = b.variable;
    out.edges = b.edges;
    for (const ErrorAccumulator& e : b.errors) out.bins.push_back(ComputeErrorStats(e));
    r.binned.push_back(std::move(out));
  }
  return r;
}

std::string ContactEvaluation::BriefReport() const {
  std::ostringstream s;
  s.precision(4);
  s << "detection: precision " << precision << ", recall " << recall << " (TP "
    << true_positive << ", FP " << false_positive << ", FN " << false_negative;
  if (missed_not_decoded) s << " + " << missed_not_decoded << " not decoded";
  s << ")\n";
  s << "contact error (tip, " << error.count << "): RMS " << error.rms * 1e3
    << " mm, median " << error.median * 1e3 << " mm, p95 " << error.p95 * 1e3
    << " mm, max " << error.max * 1e3 << " mm\n";
  if (shaft_true)
    s << "shaft contacts: " << shaft_true << " frames, flagged " << shaft_flagged
      << ", RMS " << shaft_error.rms * 1e3 << " mm, max " << shaft_error.max * 1e3
      << " mm\n";
  s << "NEES in the 95 % bounds: " << nees_in_bounds * 100 << " % (mean " << nees_mean
    << ", expected 3)\n";
  return s.str();
}

}  // namespace feeler::evaluation

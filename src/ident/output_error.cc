#include "feeler/ident/output_error.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>

#include "feeler/common/error.h"

namespace feeler::ident {
namespace {

using cd = std::complex<double>;

constexpr double kMinLnZeta = -9.2;   // ζ ≥ 1e-4
constexpr double kMaxLnZeta = 1.1;    // ζ ≤ 3
constexpr double kMinLnOmega = -2.3;  // ω ≥ 0.1 rad/s
constexpr double kMaxLnOmega = 11.5;  // ω ≤ 1e5 rad/s

int NumPairs(const OeStructure& s) { return s.denominator_order / 2; }
constexpr double kMaxDelayMs = 20.0;

// Parameters of the poles only (pairs, real pole), then the delay if estimated.
int NumFactorParams(const OeStructure& s) {
  return 2 * NumPairs(s) + s.denominator_order % 2;
}
int NumPoleParams(const OeStructure& s) {
  return NumFactorParams(s) + (s.estimate_delay ? 1 : 0);
}
int RealPoleIndex(const OeStructure& s) { return 2 * NumPairs(s); }

double DelayNs(const OeStructure& s, const std::vector<double>& p) {
  return s.estimate_delay ? 1e6 * p[NumFactorParams(s)] : 1e9 * s.delay_s;
}

void ClampParams(const OeStructure& s, std::vector<double>* p) {
  for (int q = 0; q < NumPairs(s); ++q) {
    (*p)[2 * q] = std::clamp((*p)[2 * q], kMinLnOmega, kMaxLnOmega);
    (*p)[2 * q + 1] = std::clamp((*p)[2 * q + 1], kMinLnZeta, kMaxLnZeta);
  }
  if (s.denominator_order % 2)
    (*p)[RealPoleIndex(s)] = std::clamp((*p)[RealPoleIndex(s)], kMinLnOmega, kMaxLnOmega);
  if (s.estimate_delay)
    (*p)[NumFactorParams(s)] =
        std::clamp((*p)[NumFactorParams(s)], -kMaxDelayMs, kMaxDelayMs);
}

// Roots of D from the pole parameters (both of each pair).
std::vector<cd> PolesOf(const OeStructure& s, const std::vector<double>& p) {
  std::vector<cd> poles;
  for (int q = 0; q < NumPairs(s); ++q) {
    const double w = std::exp(p[2 * q]);
    double z = std::exp(p[2 * q + 1]);
    if (std::abs(z - 1.0) < 1e-6) z = 1.0 + 1e-6;  // keep the roots distinct
    if (z < 1.0) {
      const cd r(-z * w, w * std::sqrt(1.0 - z * z));
      poles.push_back(r);
      poles.push_back(std::conj(r));
    } else {
      const double d = w * std::sqrt(z * z - 1.0);
      poles.push_back(cd(-z * w + d, 0.0));
      poles.push_back(cd(-z * w - d, 0.0));
    }
  }
  if (s.denominator_order % 2) poles.push_back(cd(-std::exp(p[RealPoleIndex(s)]), 0.0));
  return poles;
}

// Monic D (highest power first) from the pole parameters.
Eigen::VectorXd DenominatorOf(const OeStructure& s, const std::vector<double>& p) {
  Eigen::VectorXd d = Eigen::VectorXd::Ones(1);
  auto times = [&d](const Eigen::VectorXd& f) {
    Eigen::VectorXd r = Eigen::VectorXd::Zero(d.size() + f.size() - 1);
    for (int i = 0; i < d.size(); ++i)
      for (int j = 0; j < f.size(); ++j) r[i + j] += d[i] * f[j];
    d = r;
  };
  for (int q = 0; q < NumPairs(s); ++q) {
    const double w = std::exp(p[2 * q]), z = std::exp(p[2 * q + 1]);
    times((Eigen::VectorXd(3) << 1.0, 2.0 * z * w, w * w).finished());
  }
  if (s.denominator_order % 2)
    times((Eigen::VectorXd(2) << 1.0, std::exp(p[RealPoleIndex(s)])).finished());
  return d;
}

cd PolyAt(const Eigen::VectorXd& c, cd s) {
  cd acc = 0.0;
  for (int i = 0; i < c.size(); ++i) acc = acc * s + c[i];
  return acc;
}

bool IsRealPole(cd p) { return std::abs(p.imag()) <= 1e-9 * std::abs(p); }

// The simulation of one pole set on the samples.
struct Simulation {
  Eigen::MatrixXd phi;  // rows: samples; columns: numerator, free terms, offset
  int num_numerator = 0;
};

class Problem {
 public:
  Problem(const HeldSignal& u, const std::vector<int64_t>& t_ns,
          const std::vector<double>& y, const OeStructure& s)
      : s_(s), t_ns_(t_ns), y_(Eigen::Map<const Eigen::VectorXd>(y.data(), y.size())) {
    // Commands: keep only changes.
    for (size_t j = 0; j < u.t_ns.size(); ++j)
      if (cmd_ns_.empty() || u.value[j] != cmd_u_.back()) {
        cmd_ns_.push_back(u.t_ns[j]);
        cmd_u_.push_back(u.value[j]);
      }
    // Value held at each sample (for a direct term).
    u_at_.resize(t_ns.size());
    size_t j = 0;
    double cur = cmd_u_.empty() ? 0.0 : cmd_u_.front();
    for (size_t i = 0; i < t_ns.size(); ++i) {
      while (j < cmd_ns_.size() && cmd_ns_[j] <= t_ns[i]) cur = cmd_u_[j++];
      u_at_[i] = cur;
    }
    if (s.prefilter.numerator.size() > 0) {
      prefilter_poles_ = s.prefilter.Poles();
      kn_ = s.prefilter.numerator;
      kd_lead_ = s.prefilter.denominator[0];
    } else {
      kn_ = Eigen::VectorXd::Ones(1);
    }
    // Drop leading zeros of the prefilter numerator (its order).
    int lead = 0;
    while (lead + 1 < kn_.size() && kn_[lead] == 0.0) ++lead;
    kn_ = kn_.tail(kn_.size() - lead).eval();
  }

  size_t size() const { return t_ns_.size(); }
  const Eigen::VectorXd& y() const { return y_; }

  // The first-order responses of pole p (forced from zero state at t_0 and
  // free e^{p(t − t_0)}) at every sample.
  void PoleResponses(cd p, double delay_ns, std::vector<cd>* forced,
                     std::vector<cd>* free) const {
    const size_t n = t_ns_.size();
    forced->resize(n);
    free->resize(n);
    const int64_t t0 = t_ns_.front();
    // Commands act at cmd_ns_ + delay: compare with the samples shifted back
    // by the delay (whole ns) and the fraction of a ns added to the last leg.
    const int64_t shift = static_cast<int64_t>(std::floor(delay_ns));
    const double frac = delay_ns - static_cast<double>(shift);
    size_t j =
        std::upper_bound(cmd_ns_.begin(), cmd_ns_.end(), t0 - shift) - cmd_ns_.begin();
    double ucur = j > 0 ? cmd_u_[j - 1] : (cmd_u_.empty() ? 0.0 : cmd_u_.front());
    bool started = false;  // a command has acted since t0
    cd x = 0.0;
    int64_t h_cached = -1;
    cd e_cached = 1.0, g_cached = 0.0;  // e^{ph}, (e^{ph} − 1)/p
    auto advance = [&](int64_t h, cd* e, cd* g) {
      if (h == h_cached) {
        *e = e_cached;
        *g = g_cached;
        return;
      }
      *e = std::exp(p * (1e-9 * static_cast<double>(h)));
      *g = (*e - 1.0) / p;
      h_cached = h;
      e_cached = *e;
      g_cached = *g;
    };
    // t: the last event in the samples' time shifted back by `shift`; the
    // first leg from t0 is shortened by frac when commands have acted.
    int64_t tt = t0 - shift;
    cd e_since_t0 = 1.0;  // e^{p (time of the last event − t0)}
    for (size_t i = 0; i < n; ++i) {
      const int64_t ti = t_ns_[i] - shift;
      while (j < cmd_ns_.size() && cmd_ns_[j] <= ti) {
        cd e, g;
        if (!started) {
          const double h = 1e-9 * (static_cast<double>(cmd_ns_[j] - tt) + frac);
          e = std::exp(p * h);
          g = (e - 1.0) / p;
          started = true;
        } else {
          advance(cmd_ns_[j] - tt, &e, &g);
        }
        x = e * x + ucur * g;
        e_since_t0 *= e;
        tt = cmd_ns_[j];
        ucur = cmd_u_[j];
        ++j;
      }
      const double h = 1e-9 * (static_cast<double>(ti - tt) - (started ? frac : 0.0));
      const cd e = std::exp(p * h);
      (*forced)[i] = e * x + ucur * (e - 1.0) / p;
      (*free)[i] = e_since_t0 * e;
    }
  }

  // Regressors for the pole parameters.
  void Regressors(const std::vector<double>& params, Eigen::MatrixXd* phi) const {
    std::vector<cd> sys_poles = PolesOf(s_, params);
    std::vector<cd> all = sys_poles;
    all.insert(all.end(), prefilter_poles_.begin(), prefilter_poles_.end());
    const int m = s_.numerator_order;
    const int q_order = static_cast<int>(all.size());
    const int kn_order = static_cast<int>(kn_.size()) - 1;
    // Columns.
    int num_free = 0;
    if (s_.initial_state) {
      for (const cd& p : all) {
        if (IsRealPole(p))
          num_free += 1;
        else if (p.imag() > 0)
          num_free += 2;
      }
    }
    const int cols = (m + 1) + num_free + (s_.offset ? 1 : 0);
    const size_t n = t_ns_.size();
    phi->setZero(static_cast<Eigen::Index>(n), cols);
    std::vector<cd>& forced = forced_;
    std::vector<cd>& free = free_;
    int free_col = m + 1;
    for (size_t a = 0; a < all.size(); ++a) {
      const cd p = all[a];
      const bool real = IsRealPole(p);
      if (!real && p.imag() < 0) continue;
      const cd pr = real ? cd(p.real(), 0.0) : p;
      PoleResponses(pr, DelayNs(s_, params), &forced, &free);
      // Q'(p) over all roots.
      cd dq = 1.0;
      for (size_t b = 0; b < all.size(); ++b)
        if (b != a) dq *= (pr - all[b]);
      const cd kn_p = PolyAt(kn_, pr) / kd_lead_;
      const double mult = real ? 1.0 : 2.0;
      cd pk = 1.0;
      for (int k = 0; k <= m; ++k, pk *= pr) {
        const cd rho = pk * kn_p / dq;
        for (size_t i = 0; i < n; ++i)
          (*phi)(static_cast<Eigen::Index>(i), k) += mult * (rho * forced[i]).real();
      }
      if (s_.initial_state) {
        for (size_t i = 0; i < n; ++i) {
          (*phi)(static_cast<Eigen::Index>(i), free_col) = free[i].real();
          if (!real) (*phi)(static_cast<Eigen::Index>(i), free_col + 1) = free[i].imag();
        }
        free_col += real ? 1 : 2;
      }
    }
    // Direct term when s^k K(s) has the order of the whole denominator.
    for (int k = 0; k <= m; ++k)
      if (k + kn_order == q_order)
        for (size_t i = 0; i < n; ++i)
          (*phi)(static_cast<Eigen::Index>(i), k) += kn_[0] / kd_lead_ * u_at_[i];
    if (s_.offset) phi->col(cols - 1).setOnes();
  }

  // Least squares on the rows in `rows`; β over all columns.
  bool Solve(const Eigen::MatrixXd& phi, const Eigen::VectorXd& y,
             const std::vector<int>& rows, Eigen::VectorXd* beta) const {
    const Eigen::Index c = phi.cols();
    Eigen::MatrixXd& a = a_;
    Eigen::VectorXd& b = b_;
    a.resize(static_cast<Eigen::Index>(rows.size()), c);
    b.resize(static_cast<Eigen::Index>(rows.size()));
    for (size_t r = 0; r < rows.size(); ++r) {
      a.row(static_cast<Eigen::Index>(r)) = phi.row(rows[r]);
      b[static_cast<Eigen::Index>(r)] = y[rows[r]];
    }
    Eigen::VectorXd scale(c);
    for (Eigen::Index k = 0; k < c; ++k) {
      const double nrm = a.col(k).norm();
      scale[k] = nrm > 0 ? 1.0 / nrm : 1.0;
      a.col(k) *= scale[k];
    }
    // Normal equations of the scaled columns (few columns, many rows), by a
    // pivoted decomposition: the columns are scaled to unit norm.
    const Eigen::MatrixXd ata = a.transpose() * a;
    const Eigen::VectorXd atb = a.transpose() * b;
    Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(ata);
    cod.setThreshold(1e-13);
    *beta = cod.solve(atb).cwiseProduct(scale);
    return beta->allFinite();
  }

  // Residual on `rows` after the projection; false on failure.
  bool Residual(const std::vector<double>& params, const std::vector<int>& rows,
                Eigen::VectorXd* r, Eigen::VectorXd* beta = nullptr,
                Eigen::MatrixXd* phi_out = nullptr) const {
    Eigen::MatrixXd& phi = phi_;
    Regressors(params, &phi);
    if (!phi.allFinite()) return false;
    Eigen::VectorXd b;
    if (!Solve(phi, y_, rows, &b)) return false;
    r->resize(static_cast<Eigen::Index>(rows.size()));
    for (size_t k = 0; k < rows.size(); ++k)
      (*r)[static_cast<Eigen::Index>(k)] = y_[rows[k]] - phi.row(rows[k]).dot(b);
    if (beta) *beta = b;
    if (phi_out) *phi_out = phi;
    return true;
  }

  double Cost(const std::vector<double>& params, const std::vector<int>& rows) const {
    Eigen::VectorXd r;
    if (!Residual(params, rows, &r)) return std::numeric_limits<double>::infinity();
    return r.squaredNorm();
  }

  // Levenberg–Marquardt on the pole parameters; returns iterations.
  int Minimise(std::vector<double>* params, const std::vector<int>& rows,
               int max_iterations) const {
    const int np = static_cast<int>(params->size());
    if (np == 0) return 0;
    Eigen::VectorXd r;
    if (!Residual(*params, rows, &r)) return 0;
    double cost = r.squaredNorm();
    double lambda = 1e-3;
    int it = 0;
    for (; it < max_iterations; ++it) {
      Eigen::MatrixXd J(r.size(), np);
      for (int l = 0; l < np; ++l) {
        std::vector<double> q = *params;
        const double h = 1e-6;
        q[l] += h;
        Eigen::VectorXd rl;
        if (!Residual(q, rows, &rl)) return it;
        J.col(l) = (rl - r) / h;
      }
      const Eigen::MatrixXd A = J.transpose() * J;
      const Eigen::VectorXd g = J.transpose() * r;
      bool accepted = false;
      double new_cost = cost;
      for (int tries = 0; tries < 12 && !accepted; ++tries) {
        Eigen::MatrixXd Ad = A;
        for (int l = 0; l < np; ++l) Ad(l, l) += lambda * std::max(A(l, l), 1e-12);
        Eigen::VectorXd step = -Ad.ldlt().solve(g);
        if (!step.allFinite()) {
          lambda *= 4;
          continue;
        }
        const double mx = step.cwiseAbs().maxCoeff();
        if (mx > 0.5) step *= 0.5 / mx;
        std::vector<double> q = *params;
        for (int l = 0; l < np; ++l) q[l] += step[l];
        ClampParams(s_, &q);
        Eigen::VectorXd rq;
        if (Residual(q, rows, &rq) && rq.squaredNorm() < cost) {
          new_cost = rq.squaredNorm();
          *params = q;
          r = rq;
          accepted = true;
          lambda = std::max(lambda / 3.0, 1e-9);
        } else {
          lambda *= 4.0;
        }
      }
      if (!accepted) break;
      const double gain = (cost - new_cost) / std::max(cost, 1e-300);
      cost = new_cost;
      if (gain < 1e-10) break;
    }
    return it;
  }

  const OeStructure& structure() const { return s_; }
  const std::vector<int64_t>& t_ns() const { return t_ns_; }

 private:
  OeStructure s_;
  const std::vector<int64_t>& t_ns_;
  Eigen::VectorXd y_;
  std::vector<int64_t> cmd_ns_;
  std::vector<double> cmd_u_;
  std::vector<double> u_at_;
  std::vector<cd> prefilter_poles_;
  Eigen::VectorXd kn_;
  double kd_lead_ = 1.0;
  // Work space, reused from call to call.
  mutable std::vector<cd> forced_, free_;
  mutable Eigen::MatrixXd phi_, a_;
  mutable Eigen::VectorXd b_;
};

double FitPercent(const Eigen::VectorXd& y, const Eigen::VectorXd& r,
                  const std::vector<int>& rows) {
  if (rows.empty()) return 0.0;
  double mean = 0.0;
  for (int k : rows) mean += y[k];
  mean /= static_cast<double>(rows.size());
  double den = 0.0;
  for (int k : rows) den += (y[k] - mean) * (y[k] - mean);
  if (!(den > 0.0)) return 0.0;
  return 100.0 * (1.0 - std::sqrt(r.squaredNorm() / den));
}

void SplitRows(const std::vector<int64_t>& t_ns, const OeOptions& o,
               std::vector<int>* train, std::vector<int>* validation) {
  train->clear();
  validation->clear();
  const int every =
      o.validation_fraction > 0
          ? std::max(2, static_cast<int>(std::lround(1.0 / o.validation_fraction)))
          : 0;
  for (size_t i = 0; i < t_ns.size(); ++i) {
    const int64_t block = static_cast<int64_t>(
        1e-9 * static_cast<double>(t_ns[i] - t_ns.front()) / o.block_s);
    if (every > 0 && block % every == every - 1)
      validation->push_back(static_cast<int>(i));
    else
      train->push_back(static_cast<int>(i));
  }
  if (validation->empty()) *validation = *train;
}

bool CheckInputs(const HeldSignal& u, const std::vector<int64_t>& t_ns,
                 const std::vector<double>& y, const OeStructure& s, const OeOptions& o,
                 std::string* error) {
  const std::string p = "FitOutputError: ";
  if (!o.IsValid(error)) return false;
  if (u.t_ns.empty() || u.t_ns.size() != u.value.size())
    return common::Fail(error, p + "the held input is empty or its sizes differ");
  if (t_ns.size() != y.size() || t_ns.size() < 16)
    return common::Fail(error, p + "need as many outputs as stamps, at least 16");
  for (size_t i = 1; i < t_ns.size(); ++i)
    if (t_ns[i] <= t_ns[i - 1])
      return common::Fail(error,
                          p + "sample stamps not increasing at " + std::to_string(i));
  for (size_t j = 1; j < u.t_ns.size(); ++j)
    if (u.t_ns[j] <= u.t_ns[j - 1])
      return common::Fail(error,
                          p + "input stamps not increasing at " + std::to_string(j));
  if (s.numerator_order < 0 || s.denominator_order < 1 || s.denominator_order > 16)
    return common::Fail(error, p + "orders: need m >= 0 and 1 <= n <= 16");
  const int kn = s.prefilter.numerator.size() ? s.prefilter.numerator_order() : 0;
  const int kd = s.prefilter.numerator.size() ? s.prefilter.denominator_order() : 0;
  if (s.numerator_order + kn > s.denominator_order + kd)
    return common::Fail(error,
                        p + "improper model (numerator order above the denominator's)");
  return true;
}

}  // namespace

bool OeOptions::IsValid(std::string* error) const {
  const std::string p = "OeOptions: ";
  if (!(validation_fraction >= 0.0 && validation_fraction <= 0.5))
    return common::Fail(error, p + "validation_fraction must be in [0, 0.5]");
  if (!(block_s > 0.0)) return common::Fail(error, p + "block_s must be > 0");
  if (max_iterations < 0) return common::Fail(error, p + "max_iterations must be >= 0");
  if (!(grid_ratio > 1.0)) return common::Fail(error, p + "grid_ratio must be > 1");
  if (!(grid_min_rad_s > 0.0 && grid_max_rad_s > grid_min_rad_s))
    return common::Fail(error, p + "need 0 < grid_min_rad_s < grid_max_rad_s");
  if (grid_zeta.empty()) return common::Fail(error, p + "grid_zeta is empty");
  for (double z : grid_zeta)
    if (!(z > 0.0)) return common::Fail(error, p + "grid_zeta values must be > 0");
  return true;
}

double OeFit::RelativeStd(double omega) const {
  const int m = structure.numerator_order;
  const int np = static_cast<int>(pole_params.size());
  if (covariance.rows() != m + 1 + np) return std::numeric_limits<double>::infinity();
  const cd s(0.0, omega);
  const Eigen::VectorXd num = model.numerator;
  const cd d = PolyAt(model.denominator, s);
  const cd h = PolyAt(num, s) / d;
  if (!(std::abs(h) > 0.0)) return std::numeric_limits<double>::infinity();
  Eigen::VectorXcd g(m + 1 + np);
  cd sk = 1.0;
  for (int k = 0; k <= m; ++k, sk *= s) g[k] = sk / d / h;
  for (int l = 0; l < np; ++l) {
    std::vector<double> q = pole_params;
    const double step = 1e-6;
    q[l] += step;
    const cd hq = PolyAt(num, s) / PolyAt(DenominatorOf(structure, q), s);
    g[m + 1 + l] = (hq - h) / step / h;
  }
  const Eigen::VectorXd gr = g.real(), gi = g.imag();
  const double var = gr.dot(covariance * gr) + gi.dot(covariance * gi);
  return std::sqrt(std::max(var, 0.0));
}

bool FitOutputError(const HeldSignal& u, const std::vector<int64_t>& t_ns,
                    const std::vector<double>& y, const OeStructure& s,
                    const std::vector<double>& initial, const OeOptions& o, OeFit* fit,
                    std::string* error) {
  *fit = OeFit();
  if (!CheckInputs(u, t_ns, y, s, o, error)) return false;
  const std::string p = "FitOutputError: ";
  if (static_cast<int>(initial.size()) != NumPoleParams(s))
    return common::Fail(error, p + "need " + std::to_string(NumPoleParams(s)) +
                                   " initial pole parameters");
  Problem prob(u, t_ns, y, s);
  std::vector<int> train, validation, all(t_ns.size());
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  SplitRows(t_ns, o, &train, &validation);
  std::vector<double> params = initial;
  ClampParams(s, &params);
  fit->iterations = prob.Minimise(&params, train, o.max_iterations);
  Eigen::VectorXd r_train, beta;
  Eigen::MatrixXd phi;
  if (!prob.Residual(params, train, &r_train, &beta, &phi))
    return common::Fail(error, p + "singular least-squares problem");
  fit->num_params = static_cast<int>(beta.size() + params.size());
  fit->num_train = train.size();
  fit->num_validation = validation.size();
  fit->fit_train_percent = FitPercent(prob.y(), r_train, train);
  Eigen::VectorXd r_val(static_cast<Eigen::Index>(validation.size()));
  for (size_t k = 0; k < validation.size(); ++k)
    r_val[static_cast<Eigen::Index>(k)] =
        prob.y()[validation[k]] - phi.row(validation[k]).dot(beta);
  fit->fit_validation_percent = FitPercent(prob.y(), r_val, validation);
  const double nv = static_cast<double>(validation.size());
  fit->bic_validation = nv * std::log(std::max(r_val.squaredNorm() / nv, 1e-300)) +
                        fit->num_params * std::log(nv);

  // Final model on all samples.
  if (o.validation_fraction > 0)
    fit->iterations += prob.Minimise(&params, all, o.max_iterations);
  Eigen::VectorXd r_all;
  if (!prob.Residual(params, all, &r_all, &beta, &phi))
    return common::Fail(error, p + "singular least-squares problem");
  fit->fit_all_percent = FitPercent(prob.y(), r_all, all);
  const double n = static_cast<double>(all.size());
  fit->noise_std = std::sqrt(r_all.squaredNorm() / n);
  fit->prediction.resize(all.size());
  for (size_t i = 0; i < all.size(); ++i)
    fit->prediction[i] =
        prob.y()[static_cast<Eigen::Index>(i)] - r_all[static_cast<Eigen::Index>(i)];
  fit->structure = s;
  fit->pole_params = params;
  fit->delay_s = 1e-9 * DelayNs(s, params);
  const int m = s.numerator_order;
  fit->model.denominator = DenominatorOf(s, params);
  fit->model.numerator.resize(m + 1);
  for (int k = 0; k <= m; ++k) fit->model.numerator[m - k] = beta[k];
  fit->modes = fit->model.Modes();

  // Covariance of all parameters, then the block of N's and the poles'.
  const int nb = static_cast<int>(beta.size()), np = static_cast<int>(params.size());
  Eigen::MatrixXd J(static_cast<Eigen::Index>(all.size()), nb + np);
  J.leftCols(nb) = -phi;
  for (int l = 0; l < np; ++l) {
    std::vector<double> q = params;
    const double h = 1e-6;
    q[l] += h;
    Eigen::MatrixXd phq;
    prob.Regressors(q, &phq);
    J.col(nb + l) = -(phq - phi) * beta / h;
  }
  Eigen::VectorXd scale(nb + np);
  for (int k = 0; k < nb + np; ++k) {
    const double nrm = J.col(k).norm();
    scale[k] = nrm > 0 ? 1.0 / nrm : 1.0;
    J.col(k) *= scale[k];
  }
  const double dof = std::max(1.0, n - (nb + np));
  const double sigma2 = r_all.squaredNorm() / dof;
  const Eigen::MatrixXd info = J.transpose() * J;
  const Eigen::MatrixXd cov_scaled =
      info.completeOrthogonalDecomposition().pseudoInverse() * sigma2;
  const Eigen::MatrixXd cov = scale.asDiagonal() * cov_scaled * scale.asDiagonal();
  fit->covariance.resize(m + 1 + np, m + 1 + np);
  std::vector<int> idx;
  for (int k = 0; k <= m; ++k) idx.push_back(k);
  for (int l = 0; l < np; ++l) idx.push_back(nb + l);
  for (size_t a = 0; a < idx.size(); ++a)
    for (size_t b = 0; b < idx.size(); ++b)
      fit->covariance(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) =
          cov(idx[a], idx[b]);
  return true;
}

std::vector<double> GridStart(const HeldSignal& u, const std::vector<int64_t>& t_ns,
                              const std::vector<double>& y, const OeStructure& s,
                              const std::vector<double>& fixed_in, const OeOptions& o) {
  const int total = NumFactorParams(s);
  std::vector<double> fixed = fixed_in;
  double delay_ms = 1e3 * s.delay_s;
  if (s.estimate_delay && static_cast<int>(fixed.size()) > total) delay_ms = fixed.back();
  if (static_cast<int>(fixed.size()) > total) fixed.resize(total);
  // A pole pair of a partial fit takes two slots even where `s` then has a
  // real pole: keep the pairs that fit.
  std::vector<double> best;
  const int missing = total - static_cast<int>(fixed.size());
  if (missing <= 0) {
    best = fixed;
  } else {
    Problem prob(u, t_ns, y, s);
    std::vector<int> train, validation;
    SplitRows(t_ns, o, &train, &validation);
    const bool pair = missing >= 2;
    const int searched = pair ? 2 : 1;
    std::vector<double> trial = fixed;
    trial.resize(total, 0.0);
    // Factors after the searched one start at the top of the grid.
    for (int l = static_cast<int>(fixed.size()) + searched; l < total; ++l)
      trial[l] = (l < RealPoleIndex(s) && l % 2 == 1) ? std::log(0.3)
                                                      : std::log(o.grid_max_rad_s);
    if (s.estimate_delay) trial.push_back(delay_ms);
    best = trial;
    double best_cost = std::numeric_limits<double>::infinity();
    const std::vector<double> zetas = pair ? o.grid_zeta : std::vector<double>{1.0};
    for (double w = o.grid_min_rad_s; w <= o.grid_max_rad_s; w *= o.grid_ratio)
      for (double z : zetas) {
        trial[fixed.size()] = std::log(w);
        if (pair) trial[fixed.size() + 1] = std::log(z);
        const double c = prob.Cost(trial, train);
        if (c < best_cost) {
          best_cost = c;
          best = trial;
        }
      }
    if (s.estimate_delay) best.pop_back();
  }
  if (s.estimate_delay) best.push_back(delay_ms);
  return best;
}

bool FitOutputErrorFromGrid(const HeldSignal& u, const std::vector<int64_t>& t_ns,
                            const std::vector<double>& y, const OeStructure& s,
                            const OeOptions& o, OeFit* fit, std::string* error) {
  if (!CheckInputs(u, t_ns, y, s, o, error)) return false;
  std::vector<double> params;
  std::vector<int> train, validation;
  SplitRows(t_ns, o, &train, &validation);
  // Factor by factor: pairs first, then the real pole.
  const int pairs = NumPairs(s);
  const int factors = pairs + s.denominator_order % 2;
  for (int f = 0; f < factors; ++f) {
    OeStructure partial = s;
    partial.denominator_order = f < pairs ? 2 * (f + 1) : s.denominator_order;
    const int kn = s.prefilter.numerator.size() ? s.prefilter.numerator_order() : 0;
    const int kd = s.prefilter.numerator.size() ? s.prefilter.denominator_order() : 0;
    partial.estimate_delay = false;
    partial.numerator_order = std::min(
        s.numerator_order,
        std::min(partial.denominator_order, partial.denominator_order + kd - kn));
    params = GridStart(u, t_ns, y, partial, params, o);
    Problem prob(u, t_ns, y, partial);
    prob.Minimise(&params, train, o.max_iterations);
  }
  if (s.estimate_delay) params.push_back(1e3 * s.delay_s);
  return FitOutputError(u, t_ns, y, s, params, o, fit, error);
}

std::vector<std::complex<double>> UnmodelledResponse(const HeldSignal& u, double delay_s,
                                                     const std::vector<int64_t>& t_ns,
                                                     const std::vector<double>& residual,
                                                     const std::vector<double>& omegas) {
  const size_t nw = omegas.size();
  std::vector<cd> out(nw, cd(std::numeric_limits<double>::quiet_NaN(), 0.0));
  if (t_ns.size() < 16 || residual.size() != t_ns.size() || u.t_ns.empty()) return out;
  const int64_t t0 = t_ns.front();
  const double total = 1e-9 * static_cast<double>(t_ns.back() - t0);
  auto rel = [&](int64_t t) { return 1e-9 * static_cast<double>(t - t0); };
  // The held input's pieces over [0, total] (times relative to t0).
  std::vector<double> edge, val;
  {
    size_t j = 0;
    while (j + 1 < u.t_ns.size() && rel(u.t_ns[j + 1]) + delay_s <= 0.0) ++j;
    edge.push_back(0.0);
    val.push_back(u.value[j]);
    for (++j; j < u.t_ns.size(); ++j) {
      const double t = rel(u.t_ns[j]) + delay_s;
      if (t >= total) break;
      if (u.value[j] == val.back()) continue;
      edge.push_back(t);
      val.push_back(u.value[j]);
    }
    edge.push_back(total);
  }
  std::vector<double> ts(t_ns.size()), quad(t_ns.size());
  for (size_t i = 0; i < t_ns.size(); ++i) ts[i] = rel(t_ns[i]);
  for (size_t i = 0; i < ts.size(); ++i)
    quad[i] = 0.5 * (ts[std::min(i + 1, ts.size() - 1)] - ts[i > 0 ? i - 1 : 0]);
  // Hann segments with half overlap (a log chirp's ends get their own
  // windows); cross and input spectra summed over segments and ±5 %.
  const int segments = 7;
  const double len = 2.0 * total / (segments + 1);
  const double big_omega = 2.0 * M_PI / len;
  std::vector<cd> num(nw, 0.0);
  std::vector<double> den(nw, 0.0);
  for (int sgm = 0; sgm < segments; ++sgm) {
    const double a = 0.5 * len * sgm, b = a + len;
    // Input pieces clipped to [a, b], mean removed.
    std::vector<double> pe, pv;
    for (size_t e = 0; e + 1 < edge.size(); ++e) {
      const double lo = std::max(edge[e], a), hi = std::min(edge[e + 1], b);
      if (hi <= lo) continue;
      if (pe.empty()) pe.push_back(lo);
      pe.push_back(hi);
      pv.push_back(val[e]);
    }
    if (pv.empty()) continue;
    double mean = 0.0;
    for (size_t e = 0; e < pv.size(); ++e) mean += pv[e] * (pe[e + 1] - pe[e]);
    mean /= (pe.back() - pe.front());
    const size_t i0 = std::lower_bound(ts.begin(), ts.end(), a) - ts.begin();
    const size_t i1 = std::upper_bound(ts.begin(), ts.end(), b) - ts.begin();
    std::vector<cd> U(nw), E(nw);
    for (size_t k = 0; k < nw; ++k) {
      const double w = omegas[k];
      // ∫ hann(t − a) e^{−jωt} over a piece, as three exponentials.
      const double nu[3] = {w, w - big_omega, w + big_omega};
      const cd c[3] = {0.5, -0.25 * std::exp(cd(0.0, -big_omega * a)),
                       -0.25 * std::exp(cd(0.0, big_omega * a))};
      cd acc = 0.0, prev[3], step[3];
      for (int q = 0; q < 3; ++q) prev[q] = std::exp(cd(0.0, -nu[q] * pe[0]));
      // Commands come at a few distinct intervals: e^{−jνΔ} is reused while
      // Δ repeats (to 0.1 ns), and the phase re-anchored every 256 pieces.
      double step_dt = -1.0;
      for (size_t e = 0; e < pv.size(); ++e) {
        const double dt = pe[e + 1] - pe[e];
        const bool reuse = std::abs(dt - step_dt) < 1e-10 && (e & 255) != 0;
        if (!reuse) {
          step_dt = dt;
          for (int q = 0; q < 3; ++q) step[q] = std::exp(cd(0.0, -nu[q] * dt));
        }
        cd piece = 0.0;
        for (int q = 0; q < 3; ++q) {
          const cd next =
              reuse ? prev[q] * step[q] : std::exp(cd(0.0, -nu[q] * pe[e + 1]));
          piece += c[q] * (std::abs(nu[q]) > 1e-12 ? (prev[q] - next) / cd(0.0, nu[q])
                                                   : cd(pe[e + 1] - pe[e], 0.0));
          prev[q] = next;
        }
        acc += (pv[e] - mean) * piece;
      }
      U[k] = acc;
      cd ek = 0.0;
      for (size_t i = i0; i < i1; ++i) {
        const double hann = 0.5 - 0.5 * std::cos(big_omega * (ts[i] - a));
        ek += residual[i] * hann * quad[i] * std::exp(cd(0.0, -w * ts[i]));
      }
      E[k] = ek;
    }
    for (size_t k = 0; k < nw; ++k)
      for (size_t l = 0; l < nw; ++l)
        if (std::abs(std::log(omegas[l] / omegas[k])) <= 0.05) {
          num[k] += E[l] * std::conj(U[l]);
          den[k] += std::norm(U[l]);
        }
  }
  for (size_t k = 0; k < nw; ++k)
    if (den[k] > 0.0) out[k] = num[k] / den[k];
  return out;
}

std::vector<double> SimulateHeldModel(const HeldSignal& u,
                                      const std::vector<int64_t>& t_ns,
                                      const TransferFunction& model) {
  std::vector<double> out;
  std::string e;
  if (!model.IsValid(&e) || t_ns.empty() || u.t_ns.empty()) return out;
  // As the structure with N fixed: K = model, N/D = 1 would need a pole; use
  // the model's own poles with the numerator as the linear part.
  OeStructure s;
  s.prefilter = model;
  s.numerator_order = 0;
  s.denominator_order = 0;
  s.offset = false;
  s.initial_state = false;
  // Pole parameters are empty (denominator order 0): only K's poles.
  std::vector<double> y(t_ns.size(), 0.0);
  Problem prob(u, t_ns, y, s);
  Eigen::MatrixXd phi;
  prob.Regressors({}, &phi);
  out.resize(t_ns.size());
  for (size_t i = 0; i < t_ns.size(); ++i) out[i] = phi(static_cast<Eigen::Index>(i), 0);
  return out;
}

}  // namespace feeler::ident

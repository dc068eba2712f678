#include "feeler/estimation/calibration.h"

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include "estimation/calibration_factors.h"
#include "feeler/common/check.h"

namespace feeler::estimation {
namespace {

constexpr const char* kStateIds[] = {"stiffness_scale", "encoder_offset", "ft_bias_drift",
                                     "time_offset", "mocap_lever_arm"};

bool* Switch(CalibrationOptions* o, const std::string& id) {
  if (id == "stiffness_scale") return &o->stiffness_scale;
  if (id == "encoder_offset") return &o->encoder_offset;
  if (id == "ft_bias_drift") return &o->ft_bias;
  if (id == "time_offset") return &o->time_offset;
  if (id == "mocap_lever_arm") return &o->lever_arm;
  return nullptr;
}

}  // namespace

bool CalibrationOptions::SetStates(const std::string& list, std::string* error) {
  CalibrationOptions o = *this;
  for (const char* id : kStateIds) *Switch(&o, id) = false;
  if (list == "all") {
    for (const char* id : kStateIds) *Switch(&o, id) = true;
  } else if (list != "none") {
    std::stringstream s(list);
    for (std::string id; std::getline(s, id, ',');) {
      bool* sw = Switch(&o, id);
      if (sw == nullptr) {
        if (error)
          *error = "calibration state '" + id +
                   "': must be none, all or a comma list of stiffness_scale, "
                   "encoder_offset, ft_bias_drift, time_offset, mocap_lever_arm";
        return false;
      }
      *sw = true;
    }
  }
  *this = o;
  priors.states = StatesString();
  return true;
}

std::string CalibrationOptions::StatesString() const {
  std::string out;
  CalibrationOptions copy = *this;
  for (const char* id : kStateIds) {
    if (!*Switch(&copy, id)) continue;
    if (!out.empty()) out += ",";
    out += id;
  }
  return out.empty() ? "none" : out;
}

CalibrationOptions CalibrationOptions::FromConfig(const config::SystemConfig& system) {
  const config::CalibrationConfig& c = system.estimation.calibration;
  CalibrationOptions o;
  // The config's loader checked the list (CalibrationConfig::StatesValid).
  FEELER_CHECK(o.SetStates(c.states, nullptr))
      << "estimation.calibration.states: " << c.states;
  o.priors = c;
  o.priors.states = o.StatesString();
  o.lever_arm_prior_m = system.sensors.mocap.p_BM_m;
  return o;
}

bool CalibrationOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(priors.stiffness_scale_std > 0 && priors.encoder_offset_std_rad > 0 &&
        priors.time_offset_std_s > 0 && priors.lever_arm_std_m > 0 &&
        priors.ft_bias_std_N_m > 0 && priors.ft_bias_walk_N_m_sqrt_s > 0))
    return fail("calibration: prior std must be > 0");
  if (!(priors.ft_bias_knot_interval_s >= 0.05))
    return fail("calibration.ft_bias_knot_interval_s: must be >= 0.05 s");
  if (!(priors.observable_std_ratio > 0 && priors.observable_std_ratio < 1))
    return fail("calibration.observable_std_ratio: must be in (0, 1)");
  if (!lever_arm_prior_m.allFinite()) return fail("calibration: lever arm prior");
  if (!(priors.stiffness_scale_prior > 0 && std::isfinite(priors.stiffness_scale_prior) &&
        std::isfinite(priors.encoder_offset_prior_rad) &&
        std::isfinite(priors.time_offset_prior_s) &&
        std::isfinite(priors.ft_bias_prior_N_m)))
    return fail("calibration: prior means must be finite (stiffness scale > 0)");
  return true;
}

const CalibrationEstimate* CalibrationResult::Find(const std::string& name) const {
  for (const CalibrationEstimate& e : estimates)
    if (e.name == name) return &e;
  return nullptr;
}

CalibrationEstimate TrackedFtBiasDrift(
    const std::vector<TrackedFtBiasSample>& free_frames, double rate_prior_std_N_m_s,
    double rate_walk_N_m_s_sqrt_s, double observable_std_ratio) {
  CalibrationEstimate e;
  e.name = "ft_bias_tracked_drift_N_m_s";
  e.source = "contact_filter";
  e.estimated = true;
  e.prior = 0.0;
  const size_t n = free_frames.size();
  const double T =
      n > 1 ? (free_frames.back().stamp_ns - free_frames.front().stamp_ns) * 1e-9 : 0.0;
  e.prior_std = std::sqrt(rate_prior_std_N_m_s * rate_prior_std_N_m_s +
                          rate_walk_N_m_s_sqrt_s * rate_walk_N_m_s_sqrt_s * T);
  e.std = e.model_std = e.prior_std;
  if (n < 2) return e;
  // The settling: the filter starts from its prior (b = 0 within the moment
  // noise, the rate within rate_prior) and the decoder's zero may be off by
  // the first sweep's moment; the rate's σ falls to its steady value as the
  // start is forgotten.
  const double rate_var_end = free_frames.back().rate_var;
  size_t first = 0;
  while (first < n && !(free_frames[first].rate_var <= 4.0 * rate_var_end)) ++first;
  constexpr size_t kMinFrames = 10;
  constexpr double kMinSpanS = 2.0;
  if (first >= n || n - first < kMinFrames) return e;
  const int64_t t0 = free_frames[first].stamp_ns;
  const double span = (free_frames.back().stamp_ns - t0) * 1e-9;
  if (!(span >= kMinSpanS)) return e;
  // Least-squares line b = a + r (t − t̄).
  double st = 0.0, sb = 0.0;
  for (size_t i = first; i < n; ++i) {
    st += (free_frames[i].stamp_ns - t0) * 1e-9;
    sb += free_frames[i].b_N_m;
  }
  const double m = static_cast<double>(n - first);
  const double t_mean = st / m, b_mean = sb / m;
  double stt = 0.0, stb = 0.0;
  for (size_t i = first; i < n; ++i) {
    const double dt = (free_frames[i].stamp_ns - t0) * 1e-9 - t_mean;
    stt += dt * dt;
    stb += dt * (free_frames[i].b_N_m - b_mean);
  }
  if (!(stt > 0)) return e;
  const double rate = stb / stt;
  double ss = 0.0;
  for (size_t i = first; i < n; ++i) {
    const double dt = (free_frames[i].stamp_ns - t0) * 1e-9 - t_mean;
    const double r = free_frames[i].b_N_m - (b_mean + rate * dt);
    ss += r * r;
  }
  const double model_var =
      (free_frames[first].b_var + free_frames.back().b_var) / (span * span);
  const double scatter_var = 2.0 * (ss / m) / (span * span);
  if (!std::isfinite(rate) || !(model_var > 0) || !std::isfinite(scatter_var)) return e;
  e.value = rate;
  e.model_std = std::sqrt(model_var);
  e.std = std::sqrt(std::max(model_var, scatter_var));
  e.observable = e.model_std <= observable_std_ratio * e.prior_std;
  return e;
}

void AddTrackedFtBias(const CalibrationEstimate& tracked, CalibrationResult* result) {
  const CalibrationEstimate* residual = result->Find("ft_bias_residual_drift_N_m_s");
  if (residual == nullptr) return;
  // The contacts are corrected by the filter's zero alone (the knots are not
  // applied to them): the total is the tracked drift, the residual reported
  // beside it.
  CalibrationEstimate total = tracked;
  total.name = "ft_bias_drift_N_m_s";
  result->estimates.push_back(tracked);
  result->estimates.push_back(total);
}

namespace internal {

Eigen::Vector3d GyroAt(const std::vector<ImuSample>& imu, int64_t t_ns) {
  FEELER_ESTIMATION_CHECK(!imu.empty(), "GyroAt needs IMU samples");
  auto it =
      std::lower_bound(imu.begin(), imu.end(), t_ns,
                       [](const ImuSample& a, int64_t t) { return a.stamp_ns < t; });
  if (it == imu.begin()) return it->w_B_rad_s;
  if (it == imu.end()) return imu.back().w_B_rad_s;
  const ImuSample& a = *(it - 1);
  const double s = static_cast<double>(t_ns - a.stamp_ns) /
                   static_cast<double>(it->stamp_ns - a.stamp_ns);
  return a.w_B_rad_s + s * (it->w_B_rad_s - a.w_B_rad_s);
}

namespace {

using RowMajorMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// The Jacobian (tangent columns of `columns` in that order; other blocks
// held) and the residuals of the residual blocks `ids` in that order, robust
// losses applied as in the solve, as ceres::Problem::Evaluate gives them, but
// block by block (Problem::Evaluate builds a compressed-row structure of its
// own and copies it out: two thirds of the covariance's time on calib_wall).
// Each row's columns ascending. False when a residual block fails.
bool EvaluateJacobian(const ceres::Problem& problem, const std::vector<double*>& columns,
                      const std::vector<ceres::ResidualBlockId>& ids, ceres::CRSMatrix* J,
                      std::vector<double>* residuals) {
  std::unordered_map<const double*, std::pair<int, int>> column_of;  // offset, size
  int n = 0;
  for (double* b : columns) {
    const int size = problem.ParameterBlockTangentSize(b);
    column_of.emplace(b, std::make_pair(n, size));
    n += size;
  }
  J->num_cols = n;
  J->num_rows = 0;
  J->rows.assign(1, 0);
  J->cols.clear();
  J->values.clear();
  residuals->clear();
  std::vector<double*> blocks;
  std::vector<RowMajorMatrix> Jb;
  std::vector<double*> jacobians;
  std::vector<std::pair<int, int>>
      at;  // (column offset, index) of the blocks with columns
  std::vector<double> r;
  for (ceres::ResidualBlockId id : ids) {
    problem.GetParameterBlocksForResidualBlock(id, &blocks);
    const int m = problem.GetCostFunctionForResidualBlock(id)->num_residuals();
    Jb.resize(blocks.size());
    jacobians.assign(blocks.size(), nullptr);
    at.clear();
    for (size_t j = 0; j < blocks.size(); ++j) {
      const auto c = column_of.find(blocks[j]);
      if (c == column_of.end()) continue;
      Jb[j].resize(m, c->second.second);
      jacobians[j] = Jb[j].data();
      at.emplace_back(c->second.first, static_cast<int>(j));
    }
    std::sort(at.begin(), at.end());
    r.resize(static_cast<size_t>(m));
    double cost = 0.0;
    if (!problem.EvaluateResidualBlock(id, true, &cost, r.data(), jacobians.data()))
      return false;
    for (int i = 0; i < m; ++i) {
      for (const auto& [offset, j] : at) {
        const RowMajorMatrix& Jj = Jb[static_cast<size_t>(j)];
        for (int c = 0; c < Jj.cols(); ++c) {
          J->cols.push_back(offset + c);
          J->values.push_back(Jj(i, c));
        }
      }
      J->rows.push_back(static_cast<int>(J->cols.size()));
      residuals->push_back(r[static_cast<size_t>(i)]);
    }
    J->num_rows += m;
  }
  return true;
}

// The last `m` columns of H⁻¹ (H = JᵀJ, n × m) by a sparse LDLT of the whole
// H: the reference of SchurCovariance. False when H is not positive definite.
// `block_begin`: the parameter blocks' first columns, and n last. The
// fill-reducing ordering runs on the blocks, each block's columns kept
// together (every column of a block has the same rows in J): Eigen's AMD on
// the columns took 25 s of the 1 h pool_wall log's 28 s covariance (factor
// 13.7 M entries), on the block graph 0.6 s and the factorisation 1.7 s
// (13.5 M entries).
bool SparseCovariance(const ceres::CRSMatrix& J, int m,
                      const std::vector<int>& block_begin, Eigen::MatrixXd* X) {
  // Ceres's CRS read in place, copied column-major (the copy sorts each
  // column's rows; the triplet route's sort cost as much as JᵀJ).
  const Eigen::Map<const Eigen::SparseMatrix<double, Eigen::RowMajor, int>> Jr(
      J.num_rows, J.num_cols, static_cast<int>(J.values.size()), J.rows.data(),
      J.cols.data(), J.values.data());
  Eigen::SparseMatrix<double> H;
  {
    const Eigen::SparseMatrix<double> Js = Jr;
    H = Js.transpose() * Js;
  }
  const int n = J.num_cols;
  Eigen::MatrixXd E = Eigen::MatrixXd::Zero(n, m);
  for (int c = 0; c < m; ++c) E(n - m + c, c) = 1.0;
  const int nb = static_cast<int>(block_begin.size()) - 1;
  if (nb < 1 || block_begin.front() != 0 || block_begin.back() != n) return false;
  // The block graph: block b's neighbours are the blocks of its first
  // column's rows in H (ascending, so each block once).
  std::vector<int> block_of(static_cast<size_t>(n));
  for (int b = 0; b < nb; ++b)
    for (int c = block_begin[static_cast<size_t>(b)];
         c < block_begin[static_cast<size_t>(b) + 1]; ++c)
      block_of[static_cast<size_t>(c)] = b;
  std::vector<Eigen::Triplet<double>> edges;
  for (int b = 0; b < nb; ++b) {
    const int c = block_begin[static_cast<size_t>(b)];
    int last = -1;
    for (Eigen::SparseMatrix<double>::InnerIterator it(H, c); it; ++it) {
      const int a = block_of[static_cast<size_t>(it.row())];
      if (a != last) edges.emplace_back(a, b, 1.0);
      last = a;
    }
  }
  Eigen::SparseMatrix<double> G(nb, nb);
  G.setFromTriplets(edges.begin(), edges.end());
  edges.clear();
  edges.shrink_to_fit();
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> block_pinv;
  Eigen::AMDOrdering<int>()(G, block_pinv);  // new position -> block
  // The columns' order (new position -> column), each block's together.
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> pinv(n);
  for (int k = 0, p = 0; k < nb; ++k) {
    const int b = block_pinv.indices()[k];
    for (int c = block_begin[static_cast<size_t>(b)];
         c < block_begin[static_cast<size_t>(b) + 1]; ++c)
      pinv.indices()[p++] = c;
  }
  const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> P = pinv.inverse();
  Eigen::SparseMatrix<double> Hp;
  Hp = H.selfadjointView<Eigen::Lower>().twistedBy(P);
  H.resize(0, 0);
  H.data().squeeze();
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower,
                        Eigen::NaturalOrdering<int>>
      ldlt(Hp);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0).all()) return false;
  const Eigen::MatrixXd Y = ldlt.solve(P * E);
  *X = P.inverse() * Y;
  return X->allFinite();
}

// The same columns of H⁻¹ without assembling or factoring H: the columns are
// a chain of keyframes (keyframe k's columns [begin[k], begin[k + 1]), every
// row on one keyframe or two consecutive ones) followed by s others (the
// patches, the calibration states: their last m columns wanted). H's blocks
// are accumulated row group by row group (the consecutive rows of one
// residual block share their columns), the diagonal D_k, the chain's B_k =
// H(k, k+1), the coupling C_k = H(k, S) and H_SS; the keyframes are
// eliminated in time order, as BlockTridiagonalMarginals (batch_smoother.cc)
// does,
//   D̃_0 = D_0, F_0 = C_0,
//   D̃_{k+1} = D_{k+1} − B_kᵀ D̃_k⁻¹ B_k,  F_{k+1} = C_{k+1} − B_kᵀ D̃_k⁻¹ F_k,
//   S = H_SS − Σ_k F_kᵀ D̃_k⁻¹ F_k                (the Schur complement onto S),
// so X_S = S⁻¹ E (E the last m columns of the identity) and, back along the
// chain, X_{N−1} = −Φ_{N−1} X_S, X_k = −Φ_k X_S − G_k X_{k+1} with Φ_k =
// D̃_k⁻¹ F_k and G_k = D̃_k⁻¹ B_k. The cost is N (15³ + 15² a + 15 a²), a the
// other columns met so far, in place of a sparse factorisation of the whole
// H. False when a row couples keyframes that are not consecutive or a pivot
// is not positive definite.
bool SchurCovariance(const ceres::CRSMatrix& J, const std::vector<int>& begin, int m,
                     Eigen::MatrixXd* X) {
  const int N = static_cast<int>(begin.size()) - 1;
  const int nK = begin.back(), n = J.num_cols, s = n - nK;
  if (N < 1 || s < m) return false;
  std::vector<int> key(static_cast<size_t>(nK)), local(static_cast<size_t>(nK));
  for (int k = 0; k < N; ++k)
    for (int c = begin[k]; c < begin[k + 1]; ++c) {
      key[static_cast<size_t>(c)] = k;
      local[static_cast<size_t>(c)] = c - begin[k];
    }
  auto width = [&](int k) { return begin[k + 1] - begin[k]; };
  // The other columns in the order of the first keyframe they share a row
  // with (never: last): F_k is zero beyond the a_k columns first met at or
  // before k (F_{k+1} = C_{k+1} − B_kᵀ Φ_k), so keyframe k costs 15 a_k² in
  // place of 15 s² (the patches and knots are met one after another).
  std::vector<int> first(static_cast<size_t>(s), N);
  for (int i = 0; i < J.num_rows; ++i) {
    int k_min = N;
    for (int p = J.rows[i]; p < J.rows[i + 1]; ++p)
      if (J.cols[p] < nK) k_min = std::min(k_min, key[static_cast<size_t>(J.cols[p])]);
    if (k_min == N) continue;
    for (int p = J.rows[i]; p < J.rows[i + 1]; ++p)
      if (J.cols[p] >= nK) {
        int& f = first[static_cast<size_t>(J.cols[p] - nK)];
        f = std::min(f, k_min);
      }
  }
  std::vector<int> order(static_cast<size_t>(s)), pos(static_cast<size_t>(s));
  for (int c = 0; c < s; ++c) order[static_cast<size_t>(c)] = c;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return first[static_cast<size_t>(a)] < first[static_cast<size_t>(b)];
  });
  for (int c = 0; c < s; ++c) pos[static_cast<size_t>(order[static_cast<size_t>(c)])] = c;
  std::vector<int> active(static_cast<size_t>(N));  // a_k
  double f_entries = 0.0;
  for (int k = 0, a = 0; k < N; ++k) {
    while (a < s && first[static_cast<size_t>(order[static_cast<size_t>(a)])] <= k) ++a;
    active[static_cast<size_t>(k)] = a;
    f_entries += static_cast<double>(width(k)) * a;
  }
  // Every F_k is kept for the back-substitution: Σ 15 a_k doubles. The Mz
  // zero's knots (one per 2 s) and the patches are met one after another, so
  // a_k grows along the log and the sum with its square (1 h with the knots:
  // ≈ 1 800 of them, ≈ 8 GB and ≈ 1e12 flops), while the sparse LDLT keeps
  // each knot beside its keyframes. Past 5e7 entries (400 MB) the sparse
  // factorisation is the cheaper one.
  constexpr double kMaxDenseEntries = 5e7;
  if (f_entries > kMaxDenseEntries) return false;
  std::vector<Eigen::MatrixXd> D(static_cast<size_t>(N)), B(static_cast<size_t>(N)),
      F(static_cast<size_t>(N));
  for (int k = 0; k < N; ++k) {
    D[k].setZero(width(k), width(k));
    F[k].setZero(width(k), active[static_cast<size_t>(k)]);
    if (k + 1 < N) B[k].setZero(width(k), width(k + 1));
  }
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(s, s);  // in the order `order`
  Eigen::MatrixXd Hb;
  for (int i = 0; i < J.num_rows;) {
    const int* cols = J.cols.data() + J.rows[i];
    const int nc = J.rows[i + 1] - J.rows[i];
    int i2 = i + 1;
    while (i2 < J.num_rows && J.rows[i2 + 1] - J.rows[i2] == nc &&
           std::equal(cols, cols + nc, J.cols.data() + J.rows[i2]))
      ++i2;
    const Eigen::Map<const RowMajorMatrix> Jb(J.values.data() + J.rows[i], i2 - i, nc);
    Hb.noalias() = Jb.transpose() * Jb;
    for (int a = 0; a < nc; ++a) {
      const int ca = cols[a];
      for (int b = 0; b < nc; ++b) {
        const int cb = cols[b];
        const double h = Hb(a, b);
        if (ca < nK) {
          const int ka = key[static_cast<size_t>(ca)],
                    la = local[static_cast<size_t>(ca)];
          if (cb >= nK) {
            F[ka](la, pos[static_cast<size_t>(cb - nK)]) += h;
            continue;
          }
          const int kb = key[static_cast<size_t>(cb)],
                    lb = local[static_cast<size_t>(cb)];
          if (kb == ka)
            D[ka](la, lb) += h;
          else if (kb == ka + 1)
            B[ka](la, lb) += h;
          else if (ka != kb + 1)
            return false;
        } else if (cb >= nK) {
          S(pos[static_cast<size_t>(ca - nK)], pos[static_cast<size_t>(cb - nK)]) += h;
        }
      }
    }
    i = i2;
  }
  // Forward: F_k becomes Φ_k, B_k becomes G_k.
  Eigen::LLT<Eigen::MatrixXd> pivot;
  for (int k = 0; k < N; ++k) {
    const int a = active[static_cast<size_t>(k)];
    pivot.compute(D[k]);
    if (pivot.info() != Eigen::Success) return false;
    Eigen::MatrixXd Phi = pivot.solve(F[k]);
    S.topLeftCorner(a, a).noalias() -= F[k].transpose() * Phi;
    if (k + 1 < N) {
      Eigen::MatrixXd G = pivot.solve(B[k]);
      D[k + 1].noalias() -= B[k].transpose() * G;
      F[k + 1].leftCols(a).noalias() -= B[k].transpose() * Phi;
      B[k] = std::move(G);
    }
    F[k] = std::move(Phi);
    D[k].resize(0, 0);
  }
  Eigen::LLT<Eigen::MatrixXd> schur(S);
  if (schur.info() != Eigen::Success) return false;
  X->setZero(n, m);
  Eigen::MatrixXd E = Eigen::MatrixXd::Zero(s, m);
  for (int c = 0; c < m; ++c) E(pos[static_cast<size_t>(s - m + c)], c) = 1.0;
  const Eigen::MatrixXd XS = schur.solve(E);  // in the order `order`
  for (int c = 0; c < s; ++c) X->row(nK + order[static_cast<size_t>(c)]) = XS.row(c);
  for (int k = N; k-- > 0;) {
    auto Xk = X->middleRows(begin[k], width(k));
    Xk.noalias() = -F[k] * XS.topRows(active[static_cast<size_t>(k)]);
    if (k + 1 < N) Xk.noalias() -= B[k] * X->middleRows(begin[k + 1], width(k + 1));
  }
  return X->allFinite();
}

}  // namespace

CalibrationProblem::CalibrationProblem(const CalibrationOptions& options)
    : options_(options) {
  std::string error;
  FEELER_ESTIMATION_CHECK(options.IsValid(&error), error.c_str());
  for (int a = 0; a < 3; ++a) lever_[a] = options.lever_arm_prior_m[a];
  contact_[0] = options.priors.encoder_offset_prior_rad;
  contact_[1] = options.priors.stiffness_scale_prior;
  contact_[2] = options.priors.time_offset_prior_s;
}

void CalibrationProblem::AddTo(ceres::Problem* problem, int64_t t0_ns, int64_t t1_ns) {
  const CalibrationOptions& o = options_;
  // Contact block (δθ, s, τ): the states not estimated held at their prior.
  problem->AddParameterBlock(contact_, 3);
  std::vector<int> held;
  if (!o.encoder_offset) held.push_back(0);
  if (!o.stiffness_scale) held.push_back(1);
  if (!o.time_offset) held.push_back(2);
  if (held.size() == 3) {
    problem->SetParameterBlockConstant(contact_);
  } else {
    if (!held.empty()) {
      contact_manifold_ = std::make_unique<ceres::SubsetManifold>(3, held);
      problem->SetManifold(contact_, contact_manifold_.get());
    }
    problem->AddResidualBlock(
        VectorPrior<3>::Create(
            Eigen::Vector3d(o.priors.encoder_offset_prior_rad,
                            o.priors.stiffness_scale_prior, o.priors.time_offset_prior_s),
            Eigen::Vector3d(o.priors.encoder_offset_std_rad, o.priors.stiffness_scale_std,
                            o.priors.time_offset_std_s)),
        nullptr, contact_);
  }
  // Lever arm.
  problem->AddParameterBlock(lever_, 3);
  if (o.lever_arm) {
    problem->AddResidualBlock(
        VectorPrior<3>::Create(o.lever_arm_prior_m,
                               Eigen::Vector3d::Constant(o.priors.lever_arm_std_m)),
        nullptr, lever_);
  } else {
    problem->SetParameterBlockConstant(lever_);
  }
  // Mz zero knots: two held at zero without ft_bias.
  const double span_s = std::max(1e-9, (t1_ns - t0_ns) * 1e-9);
  const int intervals =
      o.ft_bias
          ? std::max(
                1, static_cast<int>(std::ceil(span_s / o.priors.ft_bias_knot_interval_s)))
          : 1;
  knots_.assign(static_cast<size_t>(intervals) + 1,
                o.ft_bias ? o.priors.ft_bias_prior_N_m : 0.0);
  knot_stamps_ns_.resize(knots_.size());
  for (size_t k = 0; k < knots_.size(); ++k)
    knot_stamps_ns_[k] =
        t0_ns + static_cast<int64_t>(std::llround(static_cast<double>(t1_ns - t0_ns) *
                                                  static_cast<double>(k) / intervals));
  for (double& b : knots_) {
    problem->AddParameterBlock(&b, 1);
    if (!o.ft_bias) problem->SetParameterBlockConstant(&b);
  }
  if (o.ft_bias) {
    problem->AddResidualBlock(
        VectorPrior<1>::Create(
            Eigen::Matrix<double, 1, 1>::Constant(o.priors.ft_bias_prior_N_m),
            Eigen::Matrix<double, 1, 1>::Constant(o.priors.ft_bias_std_N_m)),
        nullptr, &knots_[0]);
    for (size_t k = 0; k + 1 < knots_.size(); ++k)
      problem->AddResidualBlock(
          ScalarWalk::Create((knot_stamps_ns_[k + 1] - knot_stamps_ns_[k]) * 1e-9,
                             o.priors.ft_bias_walk_N_m_sqrt_s),
          nullptr, &knots_[k], &knots_[k + 1]);
  }
  contact_added_ = true;
}

void CalibrationProblem::KnotsAt(int64_t t_ns, double** b_a, double** b_b, double* w) {
  FEELER_ESTIMATION_CHECK(contact_added_, "KnotsAt before AddTo");
  auto it = std::upper_bound(knot_stamps_ns_.begin(), knot_stamps_ns_.end(), t_ns);
  size_t k = it == knot_stamps_ns_.begin()
                 ? 0
                 : static_cast<size_t>(it - knot_stamps_ns_.begin()) - 1;
  k = std::min(k, knots_.size() - 2);
  const double s = static_cast<double>(t_ns - knot_stamps_ns_[k]) /
                   static_cast<double>(knot_stamps_ns_[k + 1] - knot_stamps_ns_[k]);
  *b_a = &knots_[k];
  *b_b = &knots_[k + 1];
  *w = std::clamp(s, 0.0, 1.0);
}

void CalibrationProblem::NoteContact(ceres::ResidualBlockId id, int tap) {
  contact_clusters_[id] = tap;
}

void CalibrationProblem::Finish(ceres::Problem* problem,
                                const std::vector<std::vector<double*>>& chain,
                                CalibrationResult* out) const {
  const CalibrationOptions& o = options_;
  *out = CalibrationResult();
  // The estimated scalars, in the order of CalibrationResult::estimates, each
  // with the tangent column it has among the calibration columns.
  struct Entry {
    CalibrationEstimate e;
    int column = -1;
  };
  std::vector<Entry> entries;
  int column = 0;
  const double* const cal = contact_;
  const char* contact_names[3] = {"encoder_offset_rad", "stiffness_scale",
                                  "time_offset_s"};
  const bool contact_on[3] = {o.encoder_offset, o.stiffness_scale, o.time_offset};
  const double contact_prior[3] = {o.priors.encoder_offset_prior_rad,
                                   o.priors.stiffness_scale_prior,
                                   o.priors.time_offset_prior_s};
  const double contact_std[3] = {o.priors.encoder_offset_std_rad,
                                 o.priors.stiffness_scale_std,
                                 o.priors.time_offset_std_s};
  int contact_columns[3] = {-1, -1, -1};
  for (int a = 0; a < 3; ++a)
    if (contact_on[a]) contact_columns[a] = column++;
  // Report order: stiffness, encoder, time.
  for (int a : {1, 0, 2}) {
    if (!contact_on[a]) continue;
    Entry en;
    en.e.name = contact_names[a];
    en.e.estimated = true;
    en.e.value = cal[a];
    en.e.prior = contact_prior[a];
    en.e.prior_std = contact_std[a];
    en.column = contact_columns[a];
    entries.push_back(en);
  }
  if (o.lever_arm) {
    const char* names[3] = {"lever_arm_x_m", "lever_arm_y_m", "lever_arm_z_m"};
    for (int a = 0; a < 3; ++a) {
      Entry en;
      en.e.name = names[a];
      en.e.estimated = true;
      en.e.value = lever_[a];
      en.e.prior = o.lever_arm_prior_m[a];
      en.e.prior_std = o.priors.lever_arm_std_m;
      en.column = column++;
      entries.push_back(en);
    }
  }
  // Of the Mz zero's knots only the first and the last are reported (the
  // start, the end and the mean rate between them), so only their columns of
  // H⁻¹ are wanted: the interior knots are eliminated as the patches are.
  // Wanting all of them made X n × (knots) dense and the sandwich's update
  // (knots)² per contact row: on pool_wall 1200 s (601 knots) 2.3 GB and 25 s
  // against 0.46 GB and 3.8 s without the calibration, growing with the
  // log's length squared.
  const int knot_column0 = column;
  if (o.ft_bias) column += 2;
  const int num_calibration_columns = column;

  // J over every variable block: the chain's keyframes in time order, the
  // other blocks (the patches, the interior knots), the wanted calibration
  // blocks last.
  std::vector<double*> blocks;
  problem->GetParameterBlocks(&blocks);
  std::vector<double*> calibration_blocks, interior_knots;
  if (contact_on[0] || contact_on[1] || contact_on[2])
    calibration_blocks.push_back(const_cast<double*>(contact_));
  if (o.lever_arm) calibration_blocks.push_back(const_cast<double*>(lever_));
  if (o.ft_bias) {
    calibration_blocks.push_back(const_cast<double*>(&knots_.front()));
    calibration_blocks.push_back(const_cast<double*>(&knots_.back()));
    for (size_t k = 1; k + 1 < knots_.size(); ++k)
      interior_knots.push_back(const_cast<double*>(&knots_[k]));
  }
  std::unordered_set<const double*> calibration_set(calibration_blocks.begin(),
                                                    calibration_blocks.end());
  calibration_set.insert(interior_knots.begin(), interior_knots.end());
  auto is_calibration = [&](const double* b) { return calibration_set.count(b) != 0; };
  ceres::Problem::EvaluateOptions eval;
  // The chain's columns: keyframe k's tangent columns [chain_begin[k],
  // chain_begin[k + 1]). Without a chain (or with a chain block held or not
  // in the problem) the sparse LDLT.
  bool schur =
      options_.covariance_method == CalibrationOptions::CovarianceMethod::kSchur &&
      !chain.empty();
  std::vector<int> chain_begin;
  std::unordered_map<const double*, int> chain_of;
  if (schur) {
    int col = 0;
    for (size_t k = 0; k < chain.size() && schur; ++k) {
      chain_begin.push_back(col);
      for (double* b : chain[k]) {
        if (!problem->HasParameterBlock(b) || problem->IsParameterBlockConstant(b) ||
            is_calibration(b) || !chain_of.emplace(b, static_cast<int>(k)).second) {
          schur = false;
          break;
        }
        eval.parameter_blocks.push_back(b);
        col += problem->ParameterBlockTangentSize(b);
      }
    }
    chain_begin.push_back(col);
    if (!schur) {
      eval.parameter_blocks.clear();
      chain_begin.clear();
      chain_of.clear();
    }
  }
  for (double* b : blocks) {
    if (problem->IsParameterBlockConstant(b) || is_calibration(b) || chain_of.count(b))
      continue;
    eval.parameter_blocks.push_back(b);
  }
  for (double* b : interior_knots) eval.parameter_blocks.push_back(b);
  for (double* b : calibration_blocks) eval.parameter_blocks.push_back(b);
  problem->GetResidualBlocks(&eval.residual_blocks);
  ceres::CRSMatrix J;
  std::vector<double> residuals;
  Eigen::MatrixXd sigma, sandwich, X;
  const auto t_cov = std::chrono::steady_clock::now();
  bool ok = EvaluateJacobian(*problem, eval.parameter_blocks, eval.residual_blocks, &J,
                             &residuals);
  const int m = num_calibration_columns;
  if (ok) {
    // The Schur path declines a chain it cannot eliminate (a row coupling
    // keyframes that are not consecutive, a pivot that is not positive
    // definite, too many dense columns): then the sparse LDLT of the same
    // Jacobian, whose columns are the same set in another order.
    out->covariance_columns = m;
    ok = schur && SchurCovariance(J, chain_begin, m, &X);
    out->covariance_method = ok ? "schur" : "sparse_ldlt";
    if (!ok) {
      std::vector<int> block_begin(1, 0);
      for (double* b : eval.parameter_blocks)
        block_begin.push_back(block_begin.back() + problem->ParameterBlockTangentSize(b));
      ok = SparseCovariance(J, m, block_begin, &X);
    }
    if (ok) {
      sigma = X.bottomRows(m);
      sigma = 0.5 * (sigma + sigma.transpose());
      ok = sigma.allFinite();
    }
    if (ok) {
      // The tap-clustered sandwich H⁻¹ (Σ_other JᵀJ + Σ_taps g gᵀ) H⁻¹, g =
      // J_tapᵀ r_tap: the information matrix counts every contact frame as
      // independent, but a tap's frames share the localiser's filtered ψ and
      // θ errors, the pose error of that moment and the model's error at that
      // deflection, so their residuals are correlated and the model σ can be
      // too small (calib_wall, stiffness scale 1.1, seeds 1–8: σ 0.0019
      // against a spread of 0.0032). The other rows keep their model
      // information. With few taps (7 in 25 s) the sandwich is itself noisy
      // and mostly below the model's; the larger is reported.
      // Xᵀ H X = Σ_cc, so the sandwich's middle is Σ_cc less the contact
      // rows' Y_iᵀ Y_i (Y_i = J_i X, ∂(calibration)/∂r_i), plus the taps'
      // scores Σ_tap Y_iᵀ r_i: only the contact rows are multiplied out. The
      // difference loses the digits of the contacts' share of the information
      // (the stiffness: prior σ 0.1 against σ 0.002, ~4 of 16 digits).
      sandwich = sigma;
      std::unordered_map<int, Eigen::VectorXd> scores;
      Eigen::RowVectorXd y(m);
      int row = 0;
      for (ceres::ResidualBlockId id : eval.residual_blocks) {
        const int rows = problem->GetCostFunctionForResidualBlock(id)->num_residuals();
        const auto c = contact_clusters_.find(id);
        if (c != contact_clusters_.end()) {
          Eigen::VectorXd& g = scores[c->second];
          if (g.size() == 0) g = Eigen::VectorXd::Zero(m);
          for (int i = row; i < row + rows; ++i) {
            y.setZero();
            for (int p = J.rows[i]; p < J.rows[i + 1]; ++p)
              y.noalias() += J.values[p] * X.row(J.cols[p]);
            sandwich.noalias() -= y.transpose() * y;
            g.noalias() += residuals[i] * y.transpose();
          }
        }
        row += rows;
      }
      for (const auto& [tap, g] : scores) sandwich.noalias() += g * g.transpose();
      sandwich = 0.5 * (sandwich + sandwich.transpose());
      if (!sandwich.allFinite()) sandwich = sigma;
    }
    if (!ok) out->covariance_message = "the information matrix is singular";
  } else {
    out->covariance_message = "the Jacobian could not be evaluated";
  }
  out->covariance_ok = ok;
  out->covariance_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_cov).count();
  // The model variance and the larger of it and the sandwich's; observability
  // is judged on the model's (what the log's geometry allows), the σ reported
  // is the larger.
  auto finish = [&](CalibrationEstimate* e, double model_var, double sandwich_var) {
    const double var = std::max(model_var, sandwich_var);
    e->model_std = ok && model_var > 0 ? std::sqrt(model_var) : 0.0;
    e->std = ok && var > 0 ? std::sqrt(var) : 0.0;
    e->observable = ok && model_var > 0 &&
                    e->model_std <= o.priors.observable_std_ratio * e->prior_std;
  };
  for (Entry& en : entries) {
    finish(&en.e, ok ? sigma(en.column, en.column) : 0.0,
           ok ? sandwich(en.column, en.column) : 0.0);
    out->estimates.push_back(en.e);
  }
  if (o.ft_bias) {
    const int first = knot_column0, last = knot_column0 + 1;
    const double T = (knot_stamps_ns_.back() - knot_stamps_ns_.front()) * 1e-9;
    CalibrationEstimate b0, b1, rate;
    b0.name = "ft_bias_residual_start_N_m";
    b1.name = "ft_bias_residual_end_N_m";
    rate.name = "ft_bias_residual_drift_N_m_s";
    b0.estimated = b1.estimated = rate.estimated = true;
    b0.value = knots_.front();
    b1.value = knots_.back();
    rate.value = (knots_.back() - knots_.front()) / T;
    b0.prior_std = o.priors.ft_bias_std_N_m;
    b1.prior_std = std::sqrt(o.priors.ft_bias_std_N_m * o.priors.ft_bias_std_N_m +
                             o.priors.ft_bias_walk_N_m_sqrt_s *
                                 o.priors.ft_bias_walk_N_m_sqrt_s * T);
    rate.prior_std = o.priors.ft_bias_walk_N_m_sqrt_s / std::sqrt(T);
    b0.prior = b1.prior = o.priors.ft_bias_prior_N_m;
    auto rate_var = [&](const Eigen::MatrixXd& S) {
      return ok ? (S(first, first) + S(last, last) - 2 * S(first, last)) / (T * T) : 0.0;
    };
    finish(&b0, ok ? sigma(first, first) : 0.0, ok ? sandwich(first, first) : 0.0);
    finish(&b1, ok ? sigma(last, last) : 0.0, ok ? sandwich(last, last) : 0.0);
    finish(&rate, rate_var(sigma), rate_var(sandwich));
    out->estimates.push_back(b0);
    out->estimates.push_back(b1);
    out->estimates.push_back(rate);
    out->ft_bias_knot_stamps_ns = knot_stamps_ns_;
    out->ft_bias_knots_N_m = knots_;
  }
}

}  // namespace internal
}  // namespace feeler::estimation

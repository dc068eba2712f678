#include "estimation/marginalization.h"

#include <ceres/manifold.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "estimation/check.h"
#include "feeler/common/so3.h"

namespace feeler::estimation::internal {
namespace {

using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

const ceres::EigenQuaternionManifold& QuaternionManifold() {
  static const ceres::EigenQuaternionManifold manifold;
  return manifold;
}

// P(q): the 4 × 3 Jacobian of q ⊕ δ at δ = 0, row-major.
Eigen::Matrix<double, 4, 3, Eigen::RowMajor> PlusJacobian(const double* q) {
  Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
  QuaternionManifold().PlusJacobian(q, P.data());
  return P;
}

const ceres::SphereManifold<3>& SphereManifold() {
  static const ceres::SphereManifold<3> manifold;
  return manifold;
}

// The tangent Jacobian (size − 1)² of a unit vector's Minus(x, x0) at x, by
// central differences along x's tangent.
Eigen::Matrix2d SphereMinusTangentJacobian(const double* x, const double* x0) {
  constexpr double kStep = 1e-6;
  Eigen::Matrix2d D;
  for (int k = 0; k < 2; ++k) {
    Eigen::Vector2d e = Eigen::Vector2d::Zero();
    Eigen::Vector3d xp, xm;
    Eigen::Vector2d dp, dm;
    e[k] = kStep;
    SphereManifold().Plus(x, e.data(), xp.data());
    e[k] = -kStep;
    SphereManifold().Plus(x, e.data(), xm.data());
    SphereManifold().Minus(xp.data(), x0, dp.data());
    SphereManifold().Minus(xm.data(), x0, dm.data());
    D.col(k) = (dp - dm) / (2.0 * kStep);
  }
  return D;
}

// J_l⁻¹(φ) = J_r⁻¹(−φ).
Eigen::Matrix3d InverseLeftJacobian(const Eigen::Vector3d& phi) {
  return common::so3::InverseRightJacobian<double>(-phi);
}

Eigen::Vector3d QuaternionLogDifference(const double* q, const double* q0) {
  const Eigen::Quaterniond a(q[3], q[0], q[1], q[2]), b(q0[3], q0[0], q0[1], q0[2]);
  return common::so3::Log<double>(a.normalized() * b.normalized().conjugate());
}

}  // namespace

void BlockMinus(const BlockRef& block, const double* x, const double* x0, double* delta) {
  if (block.quaternion) {
    const Eigen::Vector3d phi = QuaternionLogDifference(x, x0);
    for (int k = 0; k < 3; ++k) delta[k] = 0.5 * phi[k];
    return;
  }
  if (block.sphere) {
    FEELER_ESTIMATION_CHECK(block.size == 3, "unit-vector blocks are 3-vectors");
    SphereManifold().Minus(x, x0, delta);
    return;
  }
  for (int k = 0; k < block.size; ++k) delta[k] = x[k] - x0[k];
}

namespace {

// Adds a factor's JᵀJ (its lower triangle read: block (a, c) with a ≥ c) and
// Jᵀr, over its blocks `index` (columns `column` of JᵀJ), into H's lower
// triangle and b (`offset`: the blocks' rows in H).
void Scatter(const std::vector<int>& index, const std::vector<int>& column,
             const std::vector<int>& offset, const Eigen::MatrixXd& JtJ,
             const Eigen::VectorXd& Jtr, Eigen::MatrixXd* H, Eigen::VectorXd* b) {
  for (size_t a = 0; a < index.size(); ++a) {
    const int oa = offset[index[a]], na = column[a + 1] - column[a];
    b->segment(oa, na) += Jtr.segment(column[a], na);
    for (size_t c = 0; c <= a; ++c) {
      const int oc = offset[index[c]], nc = column[c + 1] - column[c];
      const auto JtJ_ac = JtJ.block(column[a], column[c], na, nc);
      if (oa >= oc) {
        H->block(oa, oc, na, nc) += JtJ_ac;
      } else {
        H->block(oc, oa, nc, na) += JtJ_ac.transpose();
      }
    }
  }
}

}  // namespace

bool Linearise(const std::vector<FactorRef>& factors, const std::vector<BlockRef>& blocks,
               Eigen::MatrixXd* H, Eigen::VectorXd* b) {
  std::vector<int> offset(blocks.size());
  int n = 0;
  for (size_t k = 0; k < blocks.size(); ++k) {
    offset[k] = n;
    n += blocks[k].tangent_size();
  }
  H->setZero(n, n);
  b->setZero(n);
  // The blocks by address, for a binary search.
  std::vector<std::pair<const double*, int>> by_address(blocks.size());
  for (size_t k = 0; k < blocks.size(); ++k)
    by_address[k] = {blocks[k].x, static_cast<int>(k)};
  std::sort(by_address.begin(), by_address.end());
  auto index_of = [&](const double* x) -> int {
    const auto it = std::lower_bound(by_address.begin(), by_address.end(),
                                     std::make_pair(x, std::numeric_limits<int>::min()));
    return it != by_address.end() && it->first == x ? it->second : -1;
  };
  // Buffers reused across the factors: the ambient Jacobians (row-major, one
  // after the other), the factor's tangent Jacobian J (m × its tangent size)
  // and JᵀJ, Jᵀr.
  std::vector<int> index, column;
  std::vector<double> ambient;
  std::vector<double*> jacobian_ptrs;
  Eigen::MatrixXd J, JtJ;
  Eigen::VectorXd r, Jtr;
  for (const FactorRef& f : factors) {
    const int m = f.cost->num_residuals();
    const std::vector<int32_t>& sizes = f.cost->parameter_block_sizes();
    const size_t nb = f.blocks.size();
    FEELER_ESTIMATION_CHECK(sizes.size() == nb, "factor block count");
    index.resize(nb);
    column.resize(nb + 1);
    jacobian_ptrs.resize(nb);
    size_t ambient_size = 0;
    column[0] = 0;
    for (size_t j = 0; j < nb; ++j) {
      index[j] = index_of(f.blocks[j]);
      FEELER_ESTIMATION_CHECK(index[j] >= 0, "factor block not in the system");
      FEELER_ESTIMATION_CHECK(blocks[index[j]].size == sizes[j], "factor block size");
      ambient_size += static_cast<size_t>(m) * static_cast<size_t>(sizes[j]);
      column[j + 1] = column[j] + blocks[index[j]].tangent_size();
    }
    if (ambient.size() < ambient_size) ambient.resize(ambient_size);
    size_t o = 0;
    for (size_t j = 0; j < nb; ++j) {
      jacobian_ptrs[j] = ambient.data() + o;
      o += static_cast<size_t>(m) * static_cast<size_t>(sizes[j]);
    }
    const int nt = column[nb];
    if (const auto* prior = dynamic_cast<const MarginalizationPrior*>(f.cost);
        prior != nullptr && f.loss == nullptr) {
      if (!prior->TangentSystem(f.blocks.data(), &JtJ, &Jtr) || !JtJ.allFinite() ||
          !Jtr.allFinite())
        return false;
      Scatter(index, column, offset, JtJ, Jtr, H, b);
      continue;
    }
    r.resize(m);
    if (!f.cost->Evaluate(f.blocks.data(), r.data(), jacobian_ptrs.data())) return false;
    if (!r.allFinite()) return false;
    // The tangent Jacobian.
    J.resize(m, nt);
    for (size_t j = 0; j < nb; ++j) {
      const BlockRef& block = blocks[index[j]];
      const Eigen::Map<const RowMajor> A(jacobian_ptrs[j], m, sizes[j]);
      if (!A.allFinite()) return false;
      auto Jj = J.middleCols(column[j], block.tangent_size());
      if (block.quaternion) {
        Jj.noalias() = A * PlusJacobian(block.x);
      } else if (block.sphere) {
        FEELER_ESTIMATION_CHECK(block.size == 3, "unit-vector blocks are 3-vectors");
        Eigen::Matrix<double, 3, 2, Eigen::RowMajor> P;
        SphereManifold().PlusJacobian(block.x, P.data());
        Jj.noalias() = A * P;
      } else {
        Jj = A;
      }
    }
    if (f.loss != nullptr) {
      double rho[3];
      f.loss->Evaluate(r.squaredNorm(), rho);
      const double scale = std::sqrt(std::max(rho[1], 0.0));
      r *= scale;
      J *= scale;
    }
    JtJ.resize(nt, nt);
    JtJ.setZero();
    JtJ.selfadjointView<Eigen::Lower>().rankUpdate(J.transpose());
    Jtr.noalias() = J.transpose() * r;
    Scatter(index, column, offset, JtJ, Jtr, H, b);
  }
  for (int j = 0; j + 1 < n; ++j)
    H->row(j).tail(n - j - 1) = H->col(j).tail(n - j - 1).transpose();
  return true;
}

MarginalizationPrior::MarginalizationPrior(const std::vector<BlockRef>& blocks,
                                           const Eigen::VectorXd& x0,
                                           const Eigen::MatrixXd& S,
                                           const Eigen::VectorXd& r0)
    : layout_(blocks), x0_(x0), S_(S), r0_(r0) {
  int ambient = 0, tangent = 0;
  for (BlockRef& block : layout_) {
    block.x = nullptr;
    ambient_offset_.push_back(ambient);
    tangent_offset_.push_back(tangent);
    ambient += block.size;
    tangent += block.tangent_size();
    mutable_parameter_block_sizes()->push_back(block.size);
  }
  FEELER_ESTIMATION_CHECK(x0_.size() == ambient, "prior: x0 size");
  FEELER_ESTIMATION_CHECK(S_.cols() == tangent && S_.rows() == r0_.size(),
                          "prior: S and r0 sizes");
  set_num_residuals(static_cast<int>(r0_.size()));
  StS_.setZero(tangent, tangent);
  StS_.selfadjointView<Eigen::Lower>().rankUpdate(S_.transpose());
  StS_ = StS_.selfadjointView<Eigen::Lower>();
}

bool MarginalizationPrior::TangentSystem(double const* const* parameters,
                                         Eigen::MatrixXd* JtJ,
                                         Eigen::VectorXd* Jtr) const {
  const int n = static_cast<int>(S_.cols()), m = static_cast<int>(S_.rows());
  Eigen::VectorXd dx(n);
  for (size_t k = 0; k < layout_.size(); ++k)
    BlockMinus(layout_[k], parameters[k], x0_.data() + ambient_offset_[k],
               dx.data() + tangent_offset_[k]);
  Eigen::VectorXd r(m);
  r.noalias() = S_ * dx;
  r += r0_;
  if (!r.allFinite()) return false;
  // D's blocks (tangent of x ⊟ x0 by the tangent of x's Plus), null for the
  // identity.
  std::vector<Eigen::MatrixXd> D(layout_.size());
  std::vector<bool> identity(layout_.size(), true);
  for (size_t k = 0; k < layout_.size(); ++k) {
    const BlockRef& block = layout_[k];
    if (block.quaternion) {
      const Eigen::Vector3d phi =
          QuaternionLogDifference(parameters[k], x0_.data() + ambient_offset_[k]);
      const Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P = PlusJacobian(parameters[k]);
      D[k] = InverseLeftJacobian(phi) * (P.transpose() * P);
      identity[k] = false;
    } else if (block.sphere) {
      Eigen::Matrix<double, 2, 3, Eigen::RowMajor> M;
      SphereManifold().MinusJacobian(parameters[k], M.data());
      Eigen::Matrix<double, 3, 2, Eigen::RowMajor> P;
      SphereManifold().PlusJacobian(parameters[k], P.data());
      D[k] = SphereMinusTangentJacobian(parameters[k], x0_.data() + ambient_offset_[k]) *
             (M * P);
      identity[k] = false;
    }
  }
  // Sᵀr, then Dᵀ on both.
  Eigen::VectorXd g(n);
  g.noalias() = S_.transpose() * r;
  *JtJ = StS_;
  Jtr->resize(n);
  for (size_t i = 0; i < layout_.size(); ++i) {
    const int oi = tangent_offset_[i], ni = layout_[i].tangent_size();
    if (identity[i]) {
      Jtr->segment(oi, ni) = g.segment(oi, ni);
      continue;
    }
    Jtr->segment(oi, ni).noalias() = D[i].transpose() * g.segment(oi, ni);
    // Row block i and column block i by D_iᵀ and D_i.
    JtJ->middleRows(oi, ni) = D[i].transpose() * JtJ->middleRows(oi, ni);
    JtJ->middleCols(oi, ni) = JtJ->middleCols(oi, ni) * D[i];
  }
  return true;
}

bool MarginalizationPrior::Evaluate(double const* const* parameters, double* residuals,
                                    double** jacobians) const {
  const int n = static_cast<int>(S_.cols()), m = static_cast<int>(S_.rows());
  Eigen::VectorXd dx(n);
  for (size_t k = 0; k < layout_.size(); ++k)
    BlockMinus(layout_[k], parameters[k], x0_.data() + ambient_offset_[k],
               dx.data() + tangent_offset_[k]);
  Eigen::Map<Eigen::VectorXd> r(residuals, m);
  r = S_ * dx + r0_;
  if (!r.allFinite()) return false;
  if (jacobians == nullptr) return true;
  for (size_t k = 0; k < layout_.size(); ++k) {
    if (jacobians[k] == nullptr) continue;
    const BlockRef& block = layout_[k];
    Eigen::Map<RowMajor> J(jacobians[k], m, block.size);
    const auto S_k = S_.middleCols(tangent_offset_[k], block.tangent_size());
    if (block.quaternion) {
      // d(½ Log(q q0⁻¹)) along the tangent δ (a rotation of 2δ in W):
      // ½ J_l⁻¹(φ) 2 = J_l⁻¹(φ); lifted to the ambient q by Pᵀ (P has
      // orthonormal columns, so (J_l⁻¹ Pᵀ) P = J_l⁻¹).
      const Eigen::Vector3d phi =
          QuaternionLogDifference(parameters[k], x0_.data() + ambient_offset_[k]);
      const Eigen::Matrix<double, 3, 4> D =
          InverseLeftJacobian(phi) * PlusJacobian(parameters[k]).transpose();
      J = S_k * D;
    } else if (block.sphere) {
      Eigen::Matrix<double, 2, 3, Eigen::RowMajor> M;
      SphereManifold().MinusJacobian(parameters[k], M.data());
      J = S_k *
          SphereMinusTangentJacobian(parameters[k], x0_.data() + ambient_offset_[k]) * M;
    } else {
      J = S_k;
    }
  }
  return true;
}

namespace {

// The Cholesky factor L of the symmetric A (its lower triangle read) and
// L⁻¹, when A is positive definite with every eigenvalue above
// `relative_eps` of the largest, which tr(A) tr(A⁻¹) < 1 / relative_eps
// certifies (λ_max ≤ tr(A) and λ_min ≥ 1 / tr(A⁻¹), tr(A⁻¹) = ‖L⁻¹‖²_F):
// then an eigen-decomposition would keep every eigenvalue, and the factor
// gives its results (A⁻¹, a square root of A) to round-off at a fraction of
// its cost. False otherwise (not positive definite, or too ill-conditioned
// for the certificate).
bool CertifiedCholesky(const Eigen::MatrixXd& A, double relative_eps, Eigen::MatrixXd* L,
                       Eigen::MatrixXd* L_inv) {
  const int n = static_cast<int>(A.rows());
  const Eigen::LLT<Eigen::MatrixXd> llt(A);
  if (llt.info() != Eigen::Success) return false;
  *L = llt.matrixL();
  *L_inv = L->triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(n, n));
  const double trace = A.trace(), trace_inv = L_inv->squaredNorm();
  return std::isfinite(trace * trace_inv) && trace > 0 &&
         trace * trace_inv * relative_eps < 1.0;
}

// The Jacobi scaling s = diag(H)^-½ (1 where the diagonal is not > 0): the
// eigenvalue cut is taken on s H s, whose diagonal is 1, so that it drops
// directions that the system does not determine, not those that are merely
// in larger units (a keyframe's information on its gyro bias is ~1e11 of that
// on a position along a wall that only the IMU and a motion prior bound:
// cut relative to the largest eigenvalue of H itself, that direction was
// dropped from every prior).
//
// |H_ii|: a robust loss's second-order correction can leave a diagonal entry
// negative, and that row is scaled like the others rather than left in raw
// units.
Eigen::VectorXd JacobiScale(const Eigen::MatrixXd& H) {
  Eigen::VectorXd s(H.rows());
  for (int i = 0; i < H.rows(); ++i) {
    const double h = std::abs(H(i, i));
    s[i] = h > 0 ? 1.0 / std::sqrt(h) : 1.0;
  }
  return s;
}
}  // namespace

MarginalizationPrior* MarginalizeBlocks(const std::vector<BlockRef>& kept,
                                        int dropped_size, const Eigen::MatrixXd& H,
                                        const Eigen::VectorXd& b, double relative_eps) {
  const int d = dropped_size;
  const int n = static_cast<int>(H.rows()) - d;
  FEELER_ESTIMATION_CHECK(d >= 0 && n > 0 && b.size() == H.rows(),
                          "marginalization: system sizes");
  if (!H.allFinite() || !b.allFinite()) return nullptr;
  // H_dd⁻¹: by its Cholesky factor when no eigenvalue would be dropped
  // (CertifiedCholesky), else by its eigen-decomposition (a pseudo-inverse:
  // directions the dropped factors do not constrain carry no information).
  Eigen::MatrixXd Hs = H.bottomRightCorner(n, n);
  Eigen::VectorXd bs = b.tail(n);
  Eigen::MatrixXd L, L_inv;
  if (d > 0) {
    const Eigen::MatrixXd Hdd =
        0.5 * (H.topLeftCorner(d, d) + H.topLeftCorner(d, d).transpose());
    const Eigen::MatrixXd Hkd = H.bottomLeftCorner(n, d);
    // Both paths on the scaled A = s H_dd s (JacobiScale): H_dd⁻¹ = s A⁻¹ s.
    const Eigen::VectorXd sd = JacobiScale(Hdd);
    const Eigen::MatrixXd A = sd.asDiagonal() * Hdd * sd.asDiagonal();
    if (CertifiedCholesky(A, relative_eps, &L, &L_inv)) {
      // Hkd H_dd⁻¹ Hkdᵀ = Wᵀ W with W = L⁻¹ s Hkdᵀ.
      const Eigen::MatrixXd W =
          L_inv.triangularView<Eigen::Lower>() * (sd.asDiagonal() * Hkd.transpose());
      Hs.noalias() -= W.transpose() * W;
      const Eigen::VectorXd w =
          L_inv.triangularView<Eigen::Lower>() * sd.cwiseProduct(b.head(d));
      bs.noalias() -= W.transpose() * w;
    } else {
      const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(A);
      if (eig.info() != Eigen::Success) return nullptr;
      const double max_ev = std::max(eig.eigenvalues().maxCoeff(), 0.0);
      const Eigen::VectorXd inv = (eig.eigenvalues().array() > relative_eps * max_ev)
                                      .select(eig.eigenvalues().array().inverse(), 0.0);
      const Eigen::MatrixXd V = sd.asDiagonal() * eig.eigenvectors();
      const Eigen::MatrixXd Hdd_inv = V * inv.asDiagonal() * V.transpose();
      Hs -= Hkd * Hdd_inv * Hkd.transpose();
      bs -= Hkd * Hdd_inv * b.head(d);
    }
  }
  // H* in the scaled A* = s H* s (JacobiScale), so that SᵀS = H*, Sᵀr0 = b*.
  const Eigen::MatrixXd Hs_sym = 0.5 * (Hs + Hs.transpose());
  const Eigen::VectorXd ss = JacobiScale(Hs_sym);
  const Eigen::MatrixXd As = ss.asDiagonal() * Hs_sym * ss.asDiagonal();
  Eigen::MatrixXd S;
  Eigen::VectorXd r0;
  if (CertifiedCholesky(As, relative_eps, &L, &L_inv)) {
    // A* = L Lᵀ: S = Lᵀ s⁻¹ and r0 = L⁻¹ s b* (the same prior as the
    // eigen-decomposition's S = Λ^½ Vᵀ s⁻¹, r0 = Λ^-½ Vᵀ s b*, up to an
    // orthogonal transform of its residual: the same cost).
    S = L.transpose() * ss.cwiseInverse().asDiagonal();
    r0.noalias() = L_inv.triangularView<Eigen::Lower>() * ss.cwiseProduct(bs);
  } else {
    // A* = V Λ Vᵀ; S = Λ^½ Vᵀ s⁻¹ and r0 = Λ^-½ Vᵀ s b* over the eigenvalues kept.
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(As);
    if (eig.info() != Eigen::Success) return nullptr;
    const Eigen::VectorXd& ev = eig.eigenvalues();
    const double max_ev = ev.maxCoeff();
    if (!(max_ev > 0)) return nullptr;
    std::vector<int> rows;
    for (int k = 0; k < n; ++k)
      if (ev[k] > relative_eps * max_ev) rows.push_back(k);
    S.resize(static_cast<Eigen::Index>(rows.size()), n);
    r0.resize(static_cast<Eigen::Index>(rows.size()));
    for (size_t i = 0; i < rows.size(); ++i) {
      const double lambda = ev[rows[i]];
      const Eigen::VectorXd v = eig.eigenvectors().col(rows[i]);
      S.row(static_cast<Eigen::Index>(i)) =
          std::sqrt(lambda) * v.cwiseQuotient(ss).transpose();
      r0[static_cast<Eigen::Index>(i)] = v.cwiseProduct(ss).dot(bs) / std::sqrt(lambda);
    }
  }
  int ambient = 0;
  for (const BlockRef& block : kept) ambient += block.size;
  Eigen::VectorXd x0(ambient);
  int o = 0;
  for (const BlockRef& block : kept) {
    for (int k = 0; k < block.size; ++k) x0[o + k] = block.x[k];
    o += block.size;
  }
  if (!S.allFinite() || !r0.allFinite()) return nullptr;
  return new MarginalizationPrior(kept, x0, S, r0);
}

namespace {

// True when the leading k × k blocks (b × b) of H couple only neighbours:
// every block below the first subdiagonal is exactly zero (Linearise leaves
// the blocks no factor touches at zero; H is symmetric).
bool LeadingBlockTridiagonal(const Eigen::MatrixXd& H, int k, int b) {
  for (int j = 0; j < k; ++j)
    for (int i = j + 2; i < k; ++i)
      if ((H.block(i * b, j * b, b, b).array() != 0.0).any()) return false;
  return true;
}

// S = H_tt − Σ W_iᵀ W_i, W = L_uu⁻¹ H_ut, by the block Cholesky of the
// block-tridiagonal H_uu: L_ii L_iiᵀ = H_ii − E_i E_iᵀ with E_i = L(i, i−1) =
// H(i, i−1) L_{i−1,i−1}⁻ᵀ, and W_i = L_ii⁻¹ (H_ut(i) − E_i W_{i−1}). B is b
// when fixed at compile time, else Eigen::Dynamic.
//
// W_i is zero in the trailing columns that no block up to i couples to
// (H_ut's exact zeros: the newest keyframe's until the last block, a patch's
// until the first keyframe that touches it), so the products run over the
// leading `width` columns only, those up to the last one coupled so far.
template <int B>
bool ChainSchurComplement(const Eigen::MatrixXd& H, int k, int b, int m,
                          Eigen::MatrixXd* S) {
  using Square = Eigen::Matrix<double, B, B>;
  using Rows = Eigen::Matrix<double, B, Eigen::Dynamic>;
  const int nu = k * b;
  *S = H.bottomRightCorner(m, m);
  Square E(b, b), D(b, b);
  Rows W = Rows::Zero(b, m);
  int width = 0;
  for (int i = 0; i < k; ++i) {
    const int o = i * b;
    for (int c = m; c > width; --c) {
      if ((H.block(o, nu + c - 1, b, 1).array() != 0.0).any()) {
        width = c;
        break;
      }
    }
    D = H.block(o, o, b, b);
    Rows R = H.block(o, nu, b, width);
    if (i > 0) {
      D.noalias() -= E * E.transpose();
      R.noalias() -= E * W.leftCols(width);
    }
    const Eigen::LLT<Square> llt(D);
    if (llt.info() != Eigen::Success) return false;
    llt.matrixL().solveInPlace(R);
    W.leftCols(width) = R;
    // The lower triangle only (what the LLT of S reads).
    S->topLeftCorner(width, width)
        .selfadjointView<Eigen::Lower>()
        .rankUpdate(W.leftCols(width).transpose(), -1.0);
    if (i + 1 < k) {
      // E_{i+1}ᵀ = L_ii⁻¹ H(i, i+1).
      Square Et = H.block(o, o + b, b, b);
      llt.matrixL().solveInPlace(Et);
      E = Et.transpose();
    }
  }
  return true;
}

// X = S⁻¹ = L⁻ᵀ L⁻¹ from S's Cholesky factor L.
bool InverseFromCholesky(const Eigen::MatrixXd& L, Eigen::MatrixXd* X) {
  const int m = static_cast<int>(L.rows());
  const Eigen::MatrixXd L_inv =
      L.triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(m, m));
  X->setZero(m, m);
  X->selfadjointView<Eigen::Lower>().rankUpdate(L_inv.transpose());
  *X = X->selfadjointView<Eigen::Lower>();
  return X->allFinite();
}

}  // namespace

bool TrailingMarginalCovarianceDense(const Eigen::MatrixXd& H, int trailing,
                                     Eigen::MatrixXd* X) {
  const int n = static_cast<int>(H.rows()), m = trailing;
  FEELER_ESTIMATION_CHECK(H.cols() == n && m > 0 && m <= n,
                          "marginal covariance: system sizes");
  const Eigen::LLT<Eigen::MatrixXd> llt(H);
  if (llt.info() != Eigen::Success) return false;
  return InverseFromCholesky(llt.matrixLLT().bottomRightCorner(m, m), X);
}

bool TrailingMarginalCovariance(const Eigen::MatrixXd& H, int trailing, int chain_block,
                                Eigen::MatrixXd* X) {
  const int n = static_cast<int>(H.rows()), m = trailing, b = chain_block;
  FEELER_ESTIMATION_CHECK(H.cols() == n && m > 0 && m <= n && b > 0,
                          "marginal covariance: system sizes");
  const int nu = n - m, k = nu / b;
  if (nu % b != 0 || !LeadingBlockTridiagonal(H, k, b))
    return TrailingMarginalCovarianceDense(H, trailing, X);
  Eigen::MatrixXd S;
  const bool ok = b == 15 ? ChainSchurComplement<15>(H, k, b, m, &S)
                          : ChainSchurComplement<Eigen::Dynamic>(H, k, b, m, &S);
  if (!ok) return false;
  const Eigen::LLT<Eigen::MatrixXd> llt(S);
  if (llt.info() != Eigen::Success) return false;
  return InverseFromCholesky(llt.matrixL(), X);
}

}  // namespace feeler::estimation::internal

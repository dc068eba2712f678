#include "estimation/marginalization.h"

#include <ceres/manifold.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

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
  auto index_of = [&](const double* x) -> int {
    for (size_t k = 0; k < blocks.size(); ++k)
      if (blocks[k].x == x) return static_cast<int>(k);
    return -1;
  };
  // Buffers reused across the factors.
  std::vector<int> index;
  std::vector<RowMajor> J_ambient;
  std::vector<Eigen::MatrixXd> J;
  std::vector<double*> jacobian_ptrs;
  Eigen::VectorXd r;
  for (const FactorRef& f : factors) {
    const int m = f.cost->num_residuals();
    const std::vector<int32_t>& sizes = f.cost->parameter_block_sizes();
    const size_t nb = f.blocks.size();
    FEELER_ESTIMATION_CHECK(sizes.size() == nb, "factor block count");
    index.resize(nb);
    if (J_ambient.size() < nb) {
      J_ambient.resize(nb);
      J.resize(nb);
      jacobian_ptrs.resize(nb);
    }
    for (size_t j = 0; j < nb; ++j) {
      index[j] = index_of(f.blocks[j]);
      FEELER_ESTIMATION_CHECK(index[j] >= 0, "factor block not in the system");
      FEELER_ESTIMATION_CHECK(blocks[index[j]].size == sizes[j], "factor block size");
      J_ambient[j].resize(m, sizes[j]);
      jacobian_ptrs[j] = J_ambient[j].data();
    }
    r.resize(m);
    if (!f.cost->Evaluate(f.blocks.data(), r.data(), jacobian_ptrs.data())) return false;
    if (!r.allFinite()) return false;
    // Tangent Jacobians.
    for (size_t j = 0; j < nb; ++j) {
      if (!J_ambient[j].allFinite()) return false;
      const BlockRef& block = blocks[index[j]];
      if (block.quaternion) {
        J[j].noalias() = J_ambient[j] * PlusJacobian(block.x);
      } else if (block.sphere) {
        FEELER_ESTIMATION_CHECK(block.size == 3, "unit-vector blocks are 3-vectors");
        Eigen::Matrix<double, 3, 2, Eigen::RowMajor> P;
        SphereManifold().PlusJacobian(block.x, P.data());
        J[j].noalias() = J_ambient[j] * P;
      } else {
        J[j] = J_ambient[j];
      }
    }
    if (f.loss != nullptr) {
      double rho[3];
      f.loss->Evaluate(r.squaredNorm(), rho);
      const double scale = std::sqrt(std::max(rho[1], 0.0));
      r *= scale;
      for (size_t j = 0; j < nb; ++j) J[j] *= scale;
    }
    for (size_t a = 0; a < nb; ++a) {
      const int oa = offset[index[a]], na = blocks[index[a]].tangent_size();
      b->segment(oa, na).noalias() += J[a].transpose() * r;
      for (size_t c = 0; c < nb; ++c) {
        const int oc = offset[index[c]], nc = blocks[index[c]].tangent_size();
        H->block(oa, oc, na, nc).noalias() += J[a].transpose() * J[c];
      }
    }
  }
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

MarginalizationPrior* MarginalizeBlocks(const std::vector<BlockRef>& kept,
                                        int dropped_size, const Eigen::MatrixXd& H,
                                        const Eigen::VectorXd& b, double relative_eps) {
  const int d = dropped_size;
  const int n = static_cast<int>(H.rows()) - d;
  FEELER_ESTIMATION_CHECK(d >= 0 && n > 0 && b.size() == H.rows(),
                          "marginalization: system sizes");
  if (!H.allFinite() || !b.allFinite()) return nullptr;
  // H_dd⁻¹ by its eigen-decomposition (a pseudo-inverse: directions the
  // dropped factors do not constrain carry no information).
  Eigen::MatrixXd Hs = H.bottomRightCorner(n, n);
  Eigen::VectorXd bs = b.tail(n);
  if (d > 0) {
    const Eigen::MatrixXd Hdd =
        0.5 * (H.topLeftCorner(d, d) + H.topLeftCorner(d, d).transpose());
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(Hdd);
    if (eig.info() != Eigen::Success) return nullptr;
    const double max_ev = std::max(eig.eigenvalues().maxCoeff(), 0.0);
    const Eigen::VectorXd inv = (eig.eigenvalues().array() > relative_eps * max_ev)
                                    .select(eig.eigenvalues().array().inverse(), 0.0);
    const Eigen::MatrixXd Hdd_inv =
        eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose();
    const Eigen::MatrixXd Hkd = H.bottomLeftCorner(n, d);
    Hs -= Hkd * Hdd_inv * Hkd.transpose();
    bs -= Hkd * Hdd_inv * b.head(d);
  }
  // H* = V Λ Vᵀ; S = Λ^½ Vᵀ and r0 = Λ^-½ Vᵀ b* over the eigenvalues kept.
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (Hs + Hs.transpose()));
  if (eig.info() != Eigen::Success) return nullptr;
  const Eigen::VectorXd& ev = eig.eigenvalues();
  const double max_ev = ev.maxCoeff();
  if (!(max_ev > 0)) return nullptr;
  std::vector<int> rows;
  for (int k = 0; k < n; ++k)
    if (ev[k] > relative_eps * max_ev) rows.push_back(k);
  Eigen::MatrixXd S(rows.size(), n);
  Eigen::VectorXd r0(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) {
    const double lambda = ev[rows[i]];
    const Eigen::VectorXd v = eig.eigenvectors().col(rows[i]);
    S.row(i) = std::sqrt(lambda) * v.transpose();
    r0[i] = v.dot(bs) / std::sqrt(lambda);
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

}  // namespace feeler::estimation::internal

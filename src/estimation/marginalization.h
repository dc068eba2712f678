// Linearisation of Ceres residuals into a dense Gauss–Newton system, the
// Schur complement that marginalizes parameter blocks out of it, and the
// Gaussian prior that the result becomes (src-private: Ceres stays in src/).
//
// Tangent spaces: a vector block is its own tangent; a quaternion block
// (Eigen order x, y, z, w, ceres::EigenQuaternionManifold) has the tangent δ
// of Ceres' Plus, q ⊕ δ = [sin|δ| δ/|δ|, cos|δ|] ⊗ q (a rotation of 2|δ| in
// W), so that x ⊟ x0 = ½ Log(q q0⁻¹) (common::so3::Log). A unit-vector
// block (ceres::SphereManifold, a patch normal) has the manifold's tangent
// (size − 1) and x ⊟ x0 its Minus.
#pragma once

#include <ceres/cost_function.h>
#include <ceres/loss_function.h>

#include <Eigen/Core>
#include <vector>

namespace feeler::estimation::internal {

/// A parameter block of the system.
struct BlockRef {
  double* x = nullptr;
  int size = 0;             ///< Ambient size (4 for a quaternion).
  bool quaternion = false;  ///< Eigen order x, y, z, w.
  bool sphere = false;      ///< Unit vector, ceres::SphereManifold<size>.
  int tangent_size() const { return quaternion ? 3 : sphere ? size - 1 : size; }
};

/// A residual over blocks of the system (cost and loss not owned).
struct FactorRef {
  const ceres::CostFunction* cost = nullptr;
  const ceres::LossFunction* loss = nullptr;  ///< May be null.
  std::vector<double*> blocks;
};

/// Accumulates H = Σ Jᵀ J and b = Σ Jᵀ r over `factors`, in the tangent
/// coordinates of `blocks` laid out in order; robust losses scale r and J by
/// √ρ′(‖r‖²) (Ceres' corrector for a loss with ρ″ ≤ 0, as Huber's). Every
/// block a factor uses must be in `blocks`. False when a residual fails or is
/// not finite.
bool Linearise(const std::vector<FactorRef>& factors, const std::vector<BlockRef>& blocks,
               Eigen::MatrixXd* H, Eigen::VectorXd* b);

/// The tangent difference x ⊟ x0 of one block.
void BlockMinus(const BlockRef& block, const double* x, const double* x0, double* delta);

/// The Gaussian prior r = S (x ⊟ x0) + r0 over blocks (laid out in order),
/// with analytic Jacobians in the ambient coordinates: for a quaternion,
/// ∂(½ Log(q q0⁻¹))/∂q = J_l⁻¹(φ) Pᵀ(q), P the manifold's Plus Jacobian
/// (orthonormal columns for a unit q), so that the Jacobian in the tangent
/// space, times P, is J_l⁻¹(φ), φ = Log(q q0⁻¹).
class MarginalizationPrior : public ceres::CostFunction {
 public:
  /// `blocks` give the layout (their x pointers are not kept); `x0` the
  /// linearisation point, ambient, concatenated; S is m × n (n the tangent
  /// size), r0 m.
  MarginalizationPrior(const std::vector<BlockRef>& blocks, const Eigen::VectorXd& x0,
                       const Eigen::MatrixXd& S, const Eigen::VectorXd& r0);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

  /// The Gauss–Newton system of the prior in the tangent coordinates of its
  /// blocks (as Linearise: J = J_ambient P): JᵀJ = Dᵀ (SᵀS) D and Jᵀr, D
  /// the block-diagonal tangent Jacobian of x ⊟ x0 (identity for vector
  /// blocks), from SᵀS kept at construction: O(n²) instead of the m n² of
  /// forming JᵀJ. False when r is not finite.
  bool TangentSystem(double const* const* parameters, Eigen::MatrixXd* JtJ,
                     Eigen::VectorXd* Jtr) const;

 private:
  std::vector<BlockRef> layout_;
  std::vector<int> ambient_offset_, tangent_offset_;
  Eigen::VectorXd x0_;
  Eigen::MatrixXd S_;
  Eigen::VectorXd r0_;
  Eigen::MatrixXd StS_;  // SᵀS
};

/// The system over `dropped` then `kept` blocks (H, b from Linearise in that order) with
/// the dropped ones eliminated, as a prior on `kept` at their current values. Both H_dd
/// and H* are taken scaled to a unit diagonal (diag(H)^-½ H diag(H)^-½: the cut is on
/// what the system does not determine, not on the units' spread). Eigenvalues below
/// `relative_eps` of the largest are dropped; where tr(A) tr(A⁻¹) < 1 / relative_eps
/// shows that none would be, the scaled A is Cholesky-factored instead (the same
/// quadratic). Null when H* has no positive eigenvalue or is not finite.
MarginalizationPrior* MarginalizeBlocks(const std::vector<BlockRef>& kept,
                                        int dropped_size, const Eigen::MatrixXd& H,
                                        const Eigen::VectorXd& b,
                                        double relative_eps = 1e-9);

/// The marginal covariance X = S⁻¹ of the trailing `trailing` coordinates
/// t of the symmetric positive-definite H, S = H_tt − H_tu H_uu⁻¹ H_ut the
/// Schur complement of the leading coordinates u. When u is a chain of
/// blocks of `chain_block` coordinates with H_uu block-tridiagonal (only
/// neighbours coupled, as keyframes linked by the IMU; checked on H's exact
/// zeros), u is eliminated block by block, O(k b³ + k b² m + k b m²) for k
/// blocks of b and m trailing coordinates; else by a dense Cholesky of H. Both
/// factor H's leading part (S is the trailing block of H's Cholesky factor
/// times its transpose), so they agree to round-off. False when H is not
/// positive definite (a pivot fails) or X is not finite.
bool TrailingMarginalCovariance(const Eigen::MatrixXd& H, int trailing, int chain_block,
                                Eigen::MatrixXd* X);

/// The same by a dense Cholesky of the whole H (the reference).
bool TrailingMarginalCovarianceDense(const Eigen::MatrixXd& H, int trailing,
                                     Eigen::MatrixXd* X);

}  // namespace feeler::estimation::internal

#include "feeler/estimation/factor_check.h"

#include <ceres/manifold.h>
#include <ceres/sphere_manifold.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>
#include <utility>
#include <vector>

#include "estimation/calibration_factors.h"
#include "estimation/check.h"
#include "estimation/factors.h"
#include "estimation/marginalization.h"
#include "estimation/mocap_free_factors.h"

namespace feeler::estimation {
namespace {

// A keyframe's parameter blocks as the smoother lays them out.
struct Blocks {
  explicit Blocks(const KeyframeState& s) {
    const Eigen::Quaterniond q = s.q_WB.normalized();
    q_xyzw = {q.x(), q.y(), q.z(), q.w()};
    for (int k = 0; k < 3; ++k) {
      p[k] = s.p_WB[k];
      v[k] = s.v_WB[k];
      b[k] = s.bias.gyro_rad_s[k];
      b[3 + k] = s.bias.accel_m_s2[k];
    }
  }
  std::array<double, 4> q_xyzw;
  std::array<double, 3> p, v;
  std::array<double, 6> b;
};

// The numeric tangent Jacobian, column k of block b: the fourth-order
// central difference
//   (8 (f(x ⊕ h e_k) − f(x ⊕ −h e_k)) − (f(x ⊕ 2h e_k) − f(x ⊕ −2h e_k))) / 12h
// through the block's manifold Plus (the solver's own perturbation; x + h e_k
// for a vector block), with h = kStep for a manifold block and kStep ·
// max(|x_k|, 1) for a vector block. The residuals are whitened (σ ≳ 1e-5 of
// the parameters' units, |r| ≲ 1e4 in the tests): the truncation error
// (h⁴ f⁽⁵⁾/30) is negligible and the rounding (ε |r| / h ≲ 2e-8) far below
// the tests' 1e-6. A step of 2e-4 (m or rad) moves a residual whitened by
// 1 mm by ≲ 0.2 σ per metre of lever, so a robust residual crosses its Huber
// scale (where ρ is only C¹) within the stencil only when it lies that close
// to it.
//
// Ceres' GradientChecker is not used: it differentiates by Ridders'
// extrapolation from a first step of 1e-2 |x_k|
// (NumericDiffOptions::ridders_relative_initial_step_size; relative_step_size
// does not apply to RIDDERS), which moves a residual whitened by 1 mm by
// tens of σ. The stacked motion-capture factor's Huber-weighted samples then
// cross the scale within the step, also those below it, and the
// extrapolation (which assumes a smooth Taylor series) was off by up to 14×;
// on the point-to-plane contact factor at 615 σ from its plane it was off by
// 3e-5 of the row's largest entry, 5.6e-4 of a small entry, while the
// analytic Jacobians equal the automatic ones to 1e-9 (factors_test.cc).
constexpr double kStep = 1e-4;

JacobianCheck Probe(const ceres::CostFunction& cost,
                    const std::vector<const ceres::Manifold*>& manifolds,
                    const std::vector<const double*>& parameters,
                    double relative_precision) {
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const std::vector<int32_t>& sizes = cost.parameter_block_sizes();
  const size_t nb = sizes.size();
  FEELER_ESTIMATION_CHECK(manifolds.size() == nb && parameters.size() == nb,
                          "one manifold (or null) and one block per parameter");
  const int m = cost.num_residuals();
  JacobianCheck out;
  out.residual.resize(m);
  std::vector<RowMajor> J_ambient(nb);
  std::vector<double*> J_ptrs(nb);
  for (size_t b = 0; b < nb; ++b) {
    J_ambient[b].setZero(m, sizes[b]);
    J_ptrs[b] = J_ambient[b].data();
  }
  if (!cost.Evaluate(parameters.data(), out.residual.data(), J_ptrs.data())) {
    out.error_log = "evaluation with Jacobians failed";
    return out;
  }
  // Evaluates the residual with block b replaced by `x_b`.
  std::vector<const double*> at = parameters;
  Eigen::VectorXd r0(m);
  auto evaluate = [&](size_t b, const double* x_b, Eigen::VectorXd* r) {
    at[b] = x_b;
    const bool ok = cost.Evaluate(at.data(), r->data(), nullptr);
    at[b] = parameters[b];
    return ok;
  };
  if (!cost.Evaluate(parameters.data(), r0.data(), nullptr) ||
      (r0 - out.residual).cwiseAbs().maxCoeff() >
          1e-12 * std::max(1.0, out.residual.cwiseAbs().maxCoeff())) {
    out.error_log = "evaluation without Jacobians failed or differs";
    return out;
  }
  std::ostringstream log;
  double worst = 0.0;
  for (size_t b = 0; b < nb; ++b) {
    const ceres::Manifold* manifold = manifolds[b];
    const int ambient = sizes[b];
    const int tangent = manifold ? manifold->TangentSize() : ambient;
    RowMajor J(m, tangent), N(m, tangent);
    if (manifold) {
      RowMajor P(ambient, tangent);
      manifold->PlusJacobian(parameters[b], P.data());
      J.noalias() = J_ambient[b] * P;
    } else {
      J = J_ambient[b];
    }
    // The residual at x ⊕ t e_k (the manifold's Plus; x + t e_k for a vector).
    std::vector<double> x_t(ambient), delta(tangent, 0.0);
    Eigen::VectorXd r_t(m);
    auto at_step = [&](int k, double t, Eigen::VectorXd* r) {
      if (manifold) {
        std::fill(delta.begin(), delta.end(), 0.0);
        delta[k] = t;
        manifold->Plus(parameters[b], delta.data(), x_t.data());
      } else {
        std::copy(parameters[b], parameters[b] + ambient, x_t.begin());
        x_t[k] += t;
      }
      return evaluate(b, x_t.data(), r);
    };
    for (int k = 0; k < tangent; ++k) {
      const double h =
          manifold ? kStep : kStep * std::max(std::abs(parameters[b][k]), 1.0);
      Eigen::VectorXd d = Eigen::VectorXd::Zero(m);
      // f′ ≈ (8 (f(h) − f(−h)) − (f(2h) − f(−2h))) / 12h.
      for (const auto& [t, w] : {std::pair{h, 8.0}, std::pair{-h, -8.0},
                                 std::pair{2 * h, -1.0}, std::pair{-2 * h, 1.0}}) {
        if (!at_step(k, t, &r_t)) {
          out.error_log = "evaluation at a numeric step failed";
          return out;
        }
        d += w * r_t;
      }
      N.col(k) = d / (12.0 * h);
    }
    out.jacobians.emplace_back(J);
    for (int r = 0; r < m; ++r)
      for (int c = 0; c < tangent; ++c) {
        const double e = std::abs(J(r, c) - N(r, c)) /
                         std::max({std::abs(J(r, c)), std::abs(N(r, c)), 1.0});
        worst = std::max(worst, e);
        if (e > relative_precision)
          log << "block " << b << " row " << r << " col " << c << ": analytic " << J(r, c)
              << ", numeric " << N(r, c) << ", relative error " << e << "\n";
      }
  }
  out.max_relative_error = worst;
  out.ok = std::isfinite(worst) && worst <= relative_precision;
  if (!out.ok) out.error_log = log.str();
  return out;
}

// A contact factor (parameters q_i, p_i, v_i, b_i, n, d) at keyframe i and
// the patch (n_W normalised, d_m).
JacobianCheck ProbeContact(const ceres::CostFunction& cost, const KeyframeState& i,
                           const Eigen::Vector3d& n_W, double d_m,
                           double relative_precision) {
  const ceres::EigenQuaternionManifold quat;
  const ceres::SphereManifold<3> sphere;
  const Blocks a(i);
  const Eigen::Vector3d n = n_W.normalized();
  const std::array<double, 3> n_block = {n.x(), n.y(), n.z()};
  const double d_block = d_m;
  return Probe(
      cost, {&quat, nullptr, nullptr, nullptr, &sphere, nullptr},
      {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data(), n_block.data(), &d_block},
      relative_precision);
}

}  // namespace

JacobianCheck CheckImuFactor(const ImuPreintegration& pre, const KeyframeState& i,
                             const KeyframeState& j, double relative_precision) {
  const std::unique_ptr<ceres::CostFunction> cost(internal::ImuFactor::Create(pre));
  const ceres::EigenQuaternionManifold quat;
  const Blocks a(i), b(j);
  return Probe(*cost, {&quat, nullptr, nullptr, nullptr, &quat, nullptr, nullptr},
               {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data(), b.q_xyzw.data(),
                b.p.data(), b.v.data()},
               relative_precision);
}

JacobianCheck CheckBiasWalkFactor(double dt_s, const ImuNoise& noise,
                                  const KeyframeState& i, const KeyframeState& j,
                                  double relative_precision) {
  const std::unique_ptr<ceres::CostFunction> cost(
      internal::BiasWalkFactor::Create(dt_s, noise));
  const Blocks a(i), b(j);
  return Probe(*cost, {nullptr, nullptr}, {a.b.data(), b.b.data()}, relative_precision);
}

JacobianCheck CheckMocapFactor(const ImuPreintegration& to_sample,
                               const MocapSample& sample, const Eigen::Vector3d& p_BM,
                               double sigma_m, double sigma_rad, const KeyframeState& i,
                               double relative_precision) {
  const std::unique_ptr<ceres::CostFunction> cost(internal::MocapFactor::Create(
      to_sample, sample.q_WM, sample.p_WM, p_BM, sigma_m, sigma_rad));
  const ceres::EigenQuaternionManifold quat;
  const Blocks a(i);
  return Probe(*cost, {&quat, nullptr, nullptr, nullptr},
               {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data()}, relative_precision);
}

JacobianCheck CheckMocapFactorLeverArmBlock(const ImuPreintegration& to_sample,
                                            const MocapSample& sample,
                                            const Eigen::Vector3d& p_BM, double sigma_m,
                                            double sigma_rad, const KeyframeState& i,
                                            double relative_precision) {
  const std::unique_ptr<ceres::CostFunction> cost(
      internal::MocapFactor::WithLeverArmBlock(to_sample, sample.q_WM, sample.p_WM,
                                               sigma_m, sigma_rad));
  const ceres::EigenQuaternionManifold quat;
  const Blocks a(i);
  const std::array<double, 3> lever = {p_BM.x(), p_BM.y(), p_BM.z()};
  return Probe(*cost, {&quat, nullptr, nullptr, nullptr, nullptr},
               {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data(), lever.data()},
               relative_precision);
}

JacobianCheck CheckDepthFactor(const ImuPreintegration& to_sample,
                               const DepthSample& sample, double sigma_m,
                               const KeyframeState& i, double relative_precision) {
  const std::unique_ptr<ceres::CostFunction> cost(
      internal::DepthFactor::Create(to_sample, sample.depth_m, sigma_m));
  const ceres::EigenQuaternionManifold quat;
  const Blocks a(i);
  return Probe(*cost, {&quat, nullptr, nullptr, nullptr},
               {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data()}, relative_precision);
}

JacobianCheck CheckContactFactor(const ImuPreintegration& to_sample,
                                 const model::MeasurementModel* model,
                                 const Eigen::Vector3d& p_BA, double theta, double psi,
                                 double radius_m, double sigma_m, const KeyframeState& i,
                                 const Eigen::Vector3d& n_W, double d_m,
                                 double relative_precision) {
  const std::unique_ptr<ceres::CostFunction> cost(internal::ContactFactor::Create(
      to_sample, model, p_BA, theta, psi, radius_m, sigma_m));
  return ProbeContact(*cost, i, n_W, d_m, relative_precision);
}

JacobianCheck CheckPlaneContactFactor(const ImuPreintegration& to_sample,
                                      const model::MeasurementModel* model,
                                      const Eigen::Vector3d& p_BA, double theta,
                                      double psi, double radius_m, double sigma_m,
                                      const KeyframeState& i, const Eigen::Vector3d& n_W,
                                      double d_m, double relative_precision,
                                      const Eigen::Vector3d& patch_centre_W) {
  FEELER_ESTIMATION_CHECK(model != nullptr, "the contact check needs a model");
  const std::unique_ptr<ceres::CostFunction> cost(internal::PlaneContactFactor::Create(
      to_sample, *model, p_BA, theta, psi, radius_m, sigma_m, patch_centre_W));
  return ProbeContact(*cost, i, n_W, d_m, relative_precision);
}

JacobianCheck CheckFixedPlaneContactFactor(
    const ImuPreintegration& to_sample, const model::MeasurementModel* model,
    const Eigen::Vector3d& p_BA, double theta, double psi, double radius_m,
    const Eigen::Vector3d& n_W, double d_m, double theta_var, double psi_var,
    double rest_var, const KeyframeState& i, double relative_precision) {
  FEELER_ESTIMATION_CHECK(model != nullptr, "the contact check needs a model");
  const internal::FixedPlaneContactFactor cost(to_sample, *model, p_BA, theta, psi,
                                               radius_m, n_W.normalized(), d_m, theta_var,
                                               psi_var, rest_var);
  const ceres::EigenQuaternionManifold quat;
  const Blocks a(i);
  return Probe(cost, {&quat, nullptr, nullptr, nullptr},
               {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data()}, relative_precision);
}

JacobianCheck CheckStackedMocapFactor(const std::vector<ImuPreintegration>& to_sample,
                                      const std::vector<MocapSample>& samples,
                                      const Eigen::Vector3d& p_BM, double sigma_m,
                                      double sigma_rad, double huber_scale,
                                      const KeyframeState& i, double relative_precision) {
  FEELER_ESTIMATION_CHECK(to_sample.size() == samples.size() && !samples.empty(),
                          "one preintegration per motion-capture sample");
  auto cost = std::make_unique<internal::KeyframeMeasurementsFactor>();
  for (size_t s = 0; s < samples.size(); ++s)
    cost->Add(internal::MocapFactor::Create(to_sample[s], samples[s].q_WM,
                                            samples[s].p_WM, p_BM, sigma_m, sigma_rad),
              huber_scale);
  const ceres::EigenQuaternionManifold quat;
  const Blocks a(i);
  return Probe(*cost, {&quat, nullptr, nullptr, nullptr},
               {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data()}, relative_precision);
}

CompressionCheck CheckCompressedMocapStack(
    const std::vector<ImuPreintegration>& to_sample,
    const std::vector<MocapSample>& samples, const Eigen::Vector3d& p_BM, double sigma_m,
    double sigma_rad, double huber_scale, const KeyframeState& i) {
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using Compressed = internal::CompressedKeyframeFactor;
  constexpr int n = Compressed::kTangent;
  FEELER_ESTIMATION_CHECK(to_sample.size() == samples.size() && !samples.empty(),
                          "one preintegration per motion-capture sample");
  auto make_stack = [&] {
    auto stack = std::make_unique<internal::KeyframeMeasurementsFactor>();
    for (size_t s = 0; s < samples.size(); ++s)
      stack->Add(internal::MocapFactor::Create(to_sample[s], samples[s].q_WM,
                                               samples[s].p_WM, p_BM, sigma_m, sigma_rad),
                 huber_scale);
    return stack;
  };
  const Blocks a(i);
  const double* x[4] = {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data()};
  const ceres::EigenQuaternionManifold quat;
  Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
  quat.PlusJacobian(a.q_xyzw.data(), P.data());
  // The tangent Jacobian of a cost with the blocks q, p, v, b and m rows.
  auto tangent = [&](const ceres::CostFunction& cost, Eigen::VectorXd* r) {
    const int m = cost.num_residuals();
    RowMajor J_q(m, 4), J_p(m, 3), J_v(m, 3), J_b(m, 6);
    double* J[4] = {J_q.data(), J_p.data(), J_v.data(), J_b.data()};
    r->resize(m);
    FEELER_ESTIMATION_CHECK(cost.Evaluate(x, r->data(), J),
                            "the stack does not evaluate");
    Compressed::TangentJacobian Jt(m, n);
    Jt << J_q * P, J_p, J_v, J_b;
    return Jt;
  };
  CompressionCheck out;
  const std::unique_ptr<internal::KeyframeMeasurementsFactor> stack = make_stack();
  Eigen::VectorXd r;
  Compressed::TangentJacobian Jt = tangent(*stack, &r);
  out.rows = static_cast<int>(r.size());
  out.JtJ_stack = Jt.transpose() * Jt;
  out.Jtr_stack = Jt.transpose() * r;
  out.cost_stack = 0.5 * r.squaredNorm();
  Compressed::Matrix15 R;
  Eigen::Matrix<double, n + 1, 1> y_storage;
  Eigen::Map<Eigen::Matrix<double, n + 1, 1>> y(y_storage.data());
  out.by_cholesky = Compressed::SquareRootByCholesky(Jt, r, &R, &y);
  Compressed::SquareRootByQr(&Jt, &r, &R, &y);
  out.JtJ_qr = R.transpose() * R;
  out.Jtr_qr = R.transpose() * y.head<n>();

  const Compressed compressed(make_stack());
  Eigen::VectorXd rc;
  const Compressed::TangentJacobian Jc = tangent(compressed, &rc);
  out.JtJ_compressed = Jc.transpose() * Jc;
  out.Jtr_compressed = Jc.transpose() * rc;
  out.cost_compressed = 0.5 * rc.squaredNorm();
  Eigen::VectorXd r_only(n + 1);
  FEELER_ESTIMATION_CHECK(compressed.Evaluate(x, r_only.data(), nullptr),
                          "the compressed stack does not evaluate");
  out.cost_compressed_residual_only = 0.5 * r_only.squaredNorm();
  return out;
}

JacobianCheck CheckMarginalizationPrior(const KeyframeState& x0,
                                        const Eigen::Matrix<double, 15, 15>& H,
                                        const Eigen::Matrix<double, 15, 1>& b,
                                        const KeyframeState& x,
                                        double relative_precision) {
  Blocks at0(x0);
  const std::vector<internal::BlockRef> kept = {{at0.q_xyzw.data(), 4, true},
                                                {at0.p.data(), 3, false},
                                                {at0.v.data(), 3, false},
                                                {at0.b.data(), 6, false}};
  const std::unique_ptr<ceres::CostFunction> cost(
      internal::MarginalizeBlocks(kept, 0, H, b));
  if (!cost) return JacobianCheck();
  const ceres::EigenQuaternionManifold quat;
  const Blocks a(x);
  return Probe(*cost, {&quat, nullptr, nullptr, nullptr},
               {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data()}, relative_precision);
}

JacobianCheck CheckPatchMarginalizationPrior(const Eigen::Vector3d& n0, double d0,
                                             const Eigen::Matrix3d& H,
                                             const Eigen::Vector3d& b,
                                             const Eigen::Vector3d& n, double d,
                                             double relative_precision) {
  double x0[4] = {n0.x(), n0.y(), n0.z(), d0};
  internal::BlockRef normal{x0, 3, false};
  normal.sphere = true;
  const std::vector<internal::BlockRef> kept = {normal, {x0 + 3, 1, false}};
  const std::unique_ptr<ceres::CostFunction> cost(
      internal::MarginalizeBlocks(kept, 0, H, b));
  if (!cost) return JacobianCheck();
  const ceres::SphereManifold<3> sphere;
  double x[4] = {n.x(), n.y(), n.z(), d};
  return Probe(*cost, {&sphere, nullptr}, {x, x + 3}, relative_precision);
}

JacobianCheck CheckCalibratedContactFactor(
    const ImuPreintegration& to_sample, const model::MeasurementModel* model,
    const Eigen::Vector3d& p_BA, const Eigen::Vector3d& gyro_B, double theta, double psi,
    double stiffness_N_m_rad, double knot_weight, double radius_m, double sigma_m,
    const KeyframeState& i, const Eigen::Vector3d& n_W, double d_m,
    const Eigen::Vector3d& calibration, double b_a, double b_b, bool automatic,
    double relative_precision, const Eigen::Vector3d& patch_centre_W) {
  FEELER_ESTIMATION_CHECK(model != nullptr, "the contact check needs a model");
  internal::CalibratedContactInputs in{
      &to_sample,        model,       p_BA,     gyro_B, theta, psi,
      stiffness_N_m_rad, knot_weight, radius_m, sigma_m};
  in.patch_centre_W = patch_centre_W;
  const std::unique_ptr<ceres::CostFunction> cost(
      automatic ? internal::CalibratedContactResidual::CreateAutoDiff(in)
                : internal::CalibratedContactFactor::Create(in));
  const ceres::EigenQuaternionManifold quat;
  const ceres::SphereManifold<3> sphere;
  const Blocks a(i);
  const Eigen::Vector3d n = n_W.normalized();
  const std::array<double, 3> n_block = {n.x(), n.y(), n.z()};
  const std::array<double, 3> cal = {calibration[0], calibration[1], calibration[2]};
  return Probe(
      *cost,
      {&quat, nullptr, nullptr, nullptr, &sphere, nullptr, nullptr, nullptr, nullptr},
      {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data(), n_block.data(), &d_m,
       cal.data(), &b_a, &b_b},
      relative_precision);
}

bool LeverArmKeyframeStackNormalEquations(
    const std::vector<ImuPreintegration>& mocap_to_sample,
    const std::vector<MocapSample>& mocap,
    const std::vector<ImuPreintegration>& depth_to_sample,
    const std::vector<DepthSample>& depth, const Eigen::Vector3d& p_BM, double sigma_m,
    double sigma_rad, double depth_sigma_m, double huber_scale, const KeyframeState& i,
    NormalEquations* stack, NormalEquations* parts) {
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  FEELER_ESTIMATION_CHECK(mocap_to_sample.size() == mocap.size() &&
                              depth_to_sample.size() == depth.size() &&
                              !(mocap.empty() && depth.empty()),
                          "one preintegration per sample, and a sample");
  constexpr int kTangent = internal::LeverArmKeyframeFactor::kTangent;
  const Blocks a(i);
  const std::array<double, 3> lever = {p_BM.x(), p_BM.y(), p_BM.z()};
  const double* x[5] = {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data(),
                        lever.data()};
  Eigen::Matrix<double, 4, 3, Eigen::RowMajor> P;
  ceres::EigenQuaternionManifold().PlusJacobian(x[0], P.data());
  // The tangent Jacobian (m × 18) and residual of `cost` (4 or 5 blocks).
  auto evaluate = [&](const ceres::CostFunction& cost, Eigen::VectorXd* r,
                      Eigen::MatrixXd* J) {
    static constexpr int kSizes[5] = {4, 3, 3, 6, 3}, kOffset[5] = {0, 3, 6, 9, 15};
    const int m = cost.num_residuals();
    const size_t nb = cost.parameter_block_sizes().size();
    std::vector<RowMajor> Jb(nb);
    std::vector<double*> ptr(nb);
    for (size_t b = 0; b < nb; ++b) {
      Jb[b].setZero(m, kSizes[b]);
      ptr[b] = Jb[b].data();
    }
    r->resize(m);
    if (!cost.Evaluate(x, r->data(), ptr.data())) return false;
    J->setZero(m, kTangent);
    J->leftCols<3>() = Jb[0] * P;
    for (size_t b = 1; b < nb; ++b) J->middleCols(kOffset[b], kSizes[b]) = Jb[b];
    return true;
  };
  internal::LeverArmKeyframeFactor factor;
  std::vector<std::unique_ptr<ceres::CostFunction>> own;
  std::vector<double> scales;
  for (size_t s = 0; s < mocap.size(); ++s) {
    factor.Add(internal::MocapFactor::WithLeverArmBlock(
                   mocap_to_sample[s], mocap[s].q_WM, mocap[s].p_WM, sigma_m, sigma_rad),
               huber_scale);
    own.emplace_back(internal::MocapFactor::WithLeverArmBlock(
        mocap_to_sample[s], mocap[s].q_WM, mocap[s].p_WM, sigma_m, sigma_rad));
    scales.push_back(huber_scale);
  }
  for (size_t s = 0; s < depth.size(); ++s) {
    factor.Add(internal::DepthFactor::Create(depth_to_sample[s], depth[s].depth_m,
                                             depth_sigma_m),
               0.0);
    own.emplace_back(internal::DepthFactor::Create(depth_to_sample[s], depth[s].depth_m,
                                                   depth_sigma_m));
    scales.push_back(0.0);
  }
  Eigen::VectorXd r;
  Eigen::MatrixXd J;
  if (!evaluate(factor, &r, &J)) return false;
  stack->H = J.transpose() * J;
  stack->g = J.transpose() * r;
  const double jacobian_path_cost = r.squaredNorm();
  // Without Jacobians the compressed block's residual is (‖r‖, 0, …).
  Eigen::VectorXd r0(factor.num_residuals());
  if (!factor.Evaluate(x, r0.data(), nullptr)) return false;
  stack->cost = r0.squaredNorm();
  parts->H = Eigen::MatrixXd::Zero(kTangent, kTangent);
  parts->g = Eigen::VectorXd::Zero(kTangent);
  parts->cost = 0.0;
  // The parts' unweighted stack, for the square root's path.
  using Lever = internal::LeverArmKeyframeFactor;
  Lever::TangentJacobian J_all(0, kTangent);
  Eigen::VectorXd r_all(0);
  for (size_t k = 0; k < own.size(); ++k) {
    if (!evaluate(*own[k], &r, &J)) return false;
    J_all.conservativeResize(J_all.rows() + J.rows(), kTangent);
    J_all.bottomRows(J.rows()) = J;
    r_all.conservativeResize(r_all.size() + r.size());
    r_all.tail(r.size()) = r;
    const double s = r.squaredNorm(), b = scales[k];
    const bool robust = b > 0 && s > b * b;
    parts->cost += robust ? 2.0 * b * std::sqrt(s) - b * b : s;
    parts->g += (robust ? b / std::sqrt(s) : 1.0) * J.transpose() * r;
    parts->H += J.transpose() * J;
  }
  // The factor's path: the attitude rows apart (Lever::IsAttitudeRow), with
  // the same rows weighted as the block weights them.
  Lever::TangentJacobian J_w(0, kTangent);
  Eigen::VectorXd r_w(0);
  {
    int row = 0;
    for (size_t k = 0; k < own.size(); ++k) {
      const int m = own[k]->num_residuals();
      Eigen::MatrixXd Jk = J_all.middleRows(row, m);
      Eigen::VectorXd rk = r_all.segment(row, m);
      internal::HuberPartWeights h;
      if (internal::HuberPartWeight(rk.squaredNorm(), scales[k], &h)) {
        internal::HuberPartJacobian(h, rk, Jk);
        rk *= h.w;
      }
      J_w.conservativeResize(J_w.rows() + m, kTangent);
      J_w.bottomRows(m) = Jk;
      r_w.conservativeResize(r_w.size() + m);
      r_w.tail(m) = rk;
      row += m;
    }
  }
  std::vector<int> full_rows, attitude_rows;
  for (int k = 0; k < J_w.rows(); ++k)
    (Lever::IsAttitudeRow(J_w.row(k)) ? attitude_rows : full_rows).push_back(k);
  const int mf = static_cast<int>(full_rows.size());
  const int ma = static_cast<int>(attitude_rows.size());
  Lever::TangentJacobian Jf(mf, kTangent);
  Eigen::Matrix<double, Eigen::Dynamic, Lever::kAttitudeColumns> Ja(
      ma, Lever::kAttitudeColumns);
  Eigen::VectorXd rf(mf), ra(ma);
  for (int k = 0; k < mf; ++k) {
    Jf.row(k) = J_w.row(full_rows[static_cast<size_t>(k)]);
    rf[k] = r_w[full_rows[static_cast<size_t>(k)]];
  }
  for (int k = 0; k < ma; ++k) {
    for (int c = 0; c < Lever::kAttitudeColumns; ++c)
      Ja(k, c) = J_w(attitude_rows[static_cast<size_t>(k)], Lever::kAttitudeColumn[c]);
    ra[k] = r_w[attitude_rows[static_cast<size_t>(k)]];
  }
  stack->attitude_rows = ma;
  Lever::Matrix18 R_split, R_full;
  Eigen::Matrix<double, kTangent + 1, 1> split_buffer, full_buffer;
  Lever::Out split(split_buffer.data()), full(full_buffer.data());
  stack->by_cholesky = Lever::SquareRootByCholesky(Jf, rf, Ja, ra, &R_split, &split);
  if (stack->by_cholesky && Lever::SquareRootByCholesky(J_w, r_w, &R_full, &full)) {
    const Eigen::MatrixXd H_split = R_split.transpose() * R_split;
    const Eigen::MatrixXd H_full = R_full.transpose() * R_full;
    const Eigen::VectorXd g_split = R_split.transpose() * split.head<kTangent>();
    const Eigen::VectorXd g_full = R_full.transpose() * full.head<kTangent>();
    stack->split_H_difference =
        (H_split - H_full).cwiseAbs().maxCoeff() / H_full.cwiseAbs().maxCoeff();
    stack->split_g_difference =
        (g_split - g_full).cwiseAbs().maxCoeff() / g_full.cwiseAbs().maxCoeff();
  } else if (stack->by_cholesky) {
    stack->split_H_difference = std::numeric_limits<double>::infinity();
  }
  // The block's own Evaluate (with Jacobians) against the weighted stack
  // built here: its H, g (the Huber weights included) and cost.
  const Eigen::MatrixXd H_w = J_w.transpose() * J_w;
  stack->weighted_H_difference =
      (stack->H - H_w).cwiseAbs().maxCoeff() / H_w.cwiseAbs().maxCoeff();
  const Eigen::VectorXd g_w = J_w.transpose() * r_w;
  stack->weighted_g_difference =
      (stack->g - g_w).cwiseAbs().maxCoeff() / g_w.cwiseAbs().maxCoeff();
  stack->weighted_cost_difference =
      std::abs(jacobian_path_cost - r_w.squaredNorm()) / r_w.squaredNorm();
  return true;
}

}  // namespace feeler::estimation

#include "feeler/estimation/factor_check.h"

#include <ceres/gradient_checker.h>
#include <ceres/manifold.h>
#include <ceres/sphere_manifold.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <vector>

#include "estimation/factors.h"
#include "estimation/marginalization.h"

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

JacobianCheck Probe(const ceres::CostFunction& cost,
                    const std::vector<const ceres::Manifold*>& manifolds,
                    const std::vector<const double*>& parameters,
                    double relative_precision) {
  ceres::NumericDiffOptions options;
  options.relative_step_size = 1e-6;
  ceres::GradientChecker checker(&cost, &manifolds, options);
  ceres::GradientChecker::ProbeResults results;
  JacobianCheck out;
  checker.Probe(parameters.data(), relative_precision, &results);
  // GradientChecker's own verdict compares entry by entry, so an entry that
  // is zero analytically (1e-15) against its numeric difference (1e-13)
  // counts as a relative error of 1, and a residual of 1e-14 evaluated with
  // and without Jacobians differs "relatively". The error here is per entry
  // relative to the largest of |analytic|, |numeric| and 1 (the residuals are
  // whitened: their derivatives are of order 1/σ ≫ 1).
  double worst = 0.0;
  for (size_t b = 0; b < results.local_jacobians.size(); ++b) {
    const ceres::Matrix& J = results.local_jacobians[b];
    const ceres::Matrix& N = results.local_numeric_jacobians[b];
    for (int r = 0; r < J.rows(); ++r)
      for (int c = 0; c < J.cols(); ++c)
        worst =
            std::max(worst, std::abs(J(r, c) - N(r, c)) /
                                std::max({std::abs(J(r, c)), std::abs(N(r, c)), 1.0}));
  }
  out.ok = results.return_value && worst <= relative_precision;
  out.max_relative_error = worst;
  out.residual = results.residuals;
  if (!out.ok) out.error_log = results.error_log;
  return out;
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
  const ceres::EigenQuaternionManifold quat;
  const ceres::SphereManifold<3> sphere;
  const Blocks a(i);
  const Eigen::Vector3d n = n_W.normalized();
  const std::array<double, 3> n_block = {n.x(), n.y(), n.z()};
  const double d_block = d_m;
  return Probe(
      *cost, {&quat, nullptr, nullptr, nullptr, &sphere, nullptr},
      {a.q_xyzw.data(), a.p.data(), a.v.data(), a.b.data(), n_block.data(), &d_block},
      relative_precision);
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

}  // namespace feeler::estimation

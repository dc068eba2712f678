// The contact localiser's 3×3 covariance with every noise source on, against
// a Monte Carlo of the localiser itself: each input drawn from its noise,
// Localise called, the sample covariance of the error against the true wall
// point. A tip contact at large deflection (elastica chord) and a shaft
// contact.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "feeler/config/system_config.h"
#include "feeler/contact/contact_estimator.h"
#include "feeler/model/measurement_model.h"

namespace feeler::contact {
namespace {

// Every source at a level where it moves some entry of the covariance by
// more than twice the Monte Carlo tolerance (checked below, so that the test
// fails if any one source were dropped from the propagation): each moves the
// contact point by 0.3–0.9 mm. `stiffness_rel_std` per case (its effect
// scales with ψ and, on the shaft, with a²/L).
config::SystemConfig NoisyConfig(double stiffness_rel_std) {
  config::SystemConfig c;
  c.model.large_deflection.enabled = true;  // the elastica chord (RodStatics' default)
  c.model.tip_sphere_radius.enabled = true;
  c.model.motor_backlash = {true, 0.00436};  // 1.3 mrad std
  c.motor.ticks_per_rev = 1024;              // 1.8 mrad std
  c.sensors.ft.noise_std[5] = 0.001;         // σ_Γ (N·m): σ_ψ = 1.8 mrad
  c.contact.stiffness_rel_std = stiffness_rel_std;
  c.contact.time_offset_std_s = 0.002;
  c.contact.wall_tilt_std_rad = 0.1;
  return c;
}

struct Case {
  double stiffness_rel_std;
  double theta, psi, contact_distance, contact_distance_var, normal_var;
  Eigen::Vector2d n_A;
  PoseEstimate pose;
};

PoseEstimate NoisyPose() {
  PoseEstimate p;
  p.p_WB = Eigen::Vector3d(0.5, -1.0, -0.6);
  p.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(1.2, Eigen::Vector3d::UnitZ()) *
                              Eigen::AngleAxisd(0.05, Eigen::Vector3d::UnitX()));
  Eigen::Matrix3d A;
  A << 0.6, 0.1, 0.0, 0.0, 0.5, 0.1, 0.05, 0.0, 0.4;
  p.cov_p = 1e-6 * A * A.transpose();                               // correlated, ~0.5 mm
  p.cov_rot = Eigen::Vector3d(0.2, 0.3, 0.25).asDiagonal() * 1e-6;  // ~0.5 mrad
  p.v_WB = Eigen::Vector3d(0.2, 0.15, 0.05);
  p.w_WB = Eigen::Vector3d(0.0, 0.0, 0.4);
  return p;
}

Eigen::Quaterniond Exp(const Eigen::Vector3d& w) {
  const double a = w.norm();
  if (a < 1e-300) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a));
}

// The sample covariance of Localise's error over n draws of every input.
Eigen::Matrix3d MonteCarlo(const ContactLocaliser& loc, const config::SystemConfig& c,
                           const Case& k, int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> N01(0.0, 1.0);
  std::uniform_real_distribution<double> U(-0.5, 0.5);
  const double tick = 2.0 * M_PI / c.motor.ticks_per_rev;
  const double backlash = c.model.motor_backlash.value;
  const double sigma_psi = c.sensors.ft.noise_std[5] / loc.stiffness();
  const Eigen::Matrix3d Lp = k.pose.cov_p.llt().matrixL();
  const Eigen::Matrix3d Lr = k.pose.cov_rot.llt().matrixL();
  const model::MeasurementModel& m = loc.model();
  const Eigen::Matrix3d R_WB = k.pose.q_WB.toRotationMatrix();
  const Eigen::Vector3d n0(k.n_A.x(), k.n_A.y(), 0.0);
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d sum2 = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) {
    // Encoder: quantisation and the backlash's dead band, both uniform.
    const double theta = k.theta + tick * U(rng) + backlash * U(rng);
    // ψ = Γ / c: the moment's noise and the stiffness's relative error.
    const double psi =
        k.psi * (1.0 + c.contact.stiffness_rel_std * N01(rng)) + sigma_psi * N01(rng);
    // The normal's direction in the sweep plane.
    const double alpha = std::sqrt(k.normal_var) * N01(rng);
    const Eigen::Vector2d n_A = Eigen::Rotation2Dd(alpha) * k.n_A;
    // The pose: position and attitude noise, and the pose taken Δt off the
    // sample's instant (time offset) along the motion.
    const double dt = c.contact.time_offset_std_s * N01(rng);
    const Eigen::Vector3d dp(N01(rng), N01(rng), N01(rng));
    const Eigen::Vector3d dr(N01(rng), N01(rng), N01(rng));
    PoseEstimate pose = k.pose;
    pose.p_WB = k.pose.p_WB + Lp * dp + k.pose.v_WB * dt;
    pose.q_WB = Exp(k.pose.w_WB * dt) * k.pose.q_WB * Exp(Lr * dr);
    const double a = k.contact_distance + std::sqrt(k.contact_distance_var) * N01(rng);
    // The truth: the wall's normal tilted out of the sweep plane by τ.
    const double tau = c.contact.wall_tilt_std_rad * N01(rng);
    const Eigen::Vector3d n_true =
        std::cos(tau) * n0 + std::sin(tau) * Eigen::Vector3d::UnitZ();
    const Eigen::Vector3d p_true = m.ContactPointInW(
        R_WB, k.pose.p_WB, loc.p_BA(), k.theta, k.psi, k.contact_distance, n_true);
    const Eigen::Vector3d e =
        loc.Localise(theta, psi, n_A, k.normal_var, pose, a, k.contact_distance_var)
            .p_WC -
        p_true;
    sum += e;
    sum2 += e * e.transpose();
  }
  const Eigen::Vector3d mean = sum / n;
  return (sum2 - n * mean * mean.transpose()) / (n - 1);
}

// max over the entries of |A − B|_ij / sqrt(C_ii C_jj).
double MaxNormalisedDifference(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B,
                               const Eigen::Matrix3d& C) {
  double worst = 0.0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      worst = std::max(worst, std::abs(A(i, j) - B(i, j)) / std::sqrt(C(i, i) * C(j, j)));
  return worst;
}

void CheckAgainstMonteCarlo(const Case& k, const char* name) {
  const config::SystemConfig c = NoisyConfig(k.stiffness_rel_std);
  const ContactLocaliser loc(c);
  const ContactPoint p = loc.Localise(k.theta, k.psi, k.n_A, k.normal_var, k.pose,
                                      k.contact_distance, k.contact_distance_var);
  // N = 400000: the sample covariance's entry (i, j) has the standard error
  // sqrt((C_ii C_jj + C_ij²) / N) ≤ sqrt(2/N) sqrt(C_ii C_jj) = 0.0022 of the
  // normalising scale (Gaussian inputs; the uniform encoder's lighter tails
  // make it smaller). 5 standard errors: 0.011. The first-order propagation
  // leaves out second-order terms: the largest is the normal's, whose
  // contribution ρ sin α has a relative variance error ≈ σ_α² = 0.01 and is
  // under a fifth of any diagonal, so ≤ 0.002; those of ψ, θ and the
  // attitude (σ ≤ 3 mrad, relative error ~σ²) are below 1e-4. Tolerance
  // 0.011 + 0.002.
  constexpr int kDraws = 400000;
  const double tolerance = 5.0 * std::sqrt(2.0 / kDraws) + 0.002;
  const Eigen::Matrix3d S = MonteCarlo(loc, c, k, kDraws, 17);
  const double d = MaxNormalisedDifference(S, p.cov_W, p.cov_W);
  std::printf(
      "%s: std (mm) %.3f %.3f %.3f, Monte Carlo %.3f %.3f %.3f, max normalised "
      "difference %.4f (tolerance %.4f)\n",
      name, 1e3 * std::sqrt(p.cov_W(0, 0)), 1e3 * std::sqrt(p.cov_W(1, 1)),
      1e3 * std::sqrt(p.cov_W(2, 2)), 1e3 * std::sqrt(S(0, 0)), 1e3 * std::sqrt(S(1, 1)),
      1e3 * std::sqrt(S(2, 2)), d, tolerance);
  EXPECT_LT(d, tolerance) << name << "\nlocaliser\n" << p.cov_W << "\nMonte Carlo\n" << S;

  // Each source matters: without it the propagated covariance moves by more
  // than twice the tolerance, so the comparison above would fail without it.
  struct Drop {
    const char* source;
    std::function<void(config::SystemConfig*, Case*)> apply;
  };
  const std::vector<Drop> drops = {
      {"moment noise",
       [](config::SystemConfig* s, Case*) { s->sensors.ft.noise_std[5] = 0; }},
      {"stiffness",
       [](config::SystemConfig* s, Case*) { s->contact.stiffness_rel_std = 0; }},
      {"encoder quantisation",
       [](config::SystemConfig* s, Case*) { s->motor.ticks_per_rev = 1 << 20; }},
      {"backlash",
       [](config::SystemConfig* s, Case*) { s->model.motor_backlash.enabled = false; }},
      {"pose position", [](config::SystemConfig*, Case* q) { q->pose.cov_p.setZero(); }},
      {"pose rotation",
       [](config::SystemConfig*, Case* q) { q->pose.cov_rot.setZero(); }},
      {"time offset",
       [](config::SystemConfig* s, Case*) { s->contact.time_offset_std_s = 0; }},
      {"normal angle", [](config::SystemConfig*, Case* q) { q->normal_var = 0; }},
      {"wall tilt",
       [](config::SystemConfig* s, Case*) { s->contact.wall_tilt_std_rad = 0; }},
      {"contact distance",
       [](config::SystemConfig*, Case* q) { q->contact_distance_var = 0; }},
  };
  for (const Drop& drop : drops) {
    if (std::string(drop.source) == "contact distance" && k.contact_distance_var == 0)
      continue;
    // On the shaft ρ is the rod's radius (1 mm): the normal's direction moves
    // the point by ρ σ_α = 0.1 mm, 1 % of its variance, below what the Monte
    // Carlo resolves; the tip case checks that source.
    if (std::string(drop.source) == "normal angle" && k.contact_distance_var > 0)
      continue;
    config::SystemConfig c2 = c;
    Case k2 = k;
    drop.apply(&c2, &k2);
    const ContactLocaliser loc2(c2);
    const ContactPoint p2 =
        loc2.Localise(k2.theta, k2.psi, k2.n_A, k2.normal_var, k2.pose,
                      k2.contact_distance, k2.contact_distance_var);
    const double change = MaxNormalisedDifference(p.cov_W, p2.cov_W, p.cov_W);
    EXPECT_GT(change, 2.0 * tolerance) << name << ": without " << drop.source;
    std::printf("  without %s: %.4f\n", drop.source, change);
  }
}

TEST(ContactLocaliser, TipCovarianceWithEveryNoiseSourceMatchesMonteCarlo) {
  // ψ = 0.3 rad: the elastica chord is 1 % shorter than L and shrinking,
  // ∂p_AT/∂ψ differs from the nominal chord's by ~27 mm/rad.
  Case k;
  k.stiffness_rel_std = 0.003;  // 0.9 mrad at ψ = 0.3
  k.theta = -0.9;
  k.psi = 0.3;
  k.contact_distance = config::RodConfig().length_m;
  k.contact_distance_var = 0.0;
  k.normal_var = 0.1 * 0.1;
  k.n_A = Eigen::Vector2d(-0.45, 0.89).normalized();
  k.pose = NoisyPose();
  CheckAgainstMonteCarlo(k, "tip");
}

TEST(ContactLocaliser, ShaftCovarianceWithEveryNoiseSourceMatchesMonteCarlo) {
  // ∂p/∂ψ = a²/L = 0.18 m/rad on the shaft: σ_ψ moves the point 0.33 mm,
  // the stiffness's 2 % at ψ = 0.15 by 0.55 mm.
  Case k;
  k.stiffness_rel_std = 0.02;
  k.theta = 0.7;
  k.psi = 0.15;
  k.contact_distance = 0.3;
  k.contact_distance_var = 0.001 * 0.001;
  k.normal_var = 0.1 * 0.1;
  k.n_A = Eigen::Vector2d(-0.2, 0.98).normalized();
  k.pose = NoisyPose();
  CheckAgainstMonteCarlo(k, "shaft");
}

}  // namespace
}  // namespace feeler::contact

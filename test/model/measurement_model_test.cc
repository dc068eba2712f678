// The measurement model in double and in ceres::Jet: the same values, and
// Jet derivatives equal to central differences of the double instantiation,
// for the three chord forms (the elastica away from its grid nodes), at the
// tip and on the shaft.
#include "feeler/model/measurement_model.h"

#include <ceres/jet.h>
#include <ceres/rotation.h>
#include <gtest/gtest.h>

#include <cmath>

#include "feeler/model/rod.h"

namespace feeler::model {
namespace {

using Chord = MeasurementModel::Chord;

// Parameters of the tests: ω (3, the attitude as a rotation vector), p_WB (3),
// p_BA (3), θ, ψ, a, the normal's angle φ_n in the sweep plane.
constexpr int kParams = 13;
using Jet = ceres::Jet<double, kParams>;
using Params = Eigen::Matrix<double, kParams, 1>;

constexpr double kLength = 0.491;

MeasurementModel Model(Chord chord) {
  MeasurementModel::Parameters p;
  p.length_m = kLength;
  p.EI_N_m2 = 1.15e11 * 7.85e-13;
  p.tip_radius_m = 0.004;
  p.rod_radius_m = 0.5 * 0.00197;
  p.chord = chord;
  return MeasurementModel(p, &SharedElasticaTable());
}

// p_WT (rows 0–2) and p_WC (rows 3–5) as functions of the parameters.
template <typename T>
Eigen::Matrix<T, 6, 1> Points(const MeasurementModel& m,
                              const Eigen::Matrix<T, kParams, 1>& x) {
  T R[9];
  ceres::AngleAxisToRotationMatrix(x.data(), R);  // column major
  const Matrix3<T> R_WB = Eigen::Map<const Matrix3<T>>(R);
  const Vector3<T> p_WB = x.template segment<3>(3);
  const Vector3<T> p_BA = x.template segment<3>(6);
  using std::cos;
  using std::sin;
  const Vector3<T> n_A(cos(x(12)), sin(x(12)), T(0.0));
  Eigen::Matrix<T, 6, 1> out;
  out.template head<3>() = m.TipPositionInW(R_WB, p_WB, p_BA, x(9), x(10));
  out.template tail<3>() = m.ContactPointInW(R_WB, p_WB, p_BA, x(9), x(10), x(11), n_A);
  return out;
}

Params Point(double psi, double a) {
  Params x;
  x << 0.02, -0.03, 0.7, 1.0, -2.0, -0.5, 0.3, 0.01, 0.02, 0.4, psi, a, 1.3;
  return x;
}

// The elastica table's grid: 0.8 rad in 320 intervals (rod.cc).
constexpr double kTableStep = 0.8 / 320;

TEST(MeasurementModel, JetValuesMatchTheDoubleInstantiation) {
  // The Jet's scalar part goes through the same operations as the double,
  // except that a Jet divides by multiplying with the inverse: equal to a few
  // ulp of the O(1 m) values (4e-16 m per rounding; 2e-15).
  for (Chord chord : {Chord::kNominal, Chord::kQuadratic, Chord::kElastica}) {
    const MeasurementModel m = Model(chord);
    for (double psi : {-0.31, 0.0, 0.05, 0.2 + 0.37 * kTableStep, 0.75, 0.9}) {
      for (double a : {kLength, 0.3}) {
        const Params x0 = Point(psi, a);
        Eigen::Matrix<Jet, kParams, 1> xj;
        for (int i = 0; i < kParams; ++i) xj(i) = Jet(x0(i), i);
        const Eigen::Matrix<Jet, 6, 1> pj = Points(m, xj);
        const Eigen::Matrix<double, 6, 1> p0 = Points(m, x0);
        for (int r = 0; r < 6; ++r)
          EXPECT_NEAR(pj(r).a, p0(r), 2e-15)
              << "chord " << static_cast<int>(chord) << " psi " << psi << " a " << a
              << " row " << r;
      }
    }
  }
}

TEST(MeasurementModel, JetDerivativesMatchCentralDifferences) {
  // h = 1e-6 keeps ψ ± h inside one segment of the elastica table (ψ is
  // 0.37 of a 2.5 mrad step past a node), where the table is linear: the
  // central difference then sees the same slope as the Jet. Truncation
  // O(h² |p'''|) ~ 1e-12, round-off ~1e-16/h = 1e-10: 1e-8 on each entry
  // (entries O(0.01–1)).
  const double h = 1e-6;
  for (Chord chord : {Chord::kNominal, Chord::kQuadratic, Chord::kElastica}) {
    const MeasurementModel m = Model(chord);
    for (double psi : {-0.31 - 0.41 * kTableStep, 0.05 + 0.5 * kTableStep,
                       0.2 + 0.37 * kTableStep, 0.6 + 0.8 * kTableStep}) {
      for (double a : {kLength, 0.3}) {
        const Params x0 = Point(psi, a);
        Eigen::Matrix<Jet, kParams, 1> xj;
        for (int i = 0; i < kParams; ++i) xj(i) = Jet(x0(i), i);
        const Eigen::Matrix<Jet, 6, 1> pj = Points(m, xj);
        for (int i = 0; i < kParams; ++i) {
          Params xp = x0, xm = x0;
          xp(i) += h;
          xm(i) -= h;
          const Eigen::Matrix<double, 6, 1> numeric =
              (Points(m, xp) - Points(m, xm)) / (2 * h);
          for (int r = 0; r < 6; ++r)
            EXPECT_NEAR(pj(r).v(i), numeric(r), 1e-8)
                << "chord " << static_cast<int>(chord) << " psi " << psi << " a " << a
                << " row " << r << " param " << i;
        }
      }
    }
  }
}

TEST(MeasurementModel, ElasticaSlopeDiffersFromTheNominalChordsAtLargeDeflection) {
  // At ψ = 0.3 the elastica's chord is shorter than L and shrinking:
  // ∂p_AT/∂ψ has an inward x part beyond the nominal −L sin ψ. This is the
  // slope the localiser's Jacobian now uses (it used the nominal one).
  const double psi = 0.3 + 0.5 * kTableStep;
  using J1 = ceres::Jet<double, 1>;
  const Vector3<J1> e = Model(Chord::kElastica).TipPositionInA(J1(psi, 0));
  const Vector3<J1> n = Model(Chord::kNominal).TipPositionInA(J1(psi, 0));
  EXPECT_NEAR(n(0).v(0), -kLength * std::sin(psi), 1e-15);
  EXPECT_NEAR(n(1).v(0), kLength * std::cos(psi), 1e-15);
  // The chord length is ≈ L (1 − 0.1 ψ²) (measurement_model.h), so
  // ∂ℓ/∂ψ ≈ −0.2 ψ L ≈ −30 mm/rad at 0.3 rad and the x slope is ≈ 27 mm/rad
  // more negative than the nominal's −145 mm/rad; the bounds take 5–50.
  EXPECT_LT(e(0).v(0), n(0).v(0) - 0.005);
  EXPECT_GT(e(0).v(0), n(0).v(0) - 0.05);
  // The chord angle is ψ in both.
  EXPECT_NEAR(std::atan2(e(1).a, e(0).a), psi, 1e-14);
}

TEST(MeasurementModel, ComposesPoseJointMotorAndDeflection) {
  // Identity attitude about x and y: p_WT = p_WB + R_WB (p_BA + Rz(θ) p_AT);
  // the planar form of SYSTEM.md §7 with the nominal chord gives
  // x_t = x_c + h cos φ + L cos(φ + θ + ψ), y_t likewise.
  const MeasurementModel m = Model(Chord::kNominal);
  const double yaw = 0.5, h = 0.3, theta = 0.2, psi = 0.1;
  const Eigen::Vector3d p_WB(1, 2, -1), p_BA(h, 0, 0.05);
  const Eigen::Matrix3d R_WB = RotZ(yaw);
  const Eigen::Vector3d p_WT = m.TipPositionInW(R_WB, p_WB, p_BA, theta, psi);
  EXPECT_NEAR(p_WT.x(), 1 + h * std::cos(yaw) + kLength * std::cos(yaw + theta + psi),
              1e-15);
  EXPECT_NEAR(p_WT.y(), 2 + h * std::sin(yaw) + kLength * std::sin(yaw + theta + psi),
              1e-15);
  EXPECT_NEAR(p_WT.z(), -1 + 0.05, 1e-15);
  // From the pose of A: the same point.
  const Eigen::Vector3d p_WA = p_WB + R_WB * p_BA;
  EXPECT_TRUE(m.TipPositionFromA(Eigen::Matrix3d(R_WB * RotZ(theta)), p_WA, psi)
                  .isApprox(p_WT, 1e-15));
}

TEST(MeasurementModel, QuadraticChordKeepsTheChordAngle) {
  // (L − 0.6 w²/L, w) points along ψ exactly, its x-shortening is 0.6 w²/L
  // and w → L tan ψ for small ψ (SYSTEM.md §6: 2.9 mm at ψ = 0.1).
  const MeasurementModel m = Model(Chord::kQuadratic);
  for (double psi : {-0.3, -0.05, 0.0, 1e-6, 0.1, 0.2, 0.5}) {
    const Eigen::Vector3d p = m.TipPositionInA(psi);
    EXPECT_NEAR(std::atan2(p.y(), p.x()), psi, 1e-14) << psi;
    EXPECT_NEAR(kLength - p.x(), 0.6 * p.y() * p.y() / kLength, 1e-15) << psi;
  }
  EXPECT_NEAR(m.TipPositionInA(0.1).y(), 0.0490, 1e-4);
  EXPECT_NEAR(kLength - m.TipPositionInA(0.1).x(), 2.93e-3, 0.01e-3);
  // Smooth through ψ = 0 (no 0/0 in the Jet's derivative).
  using J1 = ceres::Jet<double, 1>;
  const Vector3<J1> z = m.TipPositionInA(J1(0.0, 0));
  EXPECT_NEAR(z(1).v(0), kLength, 1e-15);
  EXPECT_NEAR(z(0).v(0), 0.0, 1e-15);
}

TEST(MeasurementModel, WallPointIsOneOffsetBehindTheLoadedPoint) {
  // At the tip ρ = r along −n; on the shaft ρ = the rod's radius from the
  // load point (a, Γa²/3EI, 0) = (a, ψ a²/L, 0).
  const MeasurementModel m = Model(Chord::kElastica);
  const Eigen::Vector3d n_A(0.6, 0.8, 0.0);
  const double psi = 0.1;
  const Eigen::Vector3d tip =
      m.ContactPointInA(psi, kLength, n_A) - m.TipPositionInA(psi);
  EXPECT_TRUE(tip.isApprox(-0.004 * n_A, 1e-14));
  const double a = 0.3;
  const Eigen::Vector3d shaft = m.ContactPointInA(psi, a, n_A);
  EXPECT_TRUE(shaft.isApprox(
      Eigen::Vector3d(a, psi * a * a / kLength, 0.0) - 0.5 * 0.00197 * n_A, 1e-14));
  EXPECT_TRUE(m.IsShaftContact(a));
  EXPECT_FALSE(m.IsShaftContact(kLength));
  EXPECT_FALSE(m.IsShaftContact(0.0));
}

TEST(MeasurementModel, RodStaticsDelegatesToTheModel) {
  const config::SystemConfig cfg;
  config::ModelEffects e = config::ModelEffects::Nominal();
  e.large_deflection.enabled = true;
  for (auto form : {RodStatics::LargeDeflectionModel::kQuadratic,
                    RodStatics::LargeDeflectionModel::kElastica}) {
    const RodStatics rod(cfg.rod, cfg.tip, e, {form});
    const Chord chord = form == RodStatics::LargeDeflectionModel::kElastica
                            ? Chord::kElastica
                            : Chord::kQuadratic;
    EXPECT_EQ(rod.model().parameters().chord, chord);
    for (double psi : {-0.4, 0.013, 0.3})
      EXPECT_EQ(rod.TipPositionInA(psi), rod.model().TipPositionInA(psi));
    // The one call for p_WT from a pose (the simulator's).
    Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
    X_WB.linear() = Eigen::Matrix3d(Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
                                    Eigen::AngleAxisd(0.02, Eigen::Vector3d::UnitX()));
    X_WB.translation() = Eigen::Vector3d(1.0, -2.0, -0.5);
    const Eigen::Vector3d p_BA(0.3, 0.0, 0.02);
    EXPECT_EQ(
        rod.TipPositionInW(X_WB, p_BA, 0.4, 0.2),
        rod.model().TipPositionInW(Eigen::Matrix3d(X_WB.linear()),
                                   Eigen::Vector3d(X_WB.translation()), p_BA, 0.4, 0.2));
    EXPECT_TRUE(
        rod.TipPositionInW(X_WB, p_BA, 0.4, 0.2)
            .isApprox(X_WB * (p_BA + RotZ(0.4) * rod.TipPositionInA(0.2)), 1e-15));
  }
  const RodStatics nominal(cfg.rod, cfg.tip, config::ModelEffects::Nominal());
  EXPECT_EQ(nominal.model().parameters().chord, Chord::kNominal);
}

}  // namespace
}  // namespace feeler::model

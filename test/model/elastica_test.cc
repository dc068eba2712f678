#include "feeler/model/elastica.h"

#include <gtest/gtest.h>

#include <cmath>

#include "feeler/config/system_config.h"

namespace feeler::model {
namespace {

const config::RodConfig kRod;

TEST(Elastica, SmallLoadMatchesCantileverFormula) {
  // Tip load F: w = F L³/(3EI), tip slope F L²/(2EI), Γ = F L (linear theory).
  // The load gives F L²/EI = 1e-4, so the geometric nonlinearity is O(1e-8)
  // relative: 1e-6 relative tolerance is loose for it and tight for a sign or
  // factor error.
  const double EI = kRod.EI(), L = kRod.length_m;
  const double F = 1e-4 * EI / (L * L);
  const ElasticaSolution s = SolveElastica(EI, L, F, M_PI / 2);
  ASSERT_TRUE(s.converged);
  EXPECT_NEAR(s.p_AT.y(), F * L * L * L / (3 * EI), 1e-6 * F * L * L * L / (3 * EI));
  EXPECT_NEAR(s.tip_slope, F * L * L / (2 * EI), 1e-6 * F * L * L / (2 * EI));
  EXPECT_NEAR(s.base_moment, F * L, 1e-6 * F * L);
  // Axial shortening of the linear shape: 0.6 w²/L (inextensible rod).
  const double w = s.p_AT.y();
  EXPECT_NEAR(L - s.p_AT.x(), 0.6 * w * w / L, 1e-4 * 0.6 * w * w / L);
}

TEST(Elastica, LargeLoadMatchesPublishedTable) {
  // Bisshopp & Drucker (1945) / Mattiasson (1981), perpendicular tip load
  // P L²/EI = 1: horizontal tip displacement 0.05643 L, vertical 0.30172 L,
  // tip rotation 0.46135 rad. The table has 5 digits: tolerance 1e-5 L.
  const ElasticaSolution s = SolveElastica(1.0, 1.0, 1.0, M_PI / 2);
  ASSERT_TRUE(s.converged);
  EXPECT_NEAR(1.0 - s.p_AT.x(), 0.05643, 1e-5);
  EXPECT_NEAR(s.p_AT.y(), 0.30172, 1e-5);
  EXPECT_NEAR(s.tip_slope, 0.46135, 1e-5);
  // Γ = x_L F (moment of the perpendicular load about the clamp).
  EXPECT_NEAR(s.base_moment, s.p_AT.x(), 1e-9);
}

TEST(Elastica, ConvergedWithRespectToTheStepCount) {
  // RK4 error ∝ h⁴: 400 and 1600 steps agree to < 1e-12 L at ψ ≈ 0.4.
  ElasticaOptions fine;
  fine.steps = 1600;
  const ElasticaSolution a = SolveElastica(1.0, 1.0, 1.5, M_PI / 2);
  const ElasticaSolution b = SolveElastica(1.0, 1.0, 1.5, M_PI / 2, fine);
  EXPECT_LT((a.p_AT - b.p_AT).norm(), 1e-12);
}

TEST(Elastica, ChordAngleSolveHitsTheTarget) {
  const double EI = kRod.EI(), L = kRod.length_m;
  for (double psi : {-0.3, 0.05, 0.1, 0.2, 0.6}) {
    const ElasticaSolution s = SolveElasticaForChordAngle(EI, L, psi);
    ASSERT_TRUE(s.converged) << psi;
    EXPECT_NEAR(s.chord_angle, psi, 1e-10);
    EXPECT_NEAR(std::atan2(s.p_AT.y(), s.p_AT.x()), psi, 1e-10);
  }
  // An inclined load (wall normal 30° off y_A) also reaches the angle.
  const ElasticaSolution s = SolveElasticaForChordAngle(EI, L, 0.2, M_PI / 2 + 0.5);
  ASSERT_TRUE(s.converged);
  EXPECT_NEAR(s.chord_angle, 0.2, 1e-10);
}

TEST(Elastica, TableMatchesDirectSolves) {
  // Linear interpolation on a 0.00125 rad grid of a function with second
  // derivative ~0.2: error < 0.2·0.00125²/8 ≈ 4e-8 (relative to L); 1e-7.
  const ElasticaTable table;
  for (double psi : {0.0, 0.013, 0.1, 0.2, 0.37, 0.75}) {
    const ElasticaSolution s = SolveElasticaForChordAngle(1.0, 1.0, psi);
    ASSERT_TRUE(s.converged);
    EXPECT_NEAR(table.ChordLengthRatio(psi), s.chord_length, 1e-7) << psi;
    EXPECT_NEAR(table.ChordLengthRatio(-psi), s.chord_length, 1e-7) << psi;
    EXPECT_NEAR(table.MomentRatio(psi), s.base_moment, 1e-6) << psi;
    EXPECT_NEAR(table.MomentRatio(-psi), -s.base_moment, 1e-6) << psi;
  }
}

TEST(Elastica, ChordAngleFromMomentRatioInvertsTheTable) {
  // The inverse of the table's piecewise-linear moment is exact up to
  // rounding (1e-12 rad); against the elastica solve it inherits the
  // moment's interpolation error (1e-6 in Γ L / EI, slope ≥ 3: 1e-6 rad).
  const ElasticaTable table;
  for (double psi : {0.0, 0.004, 0.1, 0.2, 0.37, 0.79}) {
    EXPECT_NEAR(table.ChordAngleFromMomentRatio(table.MomentRatio(psi)), psi, 1e-12)
        << psi;
    EXPECT_NEAR(table.ChordAngleFromMomentRatio(-table.MomentRatio(psi)), -psi, 1e-12)
        << psi;
    const ElasticaSolution s = SolveElasticaForChordAngle(1.0, 1.0, psi);
    ASSERT_TRUE(s.converged);
    EXPECT_NEAR(table.ChordAngleFromMomentRatio(s.base_moment), psi, 1e-6) << psi;
  }
  // The elastica stiffens: the chord angle of a moment is below the linear
  // law's Γ L / (3 EI) by ≈ 0.15 ψ³ (0.2 rad: 1.2 mrad; SYSTEM.md §6).
  const double m = table.MomentRatio(0.2);
  EXPECT_GT(m / 3.0 - 0.2, 0.8e-3);
  EXPECT_LT(m / 3.0 - 0.2, 1.6e-3);
}

TEST(Elastica, SmallTablesHaveEnoughSweepPoints) {
  // A table over a range shorter than one sweep step (Δψ ≈ 0.01 rad) still
  // resamples from four sweep points: finite, and within the table's own
  // linear-interpolation error (step 6.25e-4 rad: < 1e-7) of direct solves.
  const ElasticaTable table(0.005, 8);
  for (double psi : {0.0, 0.001, 0.0025, 0.005}) {
    const ElasticaSolution s = SolveElasticaForChordAngle(1.0, 1.0, psi);
    ASSERT_TRUE(s.converged);
    EXPECT_NEAR(table.ChordLengthRatio(psi), s.chord_length, 1e-7) << psi;
    EXPECT_NEAR(table.MomentRatio(psi), s.base_moment, 1e-6) << psi;
  }
}

TEST(Elastica, CompiledInTableHoldsTheSweepsNumbers) {
  // ElasticaTable(0.8, 320) (SharedElasticaTable) is compiled in. The sweep
  // of the 640-interval grid has its points at every other node: ψ = 2k ·
  // (0.8/640) is k · (0.8/320) to the bit (halving is exact), so the same
  // resampling gives the same doubles there. At a node the lookup returns the
  // node's number; 1e-15 allows for the last bit of ψ/step and still fails
  // at any change of the sweep (its own resampling error is ~1e-9).
  const ElasticaTable compiled(0.8, 320);
  const ElasticaTable swept(0.8, 640);
  for (int k = 0; k <= 320; ++k) {
    const double psi = k * (0.8 / 320);
    EXPECT_NEAR(compiled.ChordLengthRatio(psi), swept.ChordLengthRatio(psi), 1e-15) << k;
    EXPECT_NEAR(compiled.MomentRatio(psi), swept.MomentRatio(psi), 1e-15) << k;
  }
}

}  // namespace
}  // namespace feeler::model

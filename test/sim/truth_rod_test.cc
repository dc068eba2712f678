// The simulator's truth rod held on a wall (src/sim/truth_rod.h): the state
// a contact step leaves, from which the next free step decides the release.
#include "../../src/sim/truth_rod.h"

#include <gtest/gtest.h>

#include <cmath>

#include "feeler/config/system_config.h"
#include "feeler/model/rod_dynamics.h"
#include "feeler/sim/rod_contact.h"

namespace feeler::sim {
namespace {

// A tip held on a plane with the ROV still: the chord does not turn, so the
// wall holds ψ_c(t) = χ − θ(t). The servo speeds up away from the wall at
// θ̈ = 10 rad/s² (the rate a servo reaches just after a turnaround; the
// simulator's motor reached 9.9 rad/s² at the release of a 1 rad/s sweep).
struct HeldRod {
  config::SystemConfig sys;
  TruthRod rod{sys, sys.tip, sys.model};
  static constexpr double kDt = 1e-3;  // the simulator's step
  static constexpr double kThetaDdot = 10.0;
  static constexpr double kThetaDot0 = 0.5;
  double chi = 0.0;

  double Theta(double t) const { return kThetaDot0 * t + 0.5 * kThetaDdot * t * t; }
  double ThetaDot(double t) const { return kThetaDot0 + kThetaDdot * t; }
  model::RodBaseMotion Base(double t) const {
    return model::MakeRodBaseMotion(0.0, Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                                    Eigen::Vector3d::Zero(), Theta(t), ThetaDot(t),
                                    kThetaDdot);
  }
  // Steps 0 … k − 1 held on the wall, as the simulator does each step: save,
  // step free, then constrain to the wall's ψ.
  void HoldUntil(int k) {
    rod.Reset();
    for (int i = 1; i <= k; ++i) {
      const double t0 = (i - 1) * kDt, t1 = i * kDt;
      rod.Save();
      rod.Step(kDt, Base(t0));
      RodContact c;
      c.kind = ContactKind::kTip;
      c.psi = chi - Theta(t1);
      rod.Constrain(kDt, Base(t0), c);
    }
  }
};

TEST(TruthRod, AHeldRodLeavesTheWallWhenTheWallWouldHaveToPull) {
  // The contact step leaves ψ̇ = −θ̇ at the step's end (the chord's rate is
  // zero): the step's mean rate lags it by θ̈ dt / 2 = 5 mrad/s. The next free
  // step decides the release: the free rod lies inside the wall (ψ below the
  // wall's, as the wall pushes ψ up) exactly when holding it takes a push,
  // ContactForce > 0 (the stiffness against the damping of the straightening
  // rod). With the mean rate the free step started 5 mrad/s too slow and the
  // tip left the wall while it still pressed, up to ψ_c ≈ θ̈ / ω² (≈ 2–4 mrad;
  // 2–4.5 mrad in the simulated 1 rad/s sweeps), touching again a step later.
  HeldRod h;
  const model::RodDynamics dynamics(h.sys.rod, h.sys.tip, h.sys.model,
                                    h.sys.fluid_density());
  const int k = 50;  // 50 ms held: θ̇ = 1 rad/s
  const double t = k * HeldRod::kDt;
  int pressing = 0, pulling = 0;
  for (const double psi_c_mrad : {8.0, 4.0, 3.0, 2.0, 1.5, 1.0, 0.5, -0.5, -2.0}) {
    const double psi_c = 1e-3 * psi_c_mrad;
    h.chi = h.Theta(t) + psi_c;
    h.HoldUntil(k);
    ASSERT_NEAR(h.rod.psi(), psi_c, 1e-12);
    const model::RodBaseMotion base = h.Base(t);
    const double force_N = dynamics.ContactForce(base, psi_c, -base.angular_velocity,
                                                 -base.angular_acceleration);
    // Within 1e-4 N (≈ 0.05 mN·m at the tip, 1/20 of the moment noise) the
    // contact is at the release and either outcome is right.
    if (std::abs(force_N) < 1e-4) continue;
    h.rod.Save();
    h.rod.Step(HeldRod::kDt, base);
    const double psi_wall = h.chi - h.Theta(t + HeldRod::kDt);
    const bool inside_wall = h.rod.psi() < psi_wall;
    EXPECT_EQ(inside_wall, force_N > 0.0)
        << "ψ_c " << psi_c_mrad << " mrad, wall force " << force_N << " N";
    (force_N > 0.0 ? pressing : pulling)++;
  }
  // Both sides of the release were tried.
  EXPECT_GE(pressing, 4);
  EXPECT_GE(pulling, 1);
}

}  // namespace
}  // namespace feeler::sim

// The gap diagnosis on simulated logs with one effect of SYSTEM.md §10
// injected at a time, diagnosed from the model that lacks it (the scenario's
// own config), and on the same logs without an effect. The injected effect
// is known from the scenario, never read from truth/.
#include "feeler/diagnosis/diagnose.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "common/scenario_run.h"
#include "feeler/diagnosis/replay.h"
#include "feeler/pipeline/diagnose_log.h"

namespace feeler::diagnosis {
namespace {

struct Diagnosed {
  DiagnosisResult result;
  bool ok = false;
  std::string error;
};

// Short logs and a coarser grid than the verb's default keep the suite fast;
// the grid's fine step is still well below every tolerance below.
Diagnosed DiagnoseScenario(
    const std::string& scenario, const std::vector<std::string>& overrides,
    const std::function<void(config::SystemConfig*)>& edit_model = nullptr,
    bool verb_grid = false,
    const std::function<void(DiagnoseOptions*)>& edit_options = nullptr) {
  Diagnosed d;
  testing::ScenarioRun run = testing::RunScenario(scenario, overrides);
  if (!run.ok) {
    d.error = run.error;
    return d;
  }
  LogData data;
  if (!LoadLogData(run.dir, io::BagTopics(), run.system, &data, &d.error)) return d;
  DiagnoseOptions o;
  if (!verb_grid) {
    o.folds = 4;
    o.coarse_points = 9;
    o.fine_points = 5;
  }
  const ReplayOptions from_config = ReplayOptions::FromConfig(run.system);
  o.replay.moment_model_std_N_m = from_config.moment_model_std_N_m;
  o.replay.moment_model_rel_std = from_config.moment_model_rel_std;
  config::SystemConfig model = run.system;
  model.medium = run.scenario.medium;
  if (edit_model) edit_model(&model);
  if (edit_options) edit_options(&o);
  d.ok = Diagnose(data, model, o, &d.result, &d.error);
  return d;
}

struct Case {
  std::string effect;
  std::vector<std::string> set;
  double value;
  double tolerance;  // relative
  int duration_s = 16;
};

// Tolerances (relative to the injected value): the time and encoder offsets
// reach 1 % on these 16 s logs (the motor channel sees them directly, 20 σ per
// 5 ticks); the stiffness 5 % (seen only through the contact points'
// scatter and the free rod at the turnarounds: 1.178 on seed 1); the FT drift
// 20 % on a 25 s log (a ramp of 2.5 mN·m, 2.5 σ at the end; the verb, 4
// folds, on the same log: 0.995e-4, 1.10e-4 before the zero's prior was
// weighed as its rows, diagnose.cc FoldCost). Kept at 20 %: the drift's
// gain is small (penalised 10.3 there), its fit the least certain here.
const std::vector<Case>& MissionCases() {
  static const std::vector<Case> cases = {
      {"time_offset", {"effects.time_offset.enabled=true"}, 0.02, 0.01},
      {"encoder_offset", {"effects.encoder_offset.enabled=true"}, 5.0, 0.01},
      {"stiffness_scale",
       {"effects.stiffness_scale.enabled=true", "effects.stiffness_scale.value=1.15"},
       1.15,
       0.05},
      {"ft_bias_drift", {"effects.ft_bias_drift.enabled=true"}, 1e-4, 0.2, 25},
  };
  return cases;
}

void ExpectFirst(const Diagnosed& d, const Case& c, const std::string& label) {
  ASSERT_TRUE(d.ok) << label << ": " << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& top = d.result.ranking.front();
  EXPECT_EQ(top.effect, c.effect) << label;
  EXPECT_TRUE(top.significant) << label;
  EXPECT_TRUE(d.result.significant_gap) << label;
  EXPECT_NEAR(top.value, c.value, c.tolerance * std::abs(c.value)) << label;
  // Closing the gap, measured against the log's noise floor (which leaves the
  // replay's own residual mismatch in the gap): at least the significance
  // rule's 25 % (measured 44 % for the stiffness on seed 1, the offsets and
  // the drift higher).
  EXPECT_GE(top.closure, 0.25) << label;
}

TEST(DiagnoseMission, RanksTheInjectedEffectFirstAndRecoversItsParameter) {
  for (const Case& c : MissionCases()) {
    std::vector<std::string> set = c.set;
    set.push_back("duration_s=" + std::to_string(c.duration_s));
    ExpectFirst(DiagnoseScenario("pool_wall", set), c, c.effect + " seed 1");
  }
}

TEST(DiagnoseMission, RanksTheOffsetsFirstOnAnotherSeed) {
  for (int i = 0; i < 2; ++i) {
    const Case& c = MissionCases()[i];
    std::vector<std::string> set = c.set;
    set.push_back("duration_s=16");
    set.push_back("seed=2");
    ExpectFirst(DiagnoseScenario("pool_wall", set), c, c.effect + " seed 2");
  }
}

TEST(DiagnoseMission, CleanLogsHaveNoSignificantGap) {
  for (int seed : {1, 2}) {
    const Diagnosed d =
        DiagnoseScenario("pool_wall", {"duration_s=16", "seed=" + std::to_string(seed)});
    ASSERT_TRUE(d.ok) << d.error;
    EXPECT_FALSE(d.result.significant_gap) << "seed " << seed;
    EXPECT_EQ(d.result.before.significant_cells, 0) << "seed " << seed;
    for (const EffectFit& f : d.result.ranking) {
      EXPECT_FALSE(f.significant)
          << "seed " << seed << ": " << f.effect << " " << f.value;
      // The FT zero's own error (σ/√50, a constant) is profiled out: the
      // drift no longer fits it (penalised gain 10–29 before, −5.8 on a
      // 20 s log after; a gain below 0 is the BIC's "not worth a parameter").
      if (f.effect == "ft_bias_drift")
        EXPECT_LT(f.penalised_gain, 0.0) << "seed " << seed;
    }
  }
}

TEST(DiagnoseMission, ClosureCountsOnlyTheChannelsTheCandidateMoves) {
  // pool_wall, rod 6 % softer (the self-test's draw 3, seed 3001, 20 s; the
  // verb's grid). The stiffness moves the free moment and the contact
  // points; θ and the IMU channels are replayed without it. The IMU gyro's
  // own gap on this log (37 z² units against a moment gap of 91, at the
  // true value) diluted the stiffness's closure below the rule's 25 %, and
  // the log read clean although its gain beats the BIC penalty. The verb on
  // the self-test's log of this draw: 0.920 (−2.1 %; tolerance 5 %, as the
  // stiffness above), penalised gain 6.5, closure 29.9 % over the moment and
  // contact channels, 21.2 % over all five: the two sides of the rule's
  // 25 % are what is asserted.
  const std::vector<std::string> set = {"duration_s=20", "seed=3001",
                                        "effects.stiffness_scale.enabled=true",
                                        "effects.stiffness_scale.value=0.94"};
  const Diagnosed d = DiagnoseScenario("pool_wall", set, nullptr, true);
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& top = d.result.ranking.front();
  EXPECT_EQ(top.effect, "stiffness_scale");
  EXPECT_TRUE(top.significant);
  EXPECT_TRUE(d.result.significant_gap);
  EXPECT_NEAR(top.value, 0.94, 0.05 * 0.94);
  ASSERT_EQ(top.channel_counted.size(), static_cast<size_t>(kNumChannels));
  EXPECT_TRUE(top.channel_counted[kMoment]);
  for (int c : {kMotor, kImuGyro, kImuAccel}) EXPECT_FALSE(top.channel_counted[c]) << c;
  EXPECT_GE(top.closure, 0.25);
  EXPECT_LT(top.closure_all, 0.25);
  // The same log with the closure over every channel: clean, as before.
  const Diagnosed all = DiagnoseScenario(
      "pool_wall", set, nullptr, true,
      [](DiagnoseOptions* o) { o->closure_over_moved_channels = false; });
  ASSERT_TRUE(all.ok) << all.error;
  ASSERT_FALSE(all.result.ranking.empty());
  EXPECT_FALSE(all.result.significant_gap);
  // The same fit (the closure's channels change no gain, no value): only the
  // sum differs, so the closures agree to rounding.
  EXPECT_NEAR(all.result.ranking.front().closure, top.closure_all, 1e-9);
  // The same seed without the effect stays clean under the new closure.
  const Diagnosed clean =
      DiagnoseScenario("pool_wall", {"duration_s=20", "seed=3001"}, nullptr, true);
  ASSERT_TRUE(clean.ok) << clean.error;
  EXPECT_FALSE(clean.result.significant_gap);
  for (const EffectFit& f : clean.result.ranking) EXPECT_FALSE(f.significant) << f.effect;
}

TEST(DiagnoseMission, NamesABacklashBelowTheConfiguredNoise) {
  // pool_wall with a 10 mrad dead band: the moment's mean z² stays below 1
  // under the configured σ (0.92), which holds the free-rod model's allowance;
  // against the log's own noise floor the backlash closes most of the gap
  // (63 % on a 20 s log; bound 25 %, the significance rule). Its value within
  // 10 % (measured 0.2 %).
  const Diagnosed d = DiagnoseScenario(
      "pool_wall", {"duration_s=20", "effects.motor_backlash.enabled=true",
                    "effects.motor_backlash.value=0.01"});
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& top = d.result.ranking.front();
  EXPECT_EQ(top.effect, "motor_backlash");
  EXPECT_TRUE(top.significant);
  EXPECT_NEAR(top.value, 0.01, 0.001);
  EXPECT_LT(d.result.noise_scale[kMoment], 1.0);
}

TEST(DiagnoseBench, NamesTheStiffnessOfAStifferRod) {
  // Bench air chirp, rod 15 % stiffer than configured: the free rod's
  // resonance moves by 7 %; the stiffness comes out at 1.145 (tolerance 2 %).
  const Diagnosed d = DiagnoseScenario(
      "bench_air_chirp", {"duration_s=16", "effects.stiffness_scale.enabled=true",
                          "effects.stiffness_scale.value=1.15"});
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  EXPECT_EQ(d.result.ranking.front().effect, "stiffness_scale");
  EXPECT_NEAR(d.result.ranking.front().value, 1.15, 0.02 * 1.15);
  // The tip mass and the length move the resonance too, but also the
  // moment's gain below it (Γ ≈ −m L² θ̈ there, whatever the stiffness): both
  // are candidates and both lose.
  for (const char* other : {"tip_mass", "rod_length"}) {
    const auto it =
        std::find_if(d.result.ranking.begin(), d.result.ranking.end(),
                     [other](const EffectFit& f) { return f.effect == other; });
    ASSERT_NE(it, d.result.ranking.end()) << other;
    EXPECT_LT(it->penalised_gain, d.result.ranking.front().penalised_gain) << other;
  }
}

TEST(DiagnoseBench, NamesAHeavierTipAndNotTheStiffness) {
  // Bench air chirp whose tip sphere weighs 1.5 g, configured 1.17 g: the
  // resonance moves down by 8 % as with a softer rod, the gain below it up
  // by 19 %. Tolerance 10 % (the goal of issue 15). The verb's grid (13 + 7
  // points, 5 folds): on the suite's coarser grid the length, which moves
  // both too, gains more (0.52 m).
  const Diagnosed d = DiagnoseScenario(
      "bench_air_chirp", {"duration_s=20", "config.tip.mass_kg=0.0015"},
      [](config::SystemConfig* model) { model->tip.mass_kg = 0.00117; }, true);
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  EXPECT_EQ(d.result.ranking.front().effect, "tip_mass");
  EXPECT_NEAR(d.result.ranking.front().value, 0.0015, 0.1 * 0.0015);
  EXPECT_TRUE(d.result.significant_gap);
}

TEST(DiagnoseMission, NamesTheTipSphereAndMarksTheDragAsConfounded) {
  // pool_wall with an 8 mm tip sphere, diagnosed from a model without one:
  // the sphere moves the contact point and the lever arm of the contact
  // force. Measured 0.00802 m on seed 1 (tolerance 5 %); drag and added mass
  // absorb part of the same residual alone and lose it on top of the sphere.
  const Diagnosed d = DiagnoseScenario(
      "pool_wall",
      {"duration_s=16", "effects.tip_sphere_radius.enabled=true",
       "effects.tip_sphere_radius.value=0.008"},
      [](config::SystemConfig* m) { m->model.tip_sphere_radius.enabled = false; });
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& top = d.result.ranking.front();
  EXPECT_EQ(top.effect, "tip_sphere_radius");
  EXPECT_TRUE(top.significant);
  EXPECT_NEAR(top.value, 0.008, 0.05 * 0.008);
  ASSERT_FALSE(d.result.selected.empty());
  EXPECT_EQ(d.result.selected.front().effect, "tip_sphere_radius");
  // Forward selection stops at the sphere: nothing else is significant on
  // top of it.
  EXPECT_EQ(d.result.selected.size(), 1u);
  for (const EffectFit& f : d.result.ranking)
    if (f.effect == "quadratic_drag" && f.significant)
      EXPECT_EQ(f.confounded_with, std::vector<std::string>{"tip_sphere_radius"});
}

TEST(DiagnoseMission, NamesTheDragWithheldFromAMissionLog) {
  // pool_wall with the rod's drag at C_D 1.222 (the self-test's draw 4, seed
  // 4001), diagnosed from the default model (C_D 1.2) with the drag switched
  // off. The drag bends the swept rod: the free moment (mean z² 5.9) and the
  // contact points, placed by a rod without drag (mean z² 1.1e4), both show
  // it. Before each channel's held-out cost was floored at its noise, the
  // tip sphere (17.7 mm) ranked first by a contact cost interpolated below
  // zero, and the forward selection left 20 cells significant. Measured on
  // the verb's grid: C_D 1.299 (+6.3 %: the candidate scales the tip's drag
  // with the rod's, the draw only the rod's); tolerance 10 %, the goal.
  const Diagnosed d = DiagnoseScenario(
      "pool_wall",
      {"duration_s=20", "seed=4001", "effects.quadratic_drag.enabled=true",
       "config.rod.drag_coefficient=1.2222222"},
      [](config::SystemConfig* m) {
        m->model.quadratic_drag.enabled = false;
        m->rod.drag_coefficient = 1.2;  // The configured value.
      },
      /*verb_grid=*/true);
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& top = d.result.ranking.front();
  EXPECT_EQ(top.effect, "quadratic_drag");
  EXPECT_TRUE(top.significant);
  EXPECT_NEAR(top.value, 1.2222, 0.1 * 1.2222);
  ASSERT_FALSE(d.result.selected.empty());
  EXPECT_EQ(d.result.selected.front().effect, "quadratic_drag");
}

TEST(DiagnoseMission, CleanCorrugatedWallIsClean) {
  // The corrugated wall bends by centimetres between taps 0.2–0.3 m apart:
  // the contact residual is scored only where the taps' own tangents show
  // the wall straight between them (a line fit there: mean z² 474 before).
  for (int seed : {1, 2}) {
    const Diagnosed d =
        DiagnoseScenario("corrugated", {"duration_s=16", "seed=" + std::to_string(seed)});
    ASSERT_TRUE(d.ok) << d.error;
    EXPECT_FALSE(d.result.significant_gap) << "seed " << seed;
    EXPECT_EQ(d.result.before.significant_cells, 0) << "seed " << seed;
  }
}

TEST(DiagnoseBench, CleanAirChirpIsClean) {
  // The release test (a finger holds the tip 1–2 s) leaves the rod ringing
  // in air; its state after the hold is fitted on the settle window, and the
  // frames where the hold's moment was already rising out of the noise
  // belong to the hold (before: 12–13 significant cells, mean z² 1.2–2.9).
  for (int seed : {1, 2}) {
    const Diagnosed d = DiagnoseScenario(
        "bench_air_chirp", {"duration_s=16", "seed=" + std::to_string(seed)});
    ASSERT_TRUE(d.ok) << d.error;
    EXPECT_FALSE(d.result.significant_gap) << "seed " << seed;
    EXPECT_TRUE(d.result.selected.empty()) << "seed " << seed;
  }
}

// APRBS on the bench (levels held 0.05–0.6 s, commands at 200 Hz): the log
// stamps a level change at the first command that carries it, up to a
// command period (5 ms) after the servo took it, and a servo step of up to
// 0.6 rad moves the encoder by tens of σ in 5 ms. Each change's instant is
// fitted to the encoder within that period (ReplayOptions::fit_step_instants).
TEST(ReplayMotor, FitsTheInstantOfEachHeldCommandToTheEncoder) {
  testing::ScenarioRun run =
      testing::RunScenario("bench_motor_aprbs", {"duration_s=20", "seed=1"});
  ASSERT_TRUE(run.ok) << run.error;
  LogData data;
  std::string error;
  ASSERT_TRUE(LoadLogData(run.dir, io::BagTopics(), run.system, &data, &error)) << error;
  config::SystemConfig model = run.system;
  model.medium = run.scenario.medium;
  ReplayOptions o = ReplayOptions::FromConfig(model);
  auto mean_z2 = [](const std::vector<ResidualRow>& rows) {
    double s = 0.0;
    for (const ResidualRow& r : rows) s += r.z * r.z;
    return rows.empty() ? 0.0 : s / rows.size();
  };
  const ReplayResult fitted = Replay(data, model, ModelValues(model), o);
  o.fit_step_instants = false;
  const ReplayResult stamped = Replay(data, model, ModelValues(model), o);
  // ≈ 60 level changes in 20 s (mean hold 0.33 s); every one has encoder
  // frames after it, but a change in the log's last command period may not.
  int changes = 0;
  for (size_t k = 1; k < data.commands.size(); ++k)
    if (data.commands[k].ticks1 != data.commands[k - 1].ticks1) ++changes;
  EXPECT_GE(changes, 40);
  EXPECT_GE(fitted.command_steps_fitted, changes - 1);
  EXPECT_LE(fitted.command_steps_fitted, changes);
  EXPECT_EQ(stamped.command_steps_fitted, 0);
  // The encoder channel against the servo model: 1 535 rows whose σ is the
  // tick's quantisation and the servo model's allowance; under the model
  // mean z² ≈ 1 (measured 0.86 fitted). Applied at their stamps the changes
  // are 0–5 ms late: 25.4. Bounds 1.5 and 10, far from both.
  const double z2_fitted = mean_z2(fitted.channels[kMotor]);
  const double z2_stamped = mean_z2(stamped.channels[kMotor]);
  EXPECT_LT(z2_fitted, 1.5);
  EXPECT_GT(z2_stamped, 10.0);
  // The free rod is driven by the same servo trace: its moment closes too.
  EXPECT_LT(mean_z2(fitted.channels[kMoment]), mean_z2(stamped.channels[kMoment]));
}

TEST(DiagnoseBench, CleanAprbsLogIsClean) {
  // Before the instants were fitted the clean APRBS log read as a time
  // offset of −1.8 ms (the mean lateness of the stamps), 55 cells.
  for (int seed : {1, 2}) {
    const Diagnosed d = DiagnoseScenario(
        "bench_motor_aprbs", {"duration_s=20", "seed=" + std::to_string(seed)});
    ASSERT_TRUE(d.ok) << d.error;
    EXPECT_FALSE(d.result.significant_gap) << "seed " << seed;
    EXPECT_TRUE(d.result.selected.empty()) << "seed " << seed;
  }
}

TEST(DiagnoseBench, NamesTheBacklashOfAnAprbsLog) {
  // A 12 mrad dead band on the APRBS bench log: the encoder reads the servo
  // before the play, so the fitted instants do not see it; the free rod's
  // moment does, at every reversal (the base stops while the servo crosses
  // the band, then is jerked on). Named first and within 10 % (the issue's
  // goal); before, every APRBS backlash log was named time_offset.
  const Diagnosed d =
      DiagnoseScenario("bench_motor_aprbs",
                       {"duration_s=20", "seed=1", "effects.motor_backlash.enabled=true",
                        "effects.motor_backlash.value=0.012"});
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& top = d.result.ranking.front();
  EXPECT_EQ(top.effect, "motor_backlash");
  EXPECT_TRUE(top.significant);
  EXPECT_NEAR(top.value, 0.012, 0.1 * 0.012);
}

// The rod's second bending mode (higher_modes; 48 Hz in air, the modal
// model's frequency equation) on the bench air chirp: the release test rings
// it, and a 200 Hz stream (Nyquist 100 Hz) samples it. The replay's free rod
// through the modal model closes the gap; the single-mode model's best
// substitute, a stiffness of 0.997, closes a third of it (20 s, seeds 1–5:
// higher_modes penalised gain 760–773, closure 0.82–0.86; the stiffness's
// gain 294–324, closure 0.32–0.37).
TEST(DiagnoseBench, NamesTheSecondModeOnA200HzAirChirp) {
  const Diagnosed d = DiagnoseScenario(
      "bench_air_chirp", {"duration_s=16", "seed=1", "config.sensors.ft.rate_hz=200",
                          "effects.higher_modes.enabled=true"});
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& top = d.result.ranking.front();
  EXPECT_EQ(top.effect, "higher_modes");
  EXPECT_EQ(top.value, 1.0);
  EXPECT_TRUE(top.significant);
  EXPECT_GE(top.closure, 0.5);  // measured 0.8 and above (the rule: 0.25)
  EXPECT_TRUE(d.result.not_observable.empty());
  ASSERT_FALSE(d.result.selected.empty());
  EXPECT_EQ(d.result.selected.front().effect, "higher_modes");
}

TEST(DiagnoseBench, Clean200HzAirChirpIsClean) {
  // The same log without the effect: the modal rod is scored and loses (its
  // penalised gain is negative: it only moves the first mode by 0.15 % and
  // adds a ringing the log does not have).
  for (int seed : {1, 2}) {
    const Diagnosed d = DiagnoseScenario("bench_air_chirp",
                                         {"duration_s=16", "seed=" + std::to_string(seed),
                                          "config.sensors.ft.rate_hz=200"});
    ASSERT_TRUE(d.ok) << d.error;
    EXPECT_FALSE(d.result.significant_gap) << "seed " << seed;
    EXPECT_TRUE(d.result.selected.empty()) << "seed " << seed;
    const auto it =
        std::find_if(d.result.ranking.begin(), d.result.ranking.end(),
                     [](const EffectFit& f) { return f.effect == "higher_modes"; });
    ASSERT_NE(it, d.result.ranking.end()) << "seed " << seed;
    EXPECT_LT(it->penalised_gain, 0.0) << "seed " << seed;
    EXPECT_FALSE(it->significant) << "seed " << seed;
  }
}

TEST(DiagnoseBench, HigherModesAreNotObservableAt77Hz) {
  // The default haptic stream (77 Hz, Nyquist 38.4–38.8 Hz by seed) lies
  // below the second mode (48.0 Hz in air): the candidate is not fitted and
  // the result says why; every other candidate comes out as in a diagnosis
  // that was never offered it (the same gains to the last bit: the gate
  // costs no replay).
  const std::vector<std::string> log = {"duration_s=16", "seed=1",
                                        "effects.higher_modes.enabled=true"};
  const Diagnosed d = DiagnoseScenario("bench_air_chirp", log);
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_EQ(d.result.not_observable.size(), 1u);
  EXPECT_EQ(d.result.not_observable[0].effect, "higher_modes");
  EXPECT_NE(d.result.not_observable[0].reason.find(
                "not observable: second mode at 48.0 Hz above the stream's Nyquist 38."),
            std::string::npos)
      << d.result.not_observable[0].reason;
  for (const EffectFit& f : d.result.ranking) EXPECT_NE(f.effect, "higher_modes");
  const Diagnosed without =
      DiagnoseScenario("bench_air_chirp", log, nullptr, false, [](DiagnoseOptions* o) {
        for (const EffectCandidate& c : Catalogue())
          if (c.effect != "higher_modes") o->effects.push_back(c.effect);
      });
  ASSERT_TRUE(without.ok) << without.error;
  EXPECT_TRUE(without.result.not_observable.empty());
  ASSERT_EQ(d.result.ranking.size(), without.result.ranking.size());
  for (size_t i = 0; i < d.result.ranking.size(); ++i) {
    EXPECT_EQ(d.result.ranking[i].effect, without.result.ranking[i].effect) << i;
    EXPECT_EQ(d.result.ranking[i].penalised_gain,
              without.result.ranking[i].penalised_gain)
        << i;
  }
  EXPECT_EQ(d.result.replays, without.result.replays);
  EXPECT_TRUE(d.result.significant_gap);
}

// Coulomb friction at the tip (contact_friction, μ 0.3) on pool_wall: the
// tip slips along the wall on every contact frame (the ROV passes along it
// at the taps) and the force in A leans by atan μ from the wall's normal,
// against its slip. The contact-force channel (replay.h) sees the lean at
// about 10 σ per frame (|F| 0.17 N against σ_Fx, σ_Fy 5 mN). The verb on
// 20 s logs, μ 0.3: 0.3046 ± 0.0017 (pool_wall seed 1), 0.3057 ± 0.0026
// (corner seed 1), penalised gain 1 575–2 233, closure 1.00. Tolerance 5 %:
// 3 times the largest error of the μ 0.1–0.6 sweep on seeds 1–2 of both
// scenarios (docs/diagnosis.md), on a shorter log and the coarser grid.
TEST(DiagnoseMission, NamesTheContactFrictionAndItsCoefficient) {
  const Diagnosed d = DiagnoseScenario(
      "pool_wall", {"duration_s=16", "seed=1", "effects.contact_friction.enabled=true",
                    "effects.contact_friction.value=0.3"});
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& top = d.result.ranking.front();
  EXPECT_EQ(top.effect, "contact_friction");
  EXPECT_TRUE(top.significant);
  EXPECT_NEAR(top.value, 0.3, 0.05 * 0.3);
  EXPECT_GE(top.closure, 0.5);  // measured 1.00 (the rule: 0.25)
  ASSERT_EQ(top.channel_counted.size(), static_cast<size_t>(kNumChannels));
  EXPECT_TRUE(top.channel_counted[kContactForce]);
  ASSERT_FALSE(d.result.selected.empty());
  EXPECT_EQ(d.result.selected.front().effect, "contact_friction");
}

// The same scenarios without friction: the force lies along the fused
// normal (the channel's mean z² 1.19–1.27 on 20 s logs of pool_wall and
// corner, seed 1), μ fits 0 and loses its BIC penalty; the candidate is
// neither significant nor selected. Bounds: rows from 50 (measured 78–115
// on 20 s), mean z² below 1.6 (a lean of atan 0.1 gives 10 and more).
TEST(DiagnoseMission, CleanLogsDoNotSelectTheFriction) {
  for (const std::string scenario : {"pool_wall", "corner"}) {
    const Diagnosed d = DiagnoseScenario(scenario, {"duration_s=16", "seed=1"});
    ASSERT_TRUE(d.ok) << scenario << ": " << d.error;
    const auto it =
        std::find_if(d.result.ranking.begin(), d.result.ranking.end(),
                     [](const EffectFit& f) { return f.effect == "contact_friction"; });
    ASSERT_NE(it, d.result.ranking.end()) << scenario;
    EXPECT_FALSE(it->significant) << scenario;
    EXPECT_LT(it->penalised_gain, 0.0) << scenario;
    EXPECT_LT(it->value, 0.03) << scenario;
    for (const EffectFit& f : d.result.selected)
      EXPECT_NE(f.effect, "contact_friction") << scenario;
    ASSERT_GT(d.result.before.channels.size(), static_cast<size_t>(kContactForce));
    const ChannelStats& cf = d.result.before.channels[kContactForce];
    EXPECT_GE(cf.rows, 50) << scenario;
    EXPECT_LT(cf.mean_z2, 1.6) << scenario;
    EXPECT_GT(cf.mean_z2, 0.5) << scenario;
  }
}

// calib_yaw turns from the start: the decoder's zero frames (its first 50,
// 0.65 s) hold the free rod bent by its own drag and inertia (Γ up to
// 11 mN·m, mean 3 mN·m), so every later F_y reads 6 mN low and the contact
// force leaned from the wall's normal by +0.025 rad on average (mean z²
// 2.44 at 20 s; 5 significant cells). The channel adds the model's free-rod
// force over those frames back (replay.cc, FreeRodBaseForce): seed 1 reads
// clean. The verb on the same 16 s log: 226 rows, mean z² 1.22 and no
// significant cell (without the zero's force: 2.70, 5 cells). Bounds as the
// clean pool_wall/corner test's (0.5–1.6: the zero's lean alone gives 2.4
// at 20 s, a friction of 0.1 gives 10 and more), rows from 150. Seed 2's
// contact taken a frame early: CleanTurningLogSeed2IsClean below.
TEST(DiagnoseMission, CleanTurningLogHasNoContactForceGap) {
  const Diagnosed d = DiagnoseScenario("calib_yaw", {"duration_s=16", "seed=1"});
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_GT(d.result.before.channels.size(), static_cast<size_t>(kContactForce));
  const ChannelStats& cf = d.result.before.channels[kContactForce];
  EXPECT_GE(cf.rows, 150);
  EXPECT_LT(cf.mean_z2, 1.6);
  EXPECT_GT(cf.mean_z2, 0.5);
  for (const GapCell& c : d.result.before.cells)
    EXPECT_FALSE(c.channel == kContactForce && c.significant)
        << "contact_force cell, regime " << c.regime << ", z " << c.z;
  EXPECT_FALSE(d.result.significant_gap);
  for (const EffectFit& f : d.result.selected) ADD_FAILURE() << "selected " << f.effect;
}

// Clean calib_yaw seed 2 (16 s) read 15 significant cells, two causes in the
// replay (replay.cc):
//  - the decoder's zero window: the decoder emits its first 50 frames with
//    their mean taken off, the replay took off the model's running mean over
//    the frames so far; the ROV turns from the start (the free rod's Γ 0 →
//    11 mN·m → −0.2 mN·m over those frames), so the running mean was up to
//    4.7 mN·m (4 σ) off the window's: the window's moment rows had mean z²
//    5.39 (11 moment cells at 0–1.2 and 2.4–4.8 Hz; channel mean z² 1.26).
//    With the window's mean: 0.85 on those rows, 0.96 on the channel;
//  - the contact at 4.62 s that the localiser starts a frame early, where
//    the truth is still free and the free rod is bent by its own loads: its
//    moment is the free rod's within 0.5 σ, and its force (across the chord)
//    was scored against the wall's normal at z −11.7 (4 contact-force cells,
//    mean z² 2.00 over 120 rows); a contact's first frame that the free rod
//    explains within 3 σ is not scored now (119 rows, 0.88).
// Bounds: the window's rows below 2 (5.4 before, ≈ 1 under the model: 51
// rows, χ²₅₁/51 exceeds 1.6 with p < 10⁻³); the channels' as the seed-1
// test's above.
TEST(DiagnoseMission, CleanTurningLogSeed2IsClean) {
  const Diagnosed d = DiagnoseScenario("calib_yaw", {"duration_s=16", "seed=2"});
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_GT(d.result.before.channels.size(), static_cast<size_t>(kContactForce));
  double z2 = 0.0;
  int rows = 0;
  for (const ResidualRow& r : d.result.baseline.channels[kMoment])
    if (r.t_s < 0.64) {
      z2 += r.z * r.z;
      ++rows;
    }
  ASSERT_GE(rows, 40);
  EXPECT_LT(z2 / rows, 2.0) << rows << " moment rows in the zero window";
  EXPECT_LT(d.result.before.channels[kMoment].mean_z2, 1.1);
  const ChannelStats& cf = d.result.before.channels[kContactForce];
  EXPECT_GE(cf.rows, 100);
  EXPECT_LT(cf.mean_z2, 1.6);
  EXPECT_GT(cf.mean_z2, 0.5);
  for (const GapCell& c : d.result.before.cells)
    EXPECT_FALSE(c.significant) << ChannelName(c.channel) << " cell, regime " << c.regime
                                << ", band " << c.band << ", z " << c.z;
  EXPECT_FALSE(d.result.significant_gap);
  for (const EffectFit& f : d.result.selected) ADD_FAILURE() << "selected " << f.effect;
}

TEST(DiagnoseOptions, RejectsAnUnknownEffect) {
  DiagnoseOptions o;
  o.effects = {"time_offset", "warp_drive"};
  std::string error;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("warp_drive"), std::string::npos) << error;
  o.effects = {"time_offset"};
  EXPECT_TRUE(o.IsValid(&error)) << error;
}

TEST(DiagnoseOptions, RejectsAnEvaluatedValueOfTheWrongShape) {
  DiagnoseOptions o;
  std::string error;
  o.evaluate = {{"time_offset", {0.02}}};
  EXPECT_TRUE(o.IsValid(&error)) << error;
  o.evaluate = {{"mocap_lever_arm", {0.05}}};  // a vector: x, y, z
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("3 value"), std::string::npos) << error;
  o.evaluate = {{"warp_drive", {1.0}}};
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("warp_drive"), std::string::npos) << error;
  o.evaluate = {{"stiffness_scale", {std::nan("")}}};
  EXPECT_FALSE(o.IsValid(&error));
  o.evaluate = {{"large_deflection", {0.7}}};  // a switch: 0 or 1
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("switch"), std::string::npos) << error;
  o.evaluate = {{"large_deflection", {1.0}}};
  EXPECT_TRUE(o.IsValid(&error)) << error;
  o.evaluate.clear();
  o.evaluate_only = true;
  EXPECT_FALSE(o.IsValid(&error));
}

TEST(DiagnoseMission, EvaluatesACandidateAtAGivenValueWithoutFitting) {
  // pool_wall (16 s) with the haptic stream 20 ms late, the time offset
  // scored at the injected value and at the model's own (0): at the model's
  // value the replay is the model's, so the gain is 0 to rounding; at the
  // truth it is what the fit finds, to within the fit's estimation error
  // (the offset is fitted within 1 % here, first test above, and the gain
  // is flat at its optimum to second order; bound 2 % of a gain in the
  // thousands, far above the 1-parameter penalty of ≈ 7).
  auto evaluate = [](bool only) {
    return [only](DiagnoseOptions* o) {
      o->evaluate = {{"time_offset", {0.02}}, {"time_offset", {0.0}}};
      o->evaluate_only = only;
    };
  };
  const std::vector<std::string> set = {"duration_s=16",
                                        "effects.time_offset.enabled=true"};
  const Diagnosed d = DiagnoseScenario("pool_wall", set, nullptr, false, evaluate(false));
  ASSERT_TRUE(d.ok) << d.error;
  ASSERT_EQ(d.result.evaluated.size(), 2u);
  const EffectFit& truth = d.result.evaluated[0];
  const EffectFit& model = d.result.evaluated[1];
  EXPECT_EQ(truth.effect, "time_offset");
  EXPECT_DOUBLE_EQ(truth.value, 0.02);
  EXPECT_TRUE(truth.significant);
  EXPECT_DOUBLE_EQ(truth.penalty, d.result.penalty_per_parameter);
  EXPECT_GT(truth.heldout_gain, truth.penalty);
  EXPECT_GE(truth.closure, 0.25);
  EXPECT_NEAR(model.heldout_gain, 0.0, 1e-6);
  EXPECT_NEAR(model.closure, 0.0, 1e-9);
  EXPECT_FALSE(model.significant);
  ASSERT_FALSE(d.result.ranking.empty());
  const EffectFit& fitted = d.result.ranking.front();
  ASSERT_EQ(fitted.effect, "time_offset");
  EXPECT_NEAR(truth.heldout_gain, fitted.heldout_gain, 0.02 * fitted.heldout_gain);
  // Only the evaluation: no ranking, the same scores, one replay besides
  // the model's.
  const Diagnosed e = DiagnoseScenario("pool_wall", set, nullptr, false, evaluate(true));
  ASSERT_TRUE(e.ok) << e.error;
  EXPECT_TRUE(e.result.ranking.empty());
  EXPECT_TRUE(e.result.selected.empty());
  ASSERT_EQ(e.result.evaluated.size(), 2u);
  EXPECT_DOUBLE_EQ(e.result.evaluated[0].heldout_gain, truth.heldout_gain);
  EXPECT_EQ(e.result.replays, 3);
}

TEST(DiagnoseLog, ResolvesNominalAndDefaultModels) {
  config::SystemConfig c;
  config::SystemConfig m;
  std::string error;
  ASSERT_TRUE(pipeline::ResolveModel(c, "nominal", &m, &error)) << error;
  EXPECT_FALSE(m.model.quadratic_drag.enabled);
  EXPECT_FALSE(m.model.tip_sphere_radius.enabled);
  ASSERT_TRUE(pipeline::ResolveModel(c, "default", &m, &error)) << error;
  EXPECT_EQ(m.model.quadratic_drag.enabled, c.model.quadratic_drag.enabled);
  EXPECT_FALSE(pipeline::ResolveModel(c, "/no/such/model.yaml", &m, &error));
  EXPECT_NE(error.find("--model"), std::string::npos) << error;
}

// ---------------------------------------------------------------------------
// What each candidate acts on (EffectCandidate::acts) and the rows it is
// scored on: its replay's in the channels it declares, the reference's in
// every other (ComposeRows).

TEST(DiagnoseCatalogue, EveryCandidateDeclaresTheChannelsItActsOn) {
  std::string error;
  EXPECT_TRUE(CheckDeclarations(Catalogue(), &error)) << error;
  for (const EffectCandidate& c : Catalogue()) {
    EXPECT_FALSE(c.acts.empty()) << c.effect;
    EXPECT_NE(OwnRows(c) | PredictedRows(c), 0u) << c.effect;
    for (const ChannelAct& a : c.acts) EXPECT_FALSE(a.reason.empty()) << c.effect;
  }
  auto acts = [](const std::string& effect) {
    for (const EffectCandidate& c : Catalogue())
      if (c.effect == effect) return OwnRows(c);
    ADD_FAILURE() << effect;
    return 0u;
  };
  const uint32_t force = 1u << kContactForce;
  // The force's angle from the wall's normal: the FT drift corrects Fy, the
  // encoder offset turns A; a stiffness or a rod length moves the points
  // alike, not the angle.
  EXPECT_TRUE(acts("ft_bias_drift") & force);
  EXPECT_TRUE(acts("encoder_offset") & force);
  EXPECT_FALSE(acts("stiffness_scale") & force);
  EXPECT_FALSE(acts("rod_length") & force);
  EXPECT_TRUE(acts("stiffness_scale") & (1u << kContactNormal));
  // The friction: the channel's predicted side alone.
  for (const EffectCandidate& c : Catalogue())
    if (c.effect == "contact_friction") {
      EXPECT_EQ(OwnRows(c), 0u);
      EXPECT_EQ(PredictedRows(c), force);
    }
  // A candidate without a declaration (or with a malformed one) is an error
  // naming it, not a candidate pinned to the reference everywhere.
  std::vector<EffectCandidate> bad = Catalogue();
  bad.push_back({"new_effect", "x", "1", 1.0});
  EXPECT_FALSE(CheckDeclarations(bad, &error));
  EXPECT_NE(error.find("new_effect"), std::string::npos) << error;
  bad.back().acts = {{kMoment, kPredictedSide, "r"}, {kMoment, kMeasuredSide, "r"}};
  EXPECT_FALSE(CheckDeclarations(bad, &error));
  EXPECT_NE(error.find("twice"), std::string::npos) << error;
  bad.back().acts = {{kMoment, 0, "r"}};
  EXPECT_FALSE(CheckDeclarations(bad, &error));
  bad.back().acts = {{kNumChannels, kMeasuredSide, "r"}};
  EXPECT_FALSE(CheckDeclarations(bad, &error));
  bad.back().acts = {{kMoment, kPredictedSide, ""}};
  EXPECT_FALSE(CheckDeclarations(bad, &error));
  bad.back().acts = {{kMoment, kPredictedSide, "r"}};
  EXPECT_TRUE(CheckDeclarations(bad, &error)) << error;
  // Motion needs, one per component; fit channels among the declared ones.
  bad.back().needs = {kNeedsTilt, kNeedsTilt};
  EXPECT_FALSE(CheckDeclarations(bad, &error));
  EXPECT_NE(error.find("motion needs"), std::string::npos) << error;
  bad.back().needs = {8};
  EXPECT_FALSE(CheckDeclarations(bad, &error));
  bad.back().needs = {kNeedsHeading};
  bad.back().fit_channels = 1u << kImuAccel;
  EXPECT_FALSE(CheckDeclarations(bad, &error));
  EXPECT_NE(error.find("does not declare"), std::string::npos) << error;
  bad.back().fit_channels = 1u << kMoment;
  EXPECT_TRUE(CheckDeclarations(bad, &error)) << error;
  // The lever arm: x and y need the heading or a tilt, z a tilt; fitted on
  // the accelerometer's channel. No other candidate needs a motion.
  for (const EffectCandidate& c : Catalogue()) {
    if (c.effect != "mocap_lever_arm") {
      EXPECT_TRUE(c.needs.empty()) << c.effect;
      EXPECT_EQ(c.fit_channels, 0u) << c.effect;
      continue;
    }
    ASSERT_EQ(c.needs.size(), 3u);
    EXPECT_EQ(c.needs[0], kNeedsHeading | kNeedsTilt);
    EXPECT_EQ(c.needs[1], kNeedsHeading | kNeedsTilt);
    EXPECT_EQ(c.needs[2], kNeedsTilt);
    EXPECT_EQ(c.fit_channels, 1u << kImuAccel);
  }
}

struct LoadedScenario {
  LogData data;
  config::SystemConfig model;
  DiagnoseOptions options;
  bool ok = false;
  std::string error;
};

// As DiagnoseScenario: the test's grid, the scenario's own config.
LoadedScenario LoadScenario(const std::string& scenario,
                            const std::vector<std::string>& overrides) {
  LoadedScenario l;
  const testing::ScenarioRun& run = testing::Simulated(scenario, overrides);
  if (!run.ok) {
    l.error = run.error;
    return l;
  }
  if (!LoadLogData(run.dir, io::BagTopics(), run.system, &l.data, &l.error)) return l;
  l.options.folds = 4;
  l.options.coarse_points = 9;
  l.options.fine_points = 5;
  const ReplayOptions from_config = ReplayOptions::FromConfig(run.system);
  l.options.replay.moment_model_std_N_m = from_config.moment_model_std_N_m;
  l.options.replay.moment_model_rel_std = from_config.moment_model_rel_std;
  l.model = run.system;
  l.model.medium = run.scenario.medium;
  l.ok = true;
  return l;
}

bool SameRows(const std::vector<ResidualRow>& a, const std::vector<ResidualRow>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (a[i].t_s != b[i].t_s || a[i].z != b[i].z || a[i].regimes != b[i].regimes)
      return false;
  return true;
}

// calib_yaw seed 1 (20 s, clean): the turning ROV whose contact-force channel
// the rod length closed through the moved contact points (docs/diagnosis.md).
// Every candidate's replay away from the model's value, composed with the
// model's replay: the channels it does not declare are the model's rows to
// the bit, those it declares its own; the friction's are the model's
// measured side at its μ. And the composition is not idle: the rod length's
// own replay moves the contact-force rows (which frames are scored, the
// line they are measured against).
TEST(DiagnoseRows, UndeclaredChannelsKeepTheReferenceRows) {
  const LoadedScenario l = LoadScenario("calib_yaw", {"duration_s=20", "seed=1"});
  ASSERT_TRUE(l.ok) << l.error;
  const EffectValues v0 = ModelValues(l.model);
  const ReplayResult base = Replay(l.data, l.model, v0, l.options.replay);
  ASSERT_FALSE(base.channels[kContactForce].empty());
  bool rod_length_moves_the_force = false;
  for (const EffectCandidate& c : Catalogue()) {
    EffectValues w = v0;
    double* p[3] = {nullptr, nullptr, nullptr};
    if (c.effect == "encoder_offset") p[0] = &w.encoder_offset_ticks;
    if (c.effect == "time_offset") p[0] = &w.time_offset_s;
    if (c.effect == "stiffness_scale") p[0] = &w.stiffness_scale;
    if (c.effect == "ft_bias_drift") p[0] = &w.ft_bias_drift_N_m_s;
    if (c.effect == "quadratic_drag") p[0] = &w.drag_scale;
    if (c.effect == "added_mass") p[0] = &w.added_mass_scale;
    if (c.effect == "motor_backlash") p[0] = &w.backlash_rad;
    if (c.effect == "tip_sphere_radius") p[0] = &w.tip_radius_m;
    if (c.effect == "mocap_lever_arm") {
      p[0] = &w.lever_arm_x_m;
      p[1] = &w.lever_arm_y_m;
      p[2] = &w.lever_arm_z_m;
    }
    if (c.effect == "tip_mass") p[0] = &w.tip_mass_kg;
    if (c.effect == "rod_length") p[0] = &w.rod_length_m;
    if (c.effect == "large_deflection") p[0] = &w.large_deflection;
    if (c.effect == "higher_modes") p[0] = &w.higher_modes;
    if (c.effect == "contact_friction") p[0] = &w.friction_mu;
    ASSERT_NE(p[0], nullptr) << c.effect << ": a candidate this test does not move";
    for (double* x : p) {
      if (!x) continue;
      *x = c.discrete ? 1.0 - *x
                      : std::clamp(*x + 0.25 * c.half_range, c.min_value, c.max_value);
    }
    const ReplayResult own = Replay(l.data, l.model, w, l.options.replay, &base.contact);
    const uint32_t mine = OwnRows(c), predicted = PredictedRows(c);
    const ReplayResult rows = ComposeRows(own, base, mine, predicted, w.friction_mu);
    for (int ch = 0; ch < kNumChannels; ++ch) {
      const bool declared = mine & (1u << ch);
      if (predicted & (1u << ch)) continue;  // below
      EXPECT_TRUE(
          SameRows(rows.channels[ch], declared ? own.channels[ch] : base.channels[ch]))
          << c.effect << " " << ChannelName(ch);
    }
    EXPECT_EQ(rows.zero_offset_cost,
              (mine & (1u << kMoment)) ? own.zero_offset_cost : base.zero_offset_cost)
        << c.effect;
    if (predicted & (1u << kContactForce)) {
      const std::vector<ResidualRow>& f = rows.channels[kContactForce];
      ASSERT_EQ(f.size(), base.force_rows.size()) << c.effect;
      for (size_t i = 0; i < f.size(); ++i) {
        const ReplayResult::ForceRow& r = base.force_rows[i];
        EXPECT_EQ(f[i].t_s, base.channels[kContactForce][i].t_s);
        EXPECT_EQ(f[i].regimes, base.channels[kContactForce][i].regimes);
        EXPECT_EQ(f[i].z, (r.alpha + std::atan(w.friction_mu * r.slip)) / r.sigma);
      }
    }
    if (c.effect == "rod_length")
      rod_length_moves_the_force =
          !SameRows(own.channels[kContactForce], base.channels[kContactForce]);
  }
  EXPECT_TRUE(rod_length_moves_the_force);
}

// The scoring itself: every ranked candidate's held-out gap in a channel it
// does not declare is the reference's (its fit and held-out scores read the
// same rows there). Tolerance: the quadratic interpolation of a constant
// cost, exact but for rounding (1e-9 relative).
TEST(DiagnoseRows, FitsScoreUndeclaredChannelsOnTheReferenceRows) {
  const LoadedScenario l = LoadScenario("calib_yaw", {"duration_s=20", "seed=1"});
  ASSERT_TRUE(l.ok) << l.error;
  DiagnosisResult r;
  std::string error;
  ASSERT_TRUE(Diagnose(l.data, l.model, l.options, &r, &error)) << error;
  ASSERT_FALSE(r.ranking.empty());
  for (const EffectFit& f : r.ranking) {
    const EffectCandidate* c = nullptr;
    for (const EffectCandidate& e : Catalogue())
      if (e.effect == f.effect) c = &e;
    ASSERT_NE(c, nullptr) << f.effect;
    const uint32_t declared = OwnRows(*c) | PredictedRows(*c);
    ASSERT_EQ(f.channel_gap_after.size(), static_cast<size_t>(kNumChannels));
    for (int ch = 0; ch < kNumChannels; ++ch) {
      if (declared & (1u << ch)) continue;
      const double b = f.channel_gap_before[ch];
      EXPECT_NEAR(f.channel_gap_after[ch], b, 1e-9 * (1.0 + std::abs(b)))
          << f.effect << " " << ChannelName(ch);
      EXPECT_FALSE(f.channel_counted[ch]) << f.effect << " " << ChannelName(ch);
    }
    // The ROV turns (heading RMS 143 mrad): the lever arm's x, y are fitted.
    if (f.effect == "mocap_lever_arm") {
      ASSERT_EQ(f.component_observable.size(), 3u);
      EXPECT_TRUE(f.component_observable[0]);
      EXPECT_TRUE(f.component_observable[1]);
    }
  }
}

void ExpectSameGrid(const GapGrid& a, const GapGrid& b, int channel,
                    const std::string& label) {
  ASSERT_GT(a.channels.size(), static_cast<size_t>(channel)) << label;
  ASSERT_GT(b.channels.size(), static_cast<size_t>(channel)) << label;
  EXPECT_EQ(a.channels[channel].rows, b.channels[channel].rows) << label;
  EXPECT_EQ(a.channels[channel].mean_z2, b.channels[channel].mean_z2) << label;
  EXPECT_EQ(a.channels[channel].ljung_box_q, b.channels[channel].ljung_box_q) << label;
  std::vector<const GapCell*> ca, cb;
  for (const GapCell& c : a.cells)
    if (c.channel == channel) ca.push_back(&c);
  for (const GapCell& c : b.cells)
    if (c.channel == channel) cb.push_back(&c);
  ASSERT_EQ(ca.size(), cb.size()) << label;
  for (size_t i = 0; i < ca.size(); ++i) {
    EXPECT_EQ(ca[i]->regime, cb[i]->regime) << label;
    EXPECT_EQ(ca[i]->band, cb[i]->band) << label;
    EXPECT_EQ(ca[i]->dof, cb[i]->dof) << label;
    EXPECT_EQ(ca[i]->energy, cb[i]->energy) << label;
  }
}

bool SameGrid(const GapGrid& a, const GapGrid& b, int channel) {
  if (a.channels[channel].mean_z2 != b.channels[channel].mean_z2) return false;
  std::vector<double> ea, eb;
  for (const GapCell& c : a.cells)
    if (c.channel == channel) ea.push_back(c.energy);
  for (const GapCell& c : b.cells)
    if (c.channel == channel) eb.push_back(c.energy);
  return ea == eb;
}

// pool_wall seed 1 (16 s) with the rod 10 % stiffer: the stiffness is
// selected. The `after` grid is on the rows it was scored on: the channels
// it declares from its replay, the others (θ, the IMU, the contact force)
// the model's, cell for cell; the stiffness's own replay moves some of
// those (its ψ = Γ/c moves the θ rows' deflection bin, its points which
// contact frames are scored), which the grid no longer shows as its effect.
TEST(DiagnoseRows, AfterGridIsOnTheRowsTheSelectionScored) {
  const LoadedScenario l = LoadScenario(
      "pool_wall", {"duration_s=16", "seed=1", "effects.stiffness_scale.enabled=true",
                    "effects.stiffness_scale.value=1.1"});
  ASSERT_TRUE(l.ok) << l.error;
  DiagnosisResult r;
  std::string error;
  ASSERT_TRUE(Diagnose(l.data, l.model, l.options, &r, &error)) << error;
  ASSERT_EQ(r.selected.size(), 1u);
  ASSERT_EQ(r.selected.front().effect, "stiffness_scale");
  const EffectCandidate* c = nullptr;
  for (const EffectCandidate& e : Catalogue())
    if (e.effect == "stiffness_scale") c = &e;
  ASSERT_NE(c, nullptr);
  EffectValues w = ModelValues(l.model);
  w.stiffness_scale = r.selected.front().value;
  const ReplayResult own =
      Replay(l.data, l.model, w, l.options.replay, &r.baseline.contact);
  const GapGrid expected = ComputeGapGrid(
      ComposeRows(own, r.baseline, OwnRows(*c), PredictedRows(*c), w.friction_mu),
      l.options.gap);
  const GapGrid raw = ComputeGapGrid(own, l.options.gap);
  bool raw_differs = false;
  for (int ch = 0; ch < kNumChannels; ++ch) {
    ExpectSameGrid(r.after, expected, ch, std::string("after ") + ChannelName(ch));
    if (OwnRows(*c) & (1u << ch)) continue;
    ExpectSameGrid(r.after, r.before, ch, std::string("before ") + ChannelName(ch));
    raw_differs = raw_differs || !SameGrid(raw, r.before, ch);
  }
  EXPECT_TRUE(raw_differs);
  // The ROV holds its yaw (the heading's RMS 3.4 mrad against the gate's
  // 8.5): the lever arm's x, y are not fitted (none of its components is
  // observed), so it is not significant, whatever its rows do.
  for (const EffectFit& f : r.ranking)
    if (f.effect == "mocap_lever_arm") {
      ASSERT_EQ(f.component_observable.size(), 3u);
      for (bool observed : f.component_observable) EXPECT_FALSE(observed);
      EXPECT_FALSE(f.significant);
    }
  // The moment, which the stiffness acts on: its replay's prediction.
  ASSERT_EQ(r.moment_after.size(), own.moment_pred.size());
  for (size_t i = 0; i < own.moment_pred.size(); ++i)
    if (!std::isnan(own.moment_pred[i])) EXPECT_EQ(r.moment_after[i], own.moment_pred[i]);
}

// The report's "after" column takes the after grid's cell at the same
// channel, regime and band: the two grids need not hold the same cells (a
// regime without rows in one of them has no cell there), and by index the
// column showed a neighbouring cell's excess.
TEST(DiagnoseRows, ReportMatchesTheAfterCellsByChannelRegimeAndBand) {
  pipeline::DiagnoseLogSummary s;
  GapCell a;
  a.channel = kMotor;
  a.regime = 0;
  a.band = 0;
  a.dof = 10;
  a.dof_effective = 10.0;
  a.excess = 0.5;
  GapCell b = a;
  b.channel = kMoment;
  b.regime = 1;
  b.excess = 2.0;
  s.result.before.cells = {a, b};
  GapCell b_after = b;
  b_after.excess = 0.25;
  s.result.after.cells = {b_after};  // no motor cell after
  const std::string report = pipeline::DiagnosisReport(s);
  auto line = [&](const std::string& prefix) {
    const size_t at = report.find(prefix);
    if (at == std::string::npos) return std::string();
    return report.substr(at, report.find('\n', at) - at);
  };
  const std::string motor = line(std::string("| ") + ChannelName(kMotor) + " | ");
  const std::string moment = line(std::string("| ") + ChannelName(kMoment) + " | ");
  ASSERT_FALSE(motor.empty()) << report;
  ASSERT_FALSE(moment.empty()) << report;
  EXPECT_NE(moment.find("| 0.25 |"), std::string::npos) << moment;
  EXPECT_NE(motor.find("| nan |"), std::string::npos) << motor;
}

}  // namespace
}  // namespace feeler::diagnosis

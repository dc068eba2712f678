// The Bode overlay of `feeler diagnose` on bench logs (tracker issue 15,
// Outputs): the measured θ → Γ against the model's and the selected
// effects' replays, through the ident module's estimate.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "common/scenario_run.h"
#include "common/temp_dir.h"
#include "feeler/pipeline/diagnose_log.h"

namespace feeler::pipeline {
namespace {

double PeakHz(const BodeOverlay& b, const std::vector<double>& db) {
  const size_t k = std::max_element(db.begin(), db.end()) - db.begin();
  return b.omega_rad_s[k] / 6.283185307179586;
}

// DiagnoseLog on `run` with a small grid over `effects`.
bool Diagnose(const testing::ScenarioRun& run, const testing::TempDir& out,
              const std::vector<std::string>& effects, int folds, DiagnoseLogSummary* s) {
  DiagnoseLogOptions o;
  o.log = run.dir;
  o.output_dir = out.str();
  o.config = run.system;
  o.config.medium = run.scenario.medium;
  o.diagnose.folds = folds;
  o.diagnose.coarse_points = folds > 2 ? 9 : 5;
  o.diagnose.fine_points = folds > 2 ? 5 : 3;
  o.diagnose.effects = effects;
  return DiagnoseLog(o, s);
}

TEST(DiagnoseLogBode, BenchChirpOverlaysTheResonanceMovedByTheSelectedStiffness) {
  testing::ScenarioRun run =
      testing::RunScenario("bench_air_chirp", {"duration_s=20", "seed=1",
                                               "effects.stiffness_scale.enabled=true",
                                               "effects.stiffness_scale.value=1.15"});
  ASSERT_TRUE(run.ok) << run.error;
  testing::TempDir out("bode");
  DiagnoseLogSummary s;
  ASSERT_TRUE(Diagnose(run, out, {"stiffness_scale", "tip_mass"}, 4, &s)) << s.error;
  ASSERT_FALSE(s.result.selected.empty());
  EXPECT_EQ(s.result.selected.front().effect, "stiffness_scale");
  const BodeOverlay& b = s.bode;
  ASSERT_GT(b.omega_rad_s.size(), 20u);
  ASSERT_EQ(b.model_db.size(), b.omega_rad_s.size());
  ASSERT_EQ(b.selected_db.size(), b.omega_rad_s.size());
  // The rod's resonance moves by √1.15 (5.8 → 6.2 Hz); Welch's bins are
  // 77 Hz / 512 ≈ 0.15 Hz apart. Measured (seed 1): 6.21 Hz measured and
  // selected, 5.81 Hz for the model: the selected peak within one bin and a
  // half of the measured one, the model's at least 0.25 Hz below it.
  const double measured = PeakHz(b, b.measured_db);
  EXPECT_NEAR(PeakHz(b, b.selected_db), measured, 0.23);
  EXPECT_GT(measured - PeakHz(b, b.model_db), 0.25);
  // The report draws it inline.
  std::ifstream html(out.str() + "/report.html");
  std::stringstream text;
  text << html.rdbuf();
  EXPECT_NE(text.str().find("Bode overlay"), std::string::npos);
  EXPECT_NE(text.str().find("<svg"), std::string::npos);
}

TEST(DiagnoseLogBode, MissionLogsHaveNoOverlay) {
  testing::ScenarioRun run =
      testing::RunScenario("pool_wall", {"duration_s=10", "seed=1"});
  ASSERT_TRUE(run.ok) << run.error;
  testing::TempDir out("bode_mission");
  DiagnoseLogSummary s;
  ASSERT_TRUE(Diagnose(run, out, {"encoder_offset"}, 2, &s)) << s.error;
  EXPECT_TRUE(s.bode.omega_rad_s.empty());
}

}  // namespace
}  // namespace feeler::pipeline

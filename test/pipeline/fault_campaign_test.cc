// The fault campaign of issue 18 on a simulated pool_wall log (seed 1, 70 s):
// each fault is injected into a copy of the log's CSV files, the log is
// reconstructed with the motion-capture poses and evaluated against its
// truth, and for each fault summary.json must count the damage while the
// result stays near nominal: contact RMS ≤ 2× nominal, map RMS ≤ 2 mm,
// precision and recall ≥ 0.95.
//
// Recall is over every true contact frame of the log: a fault that removes
// frames by design (10 % loss, haptic clock jumps) is held to the recall over
// the frames it kept (detection_recall_decoded).
//
// Runtime: one 70 s simulation and 12 reconstructions, about 1.5 s each.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "common/scenario_run.h"
#include "feeler/evaluation/reconstruction_evaluation.h"
#include "feeler/io/log_directory.h"
#include "feeler/pipeline/decode_log.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::pipeline {
namespace {
namespace fs = std::filesystem;

// Faults detected and reported but not repaired: a forward clock jump has the
// stamps of a gap (an occlusion, lost frames), so the stream is kept as
// stamped; the stream span check reports it (summary.json "warnings"), and the
// frames after it are placed with poses 1 s off.
const std::set<std::string> kDetectedNotRepaired = {"mocap_clock_jump_forward",
                                                    "haptic_clock_jump_forward"};

using Rows = std::vector<std::string>;  // Data rows of a CSV file (no header).

struct Fault {
  std::string name;
  std::string file;
  std::function<void(Rows*)> edit;
  std::vector<std::string> overrides;  // Config overrides for the reconstruction.
  // Damage counted in summary.json.
  std::function<bool(const nlohmann::json&)> counted;
  bool loses_frames = false;
};

int64_t Stamp(const std::string& row) { return std::stoll(row.substr(0, row.find(','))); }
std::string Rest(const std::string& row) { return row.substr(row.find(',')); }

void ShiftFrom(Rows* rows, int64_t from_ns, int64_t shift_ns) {
  for (std::string& r : *rows)
    if (Stamp(r) >= from_ns) r = std::to_string(Stamp(r) + shift_ns) + Rest(r);
}

// Replaces the haptic frame text of row i through `f`.
void EditFrame(Rows* rows, size_t i, const std::function<void(std::string*)>& f) {
  std::string data = (*rows)[i].substr((*rows)[i].find(',') + 1);
  f(&data);
  (*rows)[i] = std::to_string(Stamp((*rows)[i])) + "," + data;
}

int64_t Count(const nlohmann::json& j, const std::string& reason) {
  const auto& r = j["frames"]["rejected"];
  return r.contains(reason) ? r[reason].get<int64_t>() : 0;
}

std::vector<Fault> Faults() {
  constexpr int64_t kS = 1'000'000'000;
  std::vector<Fault> f;
  f.push_back({"frame_loss_10pct",
               "haptic.csv",
               [](Rows* r) {
                 std::mt19937_64 rng(1);
                 std::bernoulli_distribution drop(0.1);
                 Rows kept;
                 for (std::string& x : *r)
                   if (!drop(rng)) kept.push_back(x);
                 *r = kept;
               },
               {},
               [](const nlohmann::json& j) {
                 return j["frames"]["missing_estimate"].get<int64_t>() >= 400;
               },
               true});
  f.push_back({"occlusion_2s",
               "mocap.csv",
               [](Rows* r) {
                 Rows kept;
                 for (std::string& x : *r)
                   if (Stamp(x) < 30 * kS || Stamp(x) >= 32 * kS) kept.push_back(x);
                 *r = kept;
               },
               {},
               [](const nlohmann::json& j) {
                 return j["frames"]["without_pose"].get<int64_t>() >= 100;
               }});
  f.push_back({"encoder_glitch",
               "haptic.csv",
               [](Rows* r) {
                 EditFrame(r, r->size() / 2, [](std::string* d) {
                   const int ticks = std::stoi(d->substr(36, 4)) + 100;
                   d->replace(36, 4, std::to_string(ticks));
                 });
               },
               {},
               // A frame whose checksum still holds: the contact filter's encoder gate
               // refuses the angle.
               [](const nlohmann::json& j) {
                 return j["frames"]["rejected_total"] >= 1 ||
                        j["contact_filter"]["theta_rejected"] >= 1;
               }});
  f.push_back({"ft_spikes_20",
               "haptic.csv",
               [](Rows* r) {
                 std::mt19937_64 rng(2);
                 std::uniform_int_distribution<size_t> row(100, r->size() - 100);
                 std::uniform_int_distribution<int> channel(0, 5);
                 // A field anywhere within the ADC's ±10.24 V.
                 std::uniform_int_distribution<int> field(147600, 352400);
                 for (int k = 0; k < 20; ++k)
                   EditFrame(r, row(rng), [&](std::string* d) {
                     d->replace(6 * channel(rng), 6, std::to_string(field(rng)));
                   });
               },
               {},
               // Some spikes land on a channel with a small weight in the wrench
               // (below the gate and harmless): most must be caught.
               [](const nlohmann::json& j) {
                 return j["frames"]["ft_spikes"].get<int64_t>() >= 12;
               }});
  f.push_back(
      {"mocap_outlier_1m",
       "mocap.csv",
       [](Rows* r) {
         std::string& x = (*r)[r->size() / 2];
         std::istringstream s(x.substr(x.find(',') + 1));
         double px;
         char comma;
         s >> px >> comma;
         std::string rest;
         std::getline(s, rest);
         std::ostringstream o;
         o.precision(10);
         o << Stamp(x) << "," << px + 1.0 << "," << rest;
         x = o.str();
       },
       {},
       [](const nlohmann::json& j) { return j["mocap_outliers"].get<int64_t>() == 1; }});
  auto realigned = [](const nlohmann::json& j) {
    return Count(j, "clock_jump_realigned") == 1;
  };
  auto warned = [](const nlohmann::json& j) { return j["warnings"].size() >= 1; };
  f.push_back({"mocap_clock_jump_back",
               "mocap.csv",
               [](Rows* r) { ShiftFrom(r, 35 * kS, -kS); },
               {},
               realigned});
  f.push_back({"mocap_clock_jump_forward",
               "mocap.csv",
               [](Rows* r) { ShiftFrom(r, 35 * kS, kS); },
               {},
               warned});
  f.push_back({"haptic_clock_jump_back",
               "haptic.csv",
               [](Rows* r) { ShiftFrom(r, 35 * kS, -kS); },
               {},
               realigned,
               true});
  f.push_back({"haptic_clock_jump_forward",
               "haptic.csv",
               [](Rows* r) { ShiftFrom(r, 35 * kS, kS); },
               {},
               warned,
               true});
  f.push_back({"reset_flag_rezero",
               "haptic.csv",
               [](Rows* r) {
                 EditFrame(r, r->size() / 2, [](std::string* d) { d->back() = '1'; });
               },
               {"decoder.on_reset=rezero"},
               [](const nlohmann::json& j) {
                 return j["frames"]["resets"].get<int64_t>() == 1 &&
                        j["frames"]["rezeroes"].get<int64_t>() == 1;
               }});
  f.push_back({"corrupted_stamp",
               "haptic.csv",
               [](Rows* r) {
                 std::string& x = (*r)[r->size() / 10];
                 x = std::to_string(Stamp(x)) + "7" + Rest(x);  // A digit appended.
               },
               {},
               [](const nlohmann::json& j) { return Count(j, "stamp_outlier") == 1; }});
  return f;
}

Rows ReadRows(const std::string& path, std::string* header) {
  std::ifstream in(path);
  std::getline(in, *header);
  Rows rows;
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) rows.push_back(line);
  return rows;
}

void WriteRows(const std::string& path, const std::string& header, const Rows& rows) {
  std::ofstream out(path, std::ios::trunc);
  out << header << "\n";
  for (const std::string& r : rows) out << r << "\n";
}

// Reconstructs `log` into `out` with the evaluation; summary.json.
nlohmann::json Reconstructed(const std::string& log, const std::string& out,
                             const std::vector<std::string>& overrides) {
  ReconstructOptions o;
  o.log_dir = log;
  o.output_dir = out;
  o.write_report = false;
  io::LogInfo info;
  std::string error;
  EXPECT_TRUE(io::ReadLogInfo(log, &info, &error)) << error;
  EXPECT_TRUE(ResolveConfig(info, "", overrides, &o.config, &error)) << error;
  auto evaluator =
      evaluation::ReconstructionEvaluator::ForLog(log, o.config.tip.radius_m, &error);
  EXPECT_TRUE(evaluator) << error;
  o.evaluator = evaluator.get();
  ReconstructSummary summary;
  EXPECT_TRUE(Reconstruct(o, &summary)) << summary.error;
  std::ifstream f(out + "/summary.json");
  return nlohmann::json::parse(f, nullptr, false);
}

class FaultCampaign : public ::testing::TestWithParam<std::string> {
 protected:
  static void SetUpTestSuite() {
    run_ = new testing::ScenarioRun(testing::RunScenario("pool_wall"));
    ASSERT_TRUE(run_->ok) << run_->error;
    nominal_ =
        new nlohmann::json(Reconstructed(run_->dir, run_->dir + "/out_nominal", {}));
  }
  static void TearDownTestSuite() {
    delete nominal_;
    delete run_;
  }
  static testing::ScenarioRun* run_;
  static nlohmann::json* nominal_;
};
testing::ScenarioRun* FaultCampaign::run_ = nullptr;
nlohmann::json* FaultCampaign::nominal_ = nullptr;

TEST_P(FaultCampaign, DamageIsCountedAndAccuracyStaysNearNominal) {
  Fault fault;
  for (const Fault& f : Faults())
    if (f.name == GetParam()) fault = f;
  ASSERT_EQ(fault.name, GetParam());
  const fs::path log = run_->dir + "_" + fault.name;
  fs::remove_all(log);
  fs::copy(run_->dir, log, fs::copy_options::recursive);
  fs::remove_all(log / "out_nominal");
  std::string header;
  Rows rows = ReadRows((log / fault.file).string(), &header);
  fault.edit(&rows);
  WriteRows((log / fault.file).string(), header, rows);
  const nlohmann::json j =
      Reconstructed(log.string(), (log / "out").string(), fault.overrides);
  fs::remove_all(log);
  ASSERT_TRUE(j.is_object());
  EXPECT_TRUE(fault.counted(j)) << "damage not counted: " << j.dump(1);
  if (kDetectedNotRepaired.count(fault.name))
    GTEST_SKIP() << fault.name << ": reported (kDetectedNotRepaired), not repaired";
  const nlohmann::json& a = j["accuracy"];
  const nlohmann::json& n = (*nominal_)["accuracy"];
  EXPECT_LE(a["contact_error_rms_m"].get<double>(),
            2.0 * n["contact_error_rms_m"].get<double>());
  EXPECT_LE(a["surface_error_rms_m"].get<double>(), 2e-3);
  EXPECT_GE(a["detection_precision"].get<double>(), 0.95);
  if (fault.loses_frames) {
    EXPECT_GE(a["detection_recall_decoded"].get<double>(), 0.95);
  } else {
    EXPECT_GE(a["detection_recall"].get<double>(), 0.95);
  }
}

std::vector<std::string> FaultNames() {
  std::vector<std::string> names;
  for (const Fault& f : Faults()) names.push_back(f.name);
  return names;
}

INSTANTIATE_TEST_SUITE_P(PoolWall, FaultCampaign, ::testing::ValuesIn(FaultNames()),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace feeler::pipeline

// The fault campaign of issue 18 on a simulated pool_wall log (seed 1, 70 s):
// each fault is injected into a copy of the log's CSV files, the log is
// reconstructed with the motion-capture poses and evaluated against its
// truth, and for each fault summary.json must count the damage while the
// result stays near nominal: contact RMS ≤ 2× nominal, map RMS ≤ 2 mm,
// precision and recall ≥ 0.95.
//
// Recall is over every true contact frame of the log: a fault that removes
// frames by design (10 % loss), or moves their stamps off the truth's (haptic
// clock jumps, re-aligned to the nominal step), is held to the recall over the
// frames it kept (detection_recall_decoded).
//
// Runtime: one 70 s simulation (shared with the other suites through
// testing::Simulated), 12 reconstructions of about 1.5 s and one with the
// batch smoother.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "common/reconstruct_run.h"
#include "common/scenario_run.h"
#include "feeler/pipeline/reconstruct.h"

namespace feeler::pipeline {
namespace {
namespace fs = std::filesystem;

using Rows = std::vector<std::string>;  // Data rows of a CSV file (no header).

struct Fault {
  std::string name;
  std::string file;
  std::function<void(Rows*)> edit;
  std::vector<std::string> overrides;  // Config overrides for the reconstruction.
  // Damage counted in summary.json.
  std::function<bool(const nlohmann::json&)> counted;
  bool loses_frames = false;
  PoseMode poses = PoseMode::kMocap;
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
  // The same row with the batch smoother's poses: the pipeline runs the gate
  // on the samples before they reach the estimator (the count is the
  // localisation pass's, the same gate on the same samples).
  f.push_back(f.back());
  f.back().name = "mocap_outlier_1m_batch";
  f.back().poses = PoseMode::kBatch;
  f.back().counted = [](const nlohmann::json& j) {
    return j["estimator"]["mode"] == "batch" && j["mocap_outliers"].get<int64_t>() == 1;
  };
  auto realigned = [](const nlohmann::json& j) {
    return Count(j, "clock_jump_realigned") == 1;
  };
  // A forward jump: the stream ends late by the jump, so it is re-aligned
  // (io::LogSource) and the stream span check has nothing left to warn of.
  auto realigned_forward = [](const nlohmann::json& j) {
    return Count(j, "clock_jump_realigned") == 1 && j["warnings"].empty();
  };
  f.push_back({"mocap_clock_jump_back",
               "mocap.csv",
               [](Rows* r) { ShiftFrom(r, 35 * kS, -kS); },
               {},
               realigned});
  f.push_back({"mocap_clock_jump_forward",
               "mocap.csv",
               [](Rows* r) { ShiftFrom(r, 35 * kS, kS); },
               {},
               realigned_forward});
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
               realigned_forward,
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
                             const std::vector<std::string>& overrides,
                             PoseMode poses = PoseMode::kMocap) {
  ReconstructOptions o;
  o.poses = poses;
  testing::ReconstructRun r = testing::ReconstructEvaluated(log, out, overrides, o);
  EXPECT_TRUE(r.ok) << r.error;
  return r.json;
}

class FaultCampaign : public ::testing::TestWithParam<std::string> {
 protected:
  static void SetUpTestSuite() {
    run_ = &testing::Simulated("pool_wall");
    ASSERT_TRUE(run_->ok) << run_->error;
    const std::string out = run_->dir + "_out_nominal";
    nominal_ = new nlohmann::json(Reconstructed(run_->dir, out, {}));
    fs::remove_all(out);
  }
  static void TearDownTestSuite() { delete nominal_; }
  static const testing::ScenarioRun* run_;
  static nlohmann::json* nominal_;
};
const testing::ScenarioRun* FaultCampaign::run_ = nullptr;
nlohmann::json* FaultCampaign::nominal_ = nullptr;

TEST_P(FaultCampaign, DamageIsCountedAndAccuracyStaysNearNominal) {
  Fault fault;
  for (const Fault& f : Faults())
    if (f.name == GetParam()) fault = f;
  ASSERT_EQ(fault.name, GetParam());
  const fs::path log = run_->dir + "_" + fault.name;
  fs::remove_all(log);
  fs::copy(run_->dir, log, fs::copy_options::recursive);
  std::string header;
  Rows rows = ReadRows((log / fault.file).string(), &header);
  fault.edit(&rows);
  WriteRows((log / fault.file).string(), header, rows);
  const nlohmann::json j =
      Reconstructed(log.string(), (log / "out").string(), fault.overrides, fault.poses);
  fs::remove_all(log);
  ASSERT_TRUE(j.is_object());
  EXPECT_TRUE(fault.counted(j)) << "damage not counted: " << j.dump(1);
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

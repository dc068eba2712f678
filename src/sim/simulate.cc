// Simulate() and RecordLog(): a Simulator's samples written as a log
// directory (io::LogWriter) with truth/.
#include <chrono>
#include <filesystem>
#include <fstream>

#include "config/yaml_archive.h"
#include "feeler/geometry/ply_io.h"
#include "feeler/geometry/wall.h"
#include "feeler/io/csv_writer.h"
#include "feeler/io/log_writer.h"
#include "feeler/sim/simulator.h"

namespace feeler::sim {
namespace fs = std::filesystem;
namespace {

// Writes the samples to the log files and truth/pose.csv, truth/antenna.csv.
class LogRecorder : public SimulationListener {
 public:
  LogRecorder(io::LogWriter* log, io::CsvWriter* truth_pose, io::CsvWriter* truth_antenna)
      : log_(log), truth_pose_(truth_pose), truth_antenna_(truth_antenna) {}

  void OnHaptic(int64_t stamp_ns, const char* frame, const AntennaTruth& t) override {
    log_->Haptic(stamp_ns, frame);
    if (!truth_antenna_->is_open()) return;
    io::CsvWriter& w = *truth_antenna_;
    w.Int(stamp_ns).General(t.theta_rad, 10).General(t.psi_rad, 10);
    w.General(t.gamma_N_m, 10).Int(t.contact ? 1 : 0);
    for (int i = 0; i < 3; ++i) w.General(t.p_WC[i], 10);
    for (int i = 0; i < 3; ++i) w.General(t.p_WT[i], 10);
    w.EndRow();
  }
  void OnMotorCommand(int64_t stamp_ns, int ticks1, int ticks2) override {
    log_->MotorCommand(stamp_ns, ticks1, ticks2);
  }
  void OnMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
               const Eigen::Quaterniond& q_WM) override {
    log_->Mocap(stamp_ns, p_WM, q_WM);
  }
  void OnImu(int64_t stamp_ns, const Eigen::Vector3d& w_B,
             const Eigen::Vector3d& f_B) override {
    log_->Imu(stamp_ns, w_B, f_B);
  }
  void OnDepth(int64_t stamp_ns, double depth_m) override {
    log_->Depth(stamp_ns, depth_m);
  }
  void OnTruePose(int64_t stamp_ns, const Eigen::Isometry3d& X_WB) override {
    if (!truth_pose_->is_open()) return;
    const Eigen::Quaterniond q(X_WB.linear());
    truth_pose_->Int(stamp_ns);
    for (int i = 0; i < 3; ++i) truth_pose_->General(X_WB.translation()[i], 10);
    for (int i = 0; i < 4; ++i) truth_pose_->General(q.coeffs()[i], 10);  // x y z w
    truth_pose_->EndRow();
  }

 private:
  io::LogWriter* log_;
  io::CsvWriter* truth_pose_;
  io::CsvWriter* truth_antenna_;
};

}  // namespace

bool RecordLog(Simulator* simulator, const SimulationOptions& options,
               SimulationSummary* summary) {
  *summary = SimulationSummary();
  const auto wall_start = std::chrono::steady_clock::now();
  const Scenario& sc = simulator->scenario();
  const bool bench = sc.setup == "bench";
  std::string error;

  std::error_code ec;
  fs::create_directories(options.output_dir, ec);
  if (options.write_truth) fs::create_directories(options.output_dir + "/truth", ec);
  if (ec) {
    summary->error = options.output_dir + ": cannot create (" + ec.message() + ")";
    return false;
  }
  const std::string out = options.output_dir + "/";
  io::LogInfo info;
  info.setup = sc.setup;
  info.medium = sc.medium;
  info.config = options.config_name;
  info.description = "simulated: " + sc.name + (sc.description.empty() ? "" : " - ") +
                     sc.description + " (seed " + std::to_string(sc.seed) + ")";
  io::LogWriter::Streams streams;
  streams.mocap = !bench;
  streams.imu = !bench && sc.sensors.write_imu;
  streams.depth = !bench && sc.sensors.write_depth;
  io::LogWriter log(io::LogWriter::Numbers::kRecorded);
  if (!log.Open(options.output_dir, info, streams, &error)) {
    summary->error = error;
    return false;
  }
  io::CsvWriter truth_pose, truth_antenna;
  if (options.write_truth &&
      !(truth_pose.Open(out + "truth/pose.csv", "stamp_ns,x,y,z,qx,qy,qz,qw", &error) &&
        truth_antenna.Open(out + "truth/antenna.csv",
                           "stamp_ns,theta,psi,gamma,contact,cx,cy,cz,tx,ty,tz",
                           &error))) {
    summary->error = error;
    return false;
  }

  LogRecorder recorder(&log, &truth_pose, &truth_antenna);
  simulator->AddListener(&recorder);
  const int64_t steps = simulator->steps_total();
  while (simulator->Step()) {
    const int64_t k = simulator->steps_done();
    if (options.progress && (k & 0x3FFF) == 0) options.progress(double(k) / steps);
  }
  *summary = simulator->summary();
  if (!simulator->error().empty()) {
    summary->error = simulator->error();
    return false;
  }
  if (options.progress) options.progress(1.0);
  bool ok = log.Close(&error);
  for (io::CsvWriter* w : {&truth_pose, &truth_antenna})
    if (ok && w->is_open()) ok = w->Close(&error);
  if (!ok) {
    summary->error = error;
    return false;
  }

  // ---- truth: wall and effects
  if (options.write_truth) {
    std::ofstream(out + "truth/wall.yaml") << config::WriteStruct(sc.wall);
    std::ofstream(out + "truth/effects.yaml") << config::WriteStruct(sc.effects);
    const geometry::Wall* wall = simulator->wall();
    if (wall && !geometry::WritePly(out + "truth/wall.ply", wall->ToMesh(), &error)) {
      summary->error = error;
      return false;
    }
  }
  summary->simulated_s = steps * (1.0 / sc.physics_rate_hz);
  summary->wall_clock_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start)
          .count();
  return true;
}

bool Simulate(const Scenario& scenario, const config::SystemConfig& system,
              const SimulationOptions& options, SimulationSummary* summary) {
  *summary = SimulationSummary();
  std::unique_ptr<Simulator> simulator =
      Simulator::Create(scenario, system, options.scenario_dir, &summary->error);
  if (!simulator) return false;
  if (simulator->externally_commanded()) {
    summary->error =
        "motion type wall_follow needs its controller: run it through "
        "pipeline::SimulateScenario (feeler simulate)";
    return false;
  }
  return RecordLog(simulator.get(), options, summary);
}

}  // namespace feeler::sim

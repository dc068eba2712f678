// Test helper: a pipeline::Online fed with a simulator's own streams as they
// are produced (haptic frame strings, motor commands, mocap, IMU, depth),
// with the truth of every haptic frame kept beside the online result.
#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include "feeler/pipeline/online.h"
#include "feeler/sim/simulator.h"

namespace feeler::testing {

class OnlineFeeder : public sim::SimulationListener {
 public:
  explicit OnlineFeeder(pipeline::Online* online) : online_(online) {}

  /// Called around every Push with true before it and false after (the
  /// allocation counter brackets the online calls only).
  std::function<void(bool)> bracket = [](bool) {};
  /// Run Solve() whenever it is due (caller mode).
  bool solve = true;
  /// Per haptic frame: the online contact (if localised at that frame) next
  /// to the truth.
  struct Pair {
    int64_t stamp_ns = 0;
    bool truth_contact = false, online_contact = false;
    Eigen::Vector3d p_WC_true = Eigen::Vector3d::Zero();
    Eigen::Vector3d p_WC = Eigen::Vector3d::Zero();
    double ft_bias = 0.0;  ///< The contact filter's FT zero error b after the frame.
  };
  std::vector<Pair> pairs;

  void OnHaptic(int64_t stamp_ns, const char* frame,
                const sim::AntennaTruth& truth) override {
    const int64_t before = online_->contact_count();
    bracket(true);
    online_->PushHaptic(stamp_ns, frame);
    bracket(false);
    Pair p;
    p.stamp_ns = stamp_ns;
    p.truth_contact = truth.contact;
    p.p_WC_true = truth.p_WC;
    p.ft_bias = online_->state().ft_bias;
    contact::ContactPoint c;
    if (online_->contact_count() > before && online_->LatestContact(&c) &&
        c.stamp_ns == stamp_ns) {
      p.online_contact = true;
      p.p_WC = c.p_WC;
    }
    pairs.push_back(p);
    MaybeSolve();
  }
  void OnMotorCommand(int64_t stamp_ns, int ticks1, int ticks2) override {
    bracket(true);
    online_->PushMotorCommand(stamp_ns, ticks1, ticks2);
    bracket(false);
  }
  void OnMocap(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
               const Eigen::Quaterniond& q_WM) override {
    bracket(true);
    online_->PushMocap(stamp_ns, p_WM, q_WM);
    bracket(false);
    MaybeSolve();
  }
  void OnImu(int64_t stamp_ns, const Eigen::Vector3d& w_B,
             const Eigen::Vector3d& f_B) override {
    estimation::ImuSample s;
    s.stamp_ns = stamp_ns;
    s.w_B_rad_s = w_B;
    s.f_B_m_s2 = f_B;
    bracket(true);
    online_->PushImu(s);
    bracket(false);
    MaybeSolve();
  }
  void OnDepth(int64_t stamp_ns, double depth_m) override {
    bracket(true);
    online_->PushDepth(stamp_ns, depth_m);
    bracket(false);
  }
  void OnTruePose(int64_t stamp_ns, const Eigen::Isometry3d& X_WB) override {
    true_stamp_ns = stamp_ns;
    X_WB_true = X_WB;
  }

  int64_t true_stamp_ns = 0;
  Eigen::Isometry3d X_WB_true = Eigen::Isometry3d::Identity();

 private:
  void MaybeSolve() {
    if (solve && !online_->options().solve_thread && online_->SolveDue())
      online_->Solve();
  }
  pipeline::Online* online_;
};

}  // namespace feeler::testing

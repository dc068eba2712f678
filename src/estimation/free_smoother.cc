#include "feeler/estimation/free_smoother.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

#include "estimation/check.h"

namespace feeler::estimation {
namespace {

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The state of a solved smoother at t_ns: inside its keyframes' span as
// BatchSmoother::PoseEstimateAt (bias of the keyframe before), past it the
// last keyframe propagated by the IMU samples `imu` (all of the log's).
bool StateAt(const BatchSmoother& s, const std::vector<ImuSample>& imu,
             const ImuNoise& noise, int64_t t_ns, KeyframeState* out) {
  const std::vector<BatchSmoother::KeyframeEstimate>& kf = s.keyframes();
  if (kf.empty() || t_ns < kf.front().state.stamp_ns) return false;
  auto it = std::upper_bound(kf.begin(), kf.end(), t_ns,
                             [](int64_t t, const BatchSmoother::KeyframeEstimate& e) {
                               return t < e.state.stamp_ns;
                             });
  const KeyframeState& before = (it - 1)->state;
  *out = before;
  out->stamp_ns = t_ns;
  contact::PoseEstimate pose;
  if (s.PoseEstimateAt(t_ns, &pose)) {
    out->q_WB = pose.q_WB;
    out->p_WB = pose.p_WB;
    out->v_WB = pose.v_WB;
    return true;
  }
  const KeyframeState& last = kf.back().state;
  *out = last;
  out->stamp_ns = t_ns;
  if (t_ns <= last.stamp_ns) return true;
  ImuPreintegration pre(noise, last.bias);
  pre.Reset(last.bias, false);
  pre.IntegrateSamples(imu, last.stamp_ns, t_ns);
  Eigen::Matrix3d R;
  pre.Predict(last.q_WB.toRotationMatrix(), last.p_WB, last.v_WB, last.bias, &R,
              &out->p_WB, &out->v_WB);
  out->q_WB = Eigen::Quaterniond(R).normalized();
  return true;
}

template <typename Sample>
std::vector<Sample> Until(const std::vector<Sample>& in, int64_t t_ns) {
  auto end = std::upper_bound(in.begin(), in.end(), t_ns,
                              [](int64_t t, const Sample& s) { return t < s.stamp_ns; });
  return std::vector<Sample>(in.begin(), end);
}

}  // namespace

bool FreeSmoother::Options::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!batch.IsValid(error)) return false;
  if (!(mocap_start_s > 0 && std::isfinite(mocap_start_s)))
    return fail("mocap_start_s: must be > 0");
  if (!(step_s > 0 && std::isfinite(step_s))) return fail("step_s: must be > 0");
  if (!(association_std_m >= 0 && std::isfinite(association_std_m)))
    return fail("association_std_m: must be >= 0");
  if (!(plane_radius_m > 0 && std::isfinite(plane_radius_m)))
    return fail("plane_radius_m: must be > 0");
  if (!(normal_prior_std_rad > 0 && std::isfinite(normal_prior_std_rad)))
    return fail("normal_prior_std_rad: must be > 0");
  if (!(velocity_std_m_s >= 0 && velocity_time_s > 0))
    return fail("velocity_std_m_s: must be >= 0, velocity_time_s > 0");
  return true;
}

FreeSmoother::FreeSmoother(const Options& options) : options_(options) {
  std::string error;
  FEELER_ESTIMATION_CHECK(options.IsValid(&error), error.c_str());
}

std::unique_ptr<BatchSmoother> FreeSmoother::TakeSmoother() {
  return std::move(smoother_);
}

bool FreeSmoother::Solve(const SmootherInput& input, Summary* summary) {
  *summary = Summary();
  smoother_.reset();
  const auto t0 = std::chrono::steady_clock::now();
  if (input.imu.size() < 2 || input.mocap.empty()) {
    summary->message =
        "mocap-free: needs IMU samples and a start pose from the motion capture";
    return false;
  }
  const Options& o = options_;
  // The start's motion capture, by stamp (its latency is under 10 ms).
  const int64_t mocap_end_ns =
      input.mocap.front().stamp_ns + std::llround(o.mocap_start_s * 1e9);
  SmootherInput base;
  base.mocap = Until(input.mocap, mocap_end_ns);
  summary->mocap_used = static_cast<int>(base.mocap.size());
  summary->mocap_dropped = static_cast<int>(input.mocap.size() - base.mocap.size());
  const int64_t imu_end_ns = input.imu.back().stamp_ns;
  const int64_t step_ns = std::max<int64_t>(1, std::llround(o.step_s * 1e9));

  BatchSmoother::Options bo = o.batch;
  bo.contact.patches.patch_radius_m = o.plane_radius_m;
  bo.contact.patches.normal_prior_std_rad = o.normal_prior_std_rad;
  bo.patch_vertical_std_rad = o.vertical_std_rad;
  bo.velocity_gauss_markov_std_m_s = o.velocity_std_m_s;
  bo.velocity_gauss_markov_time_s = o.velocity_time_s;
  bo.initial_state = nullptr;
  std::unique_ptr<BatchSmoother> prev;
  for (int64_t T = std::min(mocap_end_ns, imu_end_ns);;
       T = std::min(T + step_ns, imu_end_ns)) {
    const bool last = T >= imu_end_ns;
    SmootherInput in;
    in.mocap = base.mocap;
    in.imu = Until(input.imu, T);
    in.depth = Until(input.depth, T);
    if (prev) {
      // The contacts up to T, placed in W with the previous solution.
      const BatchSmoother* p = prev.get();
      const double a2 = o.association_std_m * o.association_std_m;
      for (const ContactMeasurement& c : input.contacts) {
        if (c.t_ns > T) break;
        KeyframeState s;
        if (!StateAt(*p, input.imu, bo.imu_noise, c.t_ns, &s)) continue;
        const Eigen::Matrix3d R = s.q_WB.toRotationMatrix();
        ContactMeasurement w = c;
        w.p_WC = s.p_WB + R * c.p_WC;
        w.cov_W = R * c.cov_W * R.transpose() + a2 * Eigen::Matrix3d::Identity();
        w.normal_W = R * c.normal_W;
        in.contacts.push_back(w);
      }
      bo.initial_state = [p, &input, &bo](int64_t t_ns, KeyframeState* s) {
        return StateAt(*p, input.imu, bo.imu_noise, t_ns, s);
      };
    }
    bo.compute_covariance = last;
    bo.covariance_method = o.covariance_method;
    auto s = std::make_unique<BatchSmoother>(bo);
    BatchSmoother::Summary ss;
    const bool ok = s->Solve(in, &ss);
    ++summary->solves;
    bo.initial_state = nullptr;  // it refers to prev
    if (!ok) {
      summary->message = "mocap-free solve up to " +
                         std::to_string((T - input.imu.front().stamp_ns) * 1e-9) +
                         " s failed: " + ss.message;
      summary->last = ss;
      summary->seconds = SecondsSince(t0);
      return false;
    }
    summary->last = ss;
    Step step;
    step.horizon_s = static_cast<double>(T - input.imu.front().stamp_ns) * 1e-9;
    step.contacts = ss.contact_factors;
    step.patches = ss.patches;
    step.iterations = ss.iterations;
    step.final_cost = ss.final_cost;
    step.converged = ss.converged;
    summary->steps.push_back(step);
    prev = std::move(s);
    if (last) break;
  }
  smoother_ = std::move(prev);
  summary->seconds = SecondsSince(t0);
  return true;
}

}  // namespace feeler::estimation

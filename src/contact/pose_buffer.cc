#include "feeler/contact/pose_buffer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "feeler/common/so3.h"

namespace feeler::contact {
namespace so3 = common::so3;

Eigen::Isometry3d PoseEstimate::X_WB() const {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = q_WB.toRotationMatrix();
  X.translation() = p_WB;
  return X;
}

double PoseEstimate::yaw() const {
  const Eigen::Vector3d x = q_WB * Eigen::Vector3d::UnitX();
  return std::atan2(x.y(), x.x());
}

PoseBuffer::Options PoseBuffer::Options::FromConfig(const config::SystemConfig& config) {
  Options o;
  const auto& m = config.sensors.mocap;
  o.latency_s = m.latency_s;
  o.p_BM = m.p_BM_m;
  o.max_gap_s = m.max_gap_s;
  o.noise_std_m = m.noise_std_m;
  o.noise_std_rad = m.noise_std_rad;
  o.rate_hz = m.rate_hz;
  o.outlier_sigmas = m.outlier_sigmas;
  o.max_accel_m_s2 = m.max_accel_m_s2;
  o.max_angular_accel_rad_s2 = m.max_angular_accel_rad_s2;
  o.half_window_s = config.contact.pose_half_window_s;
  // Enough for the window and the largest bridged gap at the mocap rate.
  o.capacity = std::max(
      64, static_cast<int>(
              std::ceil((4.0 * o.half_window_s + 2.0 * o.max_gap_s + 1.0) * m.rate_hz)));
  return o;
}

PoseBuffer::PoseBuffer(const Options& options)
    : options_(options), ring_(static_cast<size_t>(std::max(4, options.capacity))) {
  Eigen::Isometry3d X_BM = Eigen::Isometry3d::Identity();
  X_BM.translation() = options.p_BM;
  X_MB_ = X_BM.inverse();
}

bool PoseBuffer::Push(int64_t stamp_ns, const Eigen::Vector3d& p_WM,
                      const Eigen::Quaterniond& q_WM) {
  const int64_t t_ns =
      stamp_ns - static_cast<int64_t>(std::llround(options_.latency_s * 1e9));
  if (count_ > 0 && t_ns <= at(count_ - 1).t_ns) return false;
  Sample s;
  s.t_ns = t_ns;
  s.q = q_WM.normalized();
  s.p = p_WM + s.q * X_MB_.translation();
  if (count_ > 0 && s.q.dot(at(count_ - 1).q) < 0) s.q.coeffs() *= -1.0;
  if (options_.outlier_sigmas > 0 && count_ >= 2 && since_reseed_ >= 2) {
    const Sample& a = at(count_ - 2);
    const Sample& b = at(count_ - 1);
    const double dt0 = (b.t_ns - a.t_ns) * 1e-9;
    const double dt = (t_ns - b.t_ns) * 1e-9;
    const double tau = dt / dt0;
    const double noise_gain = std::sqrt(1.0 + (1.0 + tau) * (1.0 + tau) + tau * tau);
    const double dyn = 0.5 * dt * (dt + dt0);
    const Eigen::Vector3d p_pred = b.p + tau * (b.p - a.p);
    const Eigen::Quaterniond q_pred =
        b.q * so3::Exp<double>(tau * so3::Log(a.q.conjugate() * b.q));
    const double dp = (s.p - p_pred).norm();
    const double dr = so3::Log(q_pred.conjugate() * s.q).norm();
    // Norms of 3-vectors: the per-axis bound times √3.
    const double tol_p =
        std::sqrt(3.0) * options_.outlier_sigmas * options_.noise_std_m * noise_gain +
        options_.max_accel_m_s2 * dyn;
    const double tol_r =
        std::sqrt(3.0) * options_.outlier_sigmas * options_.noise_std_rad * noise_gain +
        options_.max_angular_accel_rad_s2 * dyn;
    if (!(dp <= tol_p) || !(dr <= tol_r)) {
      if (consecutive_outliers_ + 1 < kReseedAfter) {
        ++outliers_;
        ++consecutive_outliers_;
        return false;
      }
      since_reseed_ = 0;  // The stream really moved: start again from here.
    }
  }
  consecutive_outliers_ = 0;
  if (since_reseed_ < 2) ++since_reseed_;
  if (count_ == ring_.size()) {
    head_ = (head_ + 1) % ring_.size();
    --count_;
  }
  ring_[(head_ + count_) % ring_.size()] = s;
  ++count_;
  return true;
}

int64_t PoseBuffer::newest_ns() const {
  return count_ ? at(count_ - 1).t_ns : std::numeric_limits<int64_t>::min();
}
int64_t PoseBuffer::oldest_ns() const {
  return count_ ? at(0).t_ns : std::numeric_limits<int64_t>::max();
}

bool PoseBuffer::Settled(int64_t t_ns) const {
  const int64_t need =
      t_ns + static_cast<int64_t>(std::llround(options_.half_window_s * 1e9));
  return count_ > 0 && newest_ns() >= need;
}

size_t PoseBuffer::UpperBound(int64_t t_ns) const {
  size_t lo = 0, hi = count_;
  while (lo < hi) {
    const size_t mid = (lo + hi) / 2;
    if (at(mid).t_ns <= t_ns)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo;
}

PoseBuffer::Status PoseBuffer::Query(int64_t t_ns, PoseEstimate* out) const {
  if (count_ < 2) return count_ == 0 ? Status::kNotYet : Status::kTooFew;
  if (t_ns < at(0).t_ns) return Status::kTooOld;
  const size_t after = UpperBound(t_ns);  // first sample later than t
  if (after == count_) {
    // Exactly on the newest sample is fine; later is not yet known.
    if (at(count_ - 1).t_ns != t_ns) return Status::kNotYet;
  }
  const size_t before = after - 1;  // at(before).t_ns <= t_ns
  const int64_t max_gap_ns = static_cast<int64_t>(std::llround(options_.max_gap_s * 1e9));
  if (after < count_ && at(after).t_ns - at(before).t_ns > max_gap_ns)
    return Status::kGap;
  out->bridged_gap = after < count_ && at(after).t_ns - at(before).t_ns >
                                           static_cast<int64_t>(1.5e9 / options_.rate_hz);

  const double s2p = options_.noise_std_m * options_.noise_std_m;
  const double s2r = options_.noise_std_rad * options_.noise_std_rad;
  if (options_.half_window_s <= 0.0 || after == count_) {
    // Interpolation between the bracketing samples (or the newest itself).
    const Sample& a = at(before);
    const Sample& b = at(after == count_ ? before : after);
    const double span = static_cast<double>(b.t_ns - a.t_ns);
    const double s = span > 0 ? static_cast<double>(t_ns - a.t_ns) / span : 0.0;
    out->q_WB = a.q.slerp(s, b.q);
    out->p_WB = (1.0 - s) * a.p + s * b.p;
    const double k = (1.0 - s) * (1.0 - s) + s * s;
    out->cov_p = Eigen::Matrix3d::Identity() * (s2p * k);
    out->cov_rot = Eigen::Matrix3d::Identity() * (s2r * k);
    if (span > 0) {
      out->v_WB = (b.p - a.p) / (span * 1e-9);
      out->w_WB = a.q * so3::Log(a.q.conjugate() * b.q) / (span * 1e-9);
    } else {
      const Sample& p = at(before - 1);
      const double dt = (a.t_ns - p.t_ns) * 1e-9;
      out->v_WB = (a.p - p.p) / dt;
      out->w_WB = p.q * so3::Log(p.q.conjugate() * a.q) / dt;
    }
    return Status::kOk;
  }

  // Local quadratic fit over the window, bounded by gaps longer than max_gap.
  const int64_t hw = static_cast<int64_t>(std::llround(options_.half_window_s * 1e9));
  size_t lo = before, hi = after == count_ ? before : after;
  while (lo > 0 && at(lo - 1).t_ns >= t_ns - hw &&
         at(lo).t_ns - at(lo - 1).t_ns <= max_gap_ns)
    --lo;
  while (hi + 1 < count_ && at(hi + 1).t_ns <= t_ns + hw &&
         at(hi + 1).t_ns - at(hi).t_ns <= max_gap_ns)
    ++hi;
  const size_t n = hi - lo + 1;
  const size_t nearest =
      (t_ns - at(before).t_ns <= (after < count_ ? at(after).t_ns - t_ns : 0)) ? before
                                                                               : after;
  const Eigen::Quaterniond q0 = at(nearest).q;
  const int order = n >= 5 ? 2 : 1;
  // The sums in plain arrays, element by element: the same products and sums
  // as the outer products N += b bᵀ etc., without Eigen's mixed scalar and
  // packet stores and reloads of the accumulators (stalls; this loop is most
  // of the offline job's localiser thread).
  double n_sum[3][3] = {}, p_sum[3][3] = {}, r_sum[3][3] = {};
  const Eigen::Quaterniond q0_inverse = q0.conjugate();
  for (size_t i = lo; i <= hi; ++i) {
    const Sample& s = at(i);
    const double tau = (s.t_ns - t_ns) * 1e-9;
    const double basis[3] = {1.0, tau, order == 2 ? tau * tau : 0.0};
    const Eigen::Vector3d r = so3::Log(q0_inverse * s.q);
    for (int a = 0; a < 3; ++a)
      for (int c = 0; c < 3; ++c) {
        n_sum[a][c] += basis[a] * basis[c];
        p_sum[a][c] += s.p[a] * basis[c];
        r_sum[a][c] += r[a] * basis[c];
      }
  }
  Eigen::Matrix3d N, rhs_p, rhs_r;  // rhs: columns basis, rows xyz
  for (int a = 0; a < 3; ++a)
    for (int c = 0; c < 3; ++c) {
      N(a, c) = n_sum[a][c];
      rhs_p(a, c) = p_sum[a][c];
      rhs_r(a, c) = r_sum[a][c];
    }
  if (order == 1) N(2, 2) = 1.0;  // decouple the unused quadratic term
  const Eigen::Matrix3d Ninv = N.inverse();
  const Eigen::Matrix3d coef_p = rhs_p * Ninv;  // xyz × basis
  const Eigen::Matrix3d coef_r = rhs_r * Ninv;
  const double k = Ninv(0, 0);
  out->p_WB = coef_p.col(0);
  out->v_WB = coef_p.col(1);
  out->q_WB = (q0 * so3::Exp<double>(coef_r.col(0))).normalized();
  out->w_WB = q0 * coef_r.col(1);
  out->cov_p = Eigen::Matrix3d::Identity() * (s2p * k);
  out->cov_rot = Eigen::Matrix3d::Identity() * (s2r * k);
  return Status::kOk;
}

const char* ToString(PoseBuffer::Status status) {
  switch (status) {
    case PoseBuffer::Status::kOk:
      return "ok";
    case PoseBuffer::Status::kNotYet:
      return "not_yet";
    case PoseBuffer::Status::kTooOld:
      return "too_old";
    case PoseBuffer::Status::kGap:
      return "mocap_gap";
    case PoseBuffer::Status::kTooFew:
      return "too_few_poses";
  }
  return "unknown";
}

}  // namespace feeler::contact

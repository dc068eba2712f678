#include "feeler/estimation/wall_patches.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <limits>

#include "estimation/check.h"

namespace feeler::estimation {

void TangentBasis(const Eigen::Vector3d& n, Eigen::Vector3d* t1, Eigen::Vector3d* t2) {
  // The axis least aligned with n, made orthogonal to it.
  Eigen::Vector3d a = Eigen::Vector3d::UnitX();
  if (std::abs(n.y()) < std::abs(n.x()) && std::abs(n.y()) <= std::abs(n.z()))
    a = Eigen::Vector3d::UnitY();
  else if (std::abs(n.z()) < std::abs(n.x()))
    a = Eigen::Vector3d::UnitZ();
  *t1 = (a - a.dot(n) * n).normalized();
  *t2 = n.cross(*t1);
}

double WallPatch::PlaneVarianceAt(const Eigen::Vector3d& x) const {
  Eigen::Vector3d t1, t2;
  TangentBasis(n_W, &t1, &t2);
  const Eigen::Vector3d dx = x - centroid_W;
  // A tilt δn_k about t_k moves the plane at x by δn_k (t_k · dx) along n.
  const Eigen::Vector3d j(t1.dot(dx), t2.dot(dx), 1.0);
  return j.dot(covariance * j);
}

double TiltFloorStd(const WallPatch& patch, double prior_std_rad) {
  const double s2 = Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(patch.spread_m2,
                                                                   Eigen::EigenvaluesOnly)
                        .eigenvalues()
                        .maxCoeff();
  const double info = std::max(0.0, s2) / std::max(patch.contact_var_m2, 1e-30) +
                      1.0 / (prior_std_rad * prior_std_rad);
  return 1.0 / std::sqrt(info);
}

Eigen::Matrix2d TiltFloorCovariance(const WallPatch& patch, double prior_std_rad) {
  const Eigen::Matrix2d spread = 0.5 * (patch.spread_m2 + patch.spread_m2.transpose());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(spread);
  // Per axis of the spread, as TiltFloorStd (a negative rounding of the
  // spread counts as none).
  Eigen::Vector2d var;
  for (int a = 0; a < 2; ++a)
    var[a] = 1.0 / (std::max(0.0, eig.eigenvalues()[a]) /
                        std::max(patch.contact_var_m2, 1e-30) +
                    1.0 / (prior_std_rad * prior_std_rad));
  return eig.eigenvectors() * var.asDiagonal() * eig.eigenvectors().transpose();
}

bool IsPointLike(const WallPatch& patch, double prior_std_rad) {
  constexpr double kInfoRatio = 0.25;  // the contacts' tilt information / the prior's
  return TiltFloorStd(patch, prior_std_rad) > prior_std_rad / std::sqrt(1.0 + kInfoRatio);
}

bool WallPatchMap::Options::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(patch_radius_m > 0)) return fail("patch_radius_m: must be > 0");
  if (!(gate_sigma > 0)) return fail("gate_sigma: must be > 0");
  if (!(normal_gate_rad > 0 && normal_gate_rad <= M_PI))
    return fail("normal_gate_rad: must be in (0, pi]");
  if (!(normal_prior_std_rad > 0)) return fail("normal_prior_std_rad: must be > 0");
  if (!(merge_gate_sigma > 0)) return fail("merge_gate_sigma: must be > 0");
  if (!(model_std_m >= 0)) return fail("model_std_m: must be >= 0");
  return true;
}

WallPatchMap::WallPatchMap(const Options& options) : options_(options) {
  std::string error;
  FEELER_ESTIMATION_CHECK(options.IsValid(&error), error.c_str());
}

double WallPatchMap::ContactVariance(const Eigen::Vector3d& n,
                                     const Eigen::Matrix3d& cov_W) const {
  return n.dot(cov_W * n) + options_.model_std_m * options_.model_std_m;
}

void WallPatchMap::Accumulate(Stats* s, const Eigen::Vector3d& p, double w,
                              const Eigen::Vector3d& normal) const {
  if (s->n == 0) s->origin = p;
  const Eigen::Vector3d q = p - s->origin;
  s->w += w;
  s->s1 += w * q;
  s->s2 += w * q * q.transpose();
  s->normal_sum += normal;
  if (s->normal_sum.squaredNorm() > 1e-12) s->prior_n = s->normal_sum.normalized();
  ++s->n;
}

void WallPatchMap::Fit(const Stats& s, WallPatch* patch) const {
  const Eigen::Vector3d c = s.s1 / s.w;
  const Eigen::Matrix3d C = s.s2 - s.w * c * c.transpose();
  const bool has_prior = s.normal_sum.squaredNorm() > 1e-12;
  const double lambda =
      has_prior ? 1.0 / (options_.normal_prior_std_rad * options_.normal_prior_std_rad)
                : 0.0;
  const Eigen::Vector3d& m = s.prior_n;
  const Eigen::Matrix3d A =
      C + lambda * (Eigen::Matrix3d::Identity() - m * m.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(0.5 * (A + A.transpose()));
  Eigen::Vector3d n = eig.eigenvectors().col(0).normalized();
  if (n.dot(m) < 0) n = -n;
  patch->n_W = n;
  patch->centroid_W = s.origin + c;
  patch->d_m = n.dot(patch->centroid_W);
  patch->contacts = s.n;
  Eigen::Vector3d t1, t2;
  TangentBasis(n, &t1, &t2);
  Eigen::Matrix<double, 3, 2> T;
  T << t1, t2;
  Eigen::Matrix2d info_n = T.transpose() * C * T + lambda * Eigen::Matrix2d::Identity();
  // A patch without a normal prior and with collinear contacts: a weak
  // information (1 rad) keeps the covariance finite.
  info_n += 1e-6 * std::max(1.0, info_n.trace()) * Eigen::Matrix2d::Identity();
  patch->covariance.setZero();
  patch->covariance.topLeftCorner<2, 2>() = info_n.inverse();
  patch->covariance(2, 2) = 1.0 / s.w;
  patch->spread_m2 = T.transpose() * C * T / s.w;
  patch->contact_var_m2 = s.n / s.w;
}

int WallPatchMap::Add(const Eigen::Vector3d& p_WC, const Eigen::Matrix3d& cov_W,
                      const Eigen::Vector3d& normal_W) {
  FEELER_ESTIMATION_CHECK(p_WC.allFinite() && cov_W.allFinite() && normal_W.allFinite(),
                          "non-finite contact");
  const bool has_normal = normal_W.squaredNorm() > 1e-12;
  const Eigen::Vector3d normal = has_normal ? normal_W.normalized() : normal_W;
  const double cos_gate = std::cos(options_.normal_gate_rad);
  const double gate2 = options_.gate_sigma * options_.gate_sigma;
  int best = -1;
  double best_m2 = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < patches_.size(); ++i) {
    const WallPatch& P = patches_[i];
    if (has_normal && normal.dot(P.n_W) < cos_gate) continue;
    const Eigen::Vector3d dx = p_WC - P.centroid_W;
    const double in_plane = (dx - dx.dot(P.n_W) * P.n_W).norm();
    if (in_plane > options_.patch_radius_m) continue;
    const double m2 = Mahalanobis2(static_cast<int>(i), p_WC, cov_W);
    if (m2 <= gate2 && m2 < best_m2) {
      best_m2 = m2;
      best = static_cast<int>(i);
    }
  }
  if (best < 0) {
    best = static_cast<int>(patches_.size());
    patches_.emplace_back();
    stats_.emplace_back();
    if (has_normal) patches_.back().n_W = normal;
  }
  WallPatch& P = patches_[best];
  Stats& s = stats_[best];
  const Eigen::Vector3d c_old = P.centroid_W;
  const bool first = s.n == 0;
  Accumulate(&s, p_WC, 1.0 / ContactVariance(P.n_W, cov_W), normal);
  Fit(s, &P);
  const Eigen::Vector3d dx = p_WC - P.centroid_W;
  const double in_plane = (dx - dx.dot(P.n_W) * P.n_W).norm();
  P.radius_m =
      first ? 0.0 : std::max(P.radius_m + (P.centroid_W - c_old).norm(), in_plane);
  assignment_.push_back(best);
  return best;
}

double WallPatchMap::Mahalanobis2(int patch, const Eigen::Vector3d& p_WC,
                                  const Eigen::Matrix3d& cov_W) const {
  FEELER_ESTIMATION_CHECK(patch >= 0 && patch < static_cast<int>(patches_.size()),
                          "patch index out of range");
  const WallPatch& P = patches_[patch];
  const double e = P.Distance(p_WC);
  return e * e / (ContactVariance(P.n_W, cov_W) + P.PlaneVarianceAt(p_WC));
}

int WallPatchMap::MergeConsistent() {
  const double cos_gate = std::cos(options_.normal_gate_rad);
  const double gate2 = options_.merge_gate_sigma * options_.merge_gate_sigma;
  int merges = 0;
  for (bool merged = true; merged;) {
    merged = false;
    for (size_t a = 0; a < patches_.size() && !merged; ++a) {
      for (size_t b = a + 1; b < patches_.size() && !merged; ++b) {
        const WallPatch& A = patches_[a];
        const WallPatch& B = patches_[b];
        if (A.n_W.dot(B.n_W) < cos_gate) continue;
        const Eigen::Vector3d dc = B.centroid_W - A.centroid_W;
        const double in_plane = (dc - dc.dot(A.n_W) * A.n_W).norm();
        // The union's extent about its centroid, bounded from above.
        const double wa = stats_[a].w, wb = stats_[b].w;
        const double ra = A.radius_m + in_plane * wb / (wa + wb);
        const double rb = B.radius_m + in_plane * wa / (wa + wb);
        if (std::max(ra, rb) > options_.patch_radius_m) continue;
        const double ea = A.Distance(B.centroid_W), eb = B.Distance(A.centroid_W);
        if (ea * ea > gate2 * (A.PlaneVarianceAt(B.centroid_W) + B.covariance(2, 2)))
          continue;
        if (eb * eb > gate2 * (B.PlaneVarianceAt(A.centroid_W) + A.covariance(2, 2)))
          continue;
        // Merge b into a: the statistics about a's origin.
        Stats& sa = stats_[a];
        const Stats& sb = stats_[b];
        const Eigen::Vector3d o = sb.origin - sa.origin;
        sa.s2 += sb.s2 + sb.s1 * o.transpose() + o * sb.s1.transpose() +
                 sb.w * o * o.transpose();
        sa.s1 += sb.s1 + sb.w * o;
        sa.w += sb.w;
        sa.normal_sum += sb.normal_sum;
        if (sa.normal_sum.squaredNorm() > 1e-12) sa.prior_n = sa.normal_sum.normalized();
        sa.n += sb.n;
        const double radius = std::max(ra, rb);
        Fit(sa, &patches_[a]);
        patches_[a].radius_m = radius;
        patches_.erase(patches_.begin() + static_cast<std::ptrdiff_t>(b));
        stats_.erase(stats_.begin() + static_cast<std::ptrdiff_t>(b));
        const int ib = static_cast<int>(b), ia = static_cast<int>(a);
        for (int& k : assignment_) {
          if (k == ib)
            k = ia;
          else if (k > ib)
            --k;
        }
        ++merges;
        merged = true;
      }
    }
  }
  return merges;
}

void WallPatchMap::SetPlane(int patch, const Eigen::Vector3d& n_W, double d_m) {
  FEELER_ESTIMATION_CHECK(patch >= 0 && patch < static_cast<int>(patches_.size()),
                          "patch index out of range");
  FEELER_ESTIMATION_CHECK(n_W.allFinite() && std::isfinite(d_m) && n_W.norm() > 0.5,
                          "SetPlane needs a finite unit normal");
  WallPatch& P = patches_[patch];
  P.n_W = n_W.normalized();
  P.d_m = d_m;
}

Eigen::Vector3d WallPatchMap::PriorNormal(int patch) const {
  FEELER_ESTIMATION_CHECK(patch >= 0 && patch < static_cast<int>(patches_.size()),
                          "patch index out of range");
  return stats_[patch].prior_n;
}

}  // namespace feeler::estimation

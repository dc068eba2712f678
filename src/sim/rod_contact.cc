#include "feeler/sim/rod_contact.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>

#include "feeler/model/measurement_model.h"

namespace feeler::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kShaftSegments = 24;     // Polyline for the crossing test.
constexpr int kClearanceSamples = 40;  // Samples of min_x SignedDistance.
// Largest |n_z / n_y| in A that bends the rod out of the sweep plane (a wall
// normal within ≈ 63° of the rod's lateral axis).
constexpr double kMaxTiltRatio = 2.0;

// Illinois regula falsi on [a, b] with f(a) < 0 <= f(b).
template <typename F>
double RegulaFalsi(F f, double a, double fa, double b, double fb, double tol_f) {
  int side = 0;
  for (int i = 0; i < 100; ++i) {
    const double c = fb != fa ? (a * fb - b * fa) / (fb - fa) : 0.5 * (a + b);
    const double fc = f(c);
    if (std::abs(fc) < tol_f || std::abs(b - a) < 1e-14) return c;
    if ((fc < 0) == (fa < 0)) {
      a = c;
      fa = fc;
      if (side == -1) fb *= 0.5;
      side = -1;
    } else {
      b = c;
      fb = fc;
      if (side == 1) fa *= 0.5;
      side = 1;
    }
  }
  return std::abs(fa) < std::abs(fb) ? a : b;
}

}  // namespace

RodContactModel::RodContactModel(const geometry::Wall* wall,
                                 const model::RodStatics* statics,
                                 const config::RodConfig& rod,
                                 const config::ModelEffects& effects)
    : wall_(wall),
      statics_(statics),
      length_(statics->length()),
      radius_(statics->tip_radius()),
      EI_(statics->EI()),
      EA_(16.0 * statics->EI() / (rod.diameter_m * rod.diameter_m)),
      p_cr_(kPi * kPi * statics->EI() / (4.0 * statics->length() * statics->length())),
      shaft_(effects.shaft_contact.enabled),
      friction_(effects.contact_friction.enabled),
      mu_(effects.contact_friction.enabled ? effects.contact_friction.value : 0.0),
      shaft_end_(statics->length() * 0.97 - statics->tip_radius()) {}

Eigen::Vector3d RodContactModel::TipPosition(const RodBase& base, double psi) const {
  return statics_->model().TipPositionFromA(model::RotZ(base.angle_W), base.p_WA, psi);
}

Eigen::Vector3d RodContactModel::TipPosition(const RodBase& base, double psi,
                                             double chi) const {
  if (chi == 0.0) return TipPosition(base, psi);
  return base.p_WA +
         model::RotZ(base.angle_W) * statics_->model().TipPositionInA(psi, chi);
}

double RodContactModel::TipResidual(const RodBase& base, double psi, double chi) const {
  return wall_->SignedDistance(TipPosition(base, psi, chi)) - radius_;
}

double RodContactModel::ShaftShape(double x, double a, double y_a) {
  return model::MeasurementModel::PointLoadCentreline(x, a, y_a);
}

double RodContactModel::LoadDeflectionForChord(double psi, double a) const {
  return length_ * std::tan(psi) * 2.0 * a / (3.0 * length_ - a);
}

Eigen::Vector3d RodContactModel::CentrelinePoint(const RodBase& base, double x, double a,
                                                 double y_a) const {
  const double y = ShaftShape(x, a, y_a);
  const double c = std::cos(base.angle_W), s = std::sin(base.angle_W);
  return base.p_WA + Eigen::Vector3d(c * x - s * y, s * x + c * y, 0);
}

bool RodContactModel::FirstShaftCrossing(const RodBase& base, double a, double y_a,
                                         double* x) const {
  // The sampled minimum (refined around the deepest sample) finds crossings
  // wider than the sample spacing and the current touch point.
  double lower = 0.0;
  if (MinClearance(base, a, y_a, x, -1e-9, &lower) < -1e-9) return true;
  if (lower > 0.0) return false;  // No point of the shaft can reach the wall.
  // Narrow features between samples: segments that the 1-Lipschitz bound
  // cannot clear are traced exactly, except where the rod already touches
  // (there the refined minimum above is the answer).
  Eigen::Vector3d prev = CentrelinePoint(base, 0.0, a, y_a);
  double d_prev = wall_->SignedDistance(prev);
  for (int j = 1; j <= kShaftSegments; ++j) {
    const double x0 = shaft_end_ * (j - 1) / kShaftSegments;
    const double x1 = shaft_end_ * j / kShaftSegments;
    const Eigen::Vector3d next = CentrelinePoint(base, x1, a, y_a);
    const double d_next = wall_->SignedDistance(next);
    double t = 0.0;
    if (d_prev + d_next <= (next - prev).norm() && d_prev > 1e-4 && d_next > 1e-4 &&
        wall_->FirstContactAlongSegment(prev, next, -1e-9, &t)) {
      *x = x0 + t * (x1 - x0);
      return true;
    }
    prev = next;
    d_prev = d_next;
  }
  return false;
}

double RodContactModel::MinClearance(const RodBase& base, double a, double y_a,
                                     double* x_min, double refine_below,
                                     double* lower_bound) const {
  auto d = [&](double x) {
    return wall_->SignedDistance(CentrelinePoint(base, x, a, y_a));
  };
  // Branch and bound: coarse points every kCoarse samples; the distance is
  // 1-Lipschitz in space and the centreline's arc is < 1.2 × its x-extent
  // (slope < 0.66), so between two coarse points it is at least
  // (d_k + d_k+1 − 1.2 Δx) / 2. Only intervals that may hold the minimum are
  // sampled finely.
  constexpr int kCoarse = 5;
  constexpr int kIntervals = kClearanceSamples / kCoarse;
  const double h = shaft_end_ / kClearanceSamples;
  std::array<double, kIntervals + 1> dc;
  for (int k = 0; k <= kIntervals; ++k) dc[k] = d(k * kCoarse * h);
  int best = kCoarse;
  double best_d = dc[1];
  for (int k = 2; k <= kIntervals; ++k)
    if (dc[k] < best_d) {
      best_d = dc[k];
      best = k * kCoarse;
    }
  std::array<std::pair<double, int>, kIntervals> order;
  for (int k = 0; k < kIntervals; ++k)
    order[k] = {0.5 * (dc[k] + dc[k + 1] - 1.2 * kCoarse * h), k};
  std::sort(order.begin(), order.end());
  double skipped = INFINITY;  // Lower bound over the intervals not sampled.
  for (const auto& [bound, k] : order) {
    if (bound >= best_d) {
      skipped = std::min(skipped, bound);
      break;
    }
    for (int i = 1; i < kCoarse; ++i) {
      const int j = k * kCoarse + i;
      const double dj = d(j * h);
      if (dj < best_d) {
        best_d = dj;
        best = j;
      }
    }
  }
  // Between fine samples the distance is at least best_d − 0.6 h: no
  // refinement needed when that is above refine_below.
  if (lower_bound) *lower_bound = std::min(skipped, best_d - 0.6 * h);
  if (best_d - 0.6 * h > refine_below) {
    *x_min = best * h;
    return best_d;
  }
  // Golden-section refinement between the neighbours.
  double lo = (best - 1) * h, hi = std::min(shaft_end_, (best + 1) * h);
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
  double d1 = d(x1), d2 = d(x2);
  for (int i = 0; i < 44 && hi - lo > 1e-10; ++i) {
    if (d1 < d2) {
      hi = x2;
      x2 = x1;
      d2 = d1;
      x1 = hi - g * (hi - lo);
      d1 = d(x1);
    } else {
      lo = x1;
      x1 = x2;
      d1 = d2;
      x2 = lo + g * (hi - lo);
      d2 = d(x2);
    }
  }
  const double xm = 0.5 * (lo + hi);
  const double dm = d(xm);
  if (dm < best_d) {
    *x_min = xm;
    return dm;
  }
  *x_min = best * h;
  return best_d;
}

bool RodContactModel::SolveShaft(const RodBase& base, double x_hit, double y0,
                                 RodContact* out) const {
  double a = std::clamp(x_hit, 0.02 * length_, shaft_end_);
  double y = y0;
  double x_min = a;
  const Eigen::Vector2d e_perp(-std::sin(base.angle_W), std::cos(base.angle_W));
  for (int outer = 0; outer < 12; ++outer) {
    auto g = [&](double ya) {
      double xm;
      return MinClearance(base, a, ya, &xm);
    };
    double ga = g(y);
    if (ga < 0) {
      // Push the rod out along the wall normal's side of y_A.
      Eigen::Vector3d n;
      wall_->SignedDistance(CentrelinePoint(base, a, a, y), nullptr, &n);
      const double dir = n.head<2>().dot(e_perp) >= 0 ? 1.0 : -1.0;
      double step = 1e-4, yb = y, gb = ga, ylo = y, glo = ga;
      for (int i = 0; i < 60 && gb < 0; ++i) {
        ylo = yb;
        glo = gb;
        yb += dir * step;
        step *= 1.6;
        if (std::abs(yb) > 0.5 * a) return false;
        gb = g(yb);
      }
      if (gb < 0) return false;
      // Regula falsi wants f(lo) < 0 <= f(hi); g grows from ylo to yb.
      y = RegulaFalsi(g, ylo, glo, yb, gb, 1e-10);
    }
    MinClearance(base, a, y, &x_min);
    if (std::abs(x_min - a) < 1e-7) break;
    const double a_new = std::clamp(x_min, 0.02 * length_, shaft_end_);
    y = ShaftShape(a_new, a, y);
    a = a_new;
  }
  out->kind = ContactKind::kShaft;
  out->chi = out->force_z = out->moment_x = out->moment_y = 0.0;  // Planar.
  out->load_distance = a;
  out->shaft_deflection = y;
  out->gamma = 3.0 * EI_ * y / (a * a);
  out->psi = std::atan2(ShaftShape(length_, a, y), length_);
  out->p_WT = TipPosition(base, out->psi);
  out->p_WC = CentrelinePoint(base, x_min, a, y);
  out->force_A = Eigen::Vector2d(0.0, out->gamma / a);
  out->stuck = false;
  return true;
}

bool RodContactModel::SolveTipPsi(const RodBase& base, double psi_start, double chi,
                                  double* psi) const {
  double a = psi_start;
  double fa = TipResidual(base, a, chi);
  const double h = 1e-5;
  const double slope =
      (TipResidual(base, a + h, chi) - TipResidual(base, a - h, chi)) / (2 * h);
  const double dir = slope >= 0 ? 1.0 : -1.0;
  double step = 0.002, b = a, fb = fa;
  if (fa >= 0) {
    // Already off the surface (χ moved the tip away from it): step back in
    // until the tip is in the wall, then bracket as below.
    for (int i = 0; i < 60 && fa >= 0; ++i) {
      b = a;
      fb = fa;
      a = a - dir * step;
      step *= 1.6;
      if (std::abs(a) > 1.4) return false;
      fa = TipResidual(base, a, chi);
    }
    if (fa >= 0) return false;
  }
  for (int i = 0; i < 60 && fb < 0; ++i) {
    a = b;
    fa = fb;
    b = b + dir * step;
    step *= 1.6;
    if (std::abs(b) > 1.4) return false;
    fb = TipResidual(base, b, chi);
  }
  if (fb < 0) return false;
  *psi = RegulaFalsi([&](double p) { return TipResidual(base, p, chi); }, a, fa, b, fb,
                     1e-10);
  return true;
}

bool RodContactModel::SolveTip(const RodBase& base, double psi_free,
                               RodContact* out) const {
  double psi = 0.0;
  if (!SolveTipPsi(base, psi_free, 0.0, &psi)) return false;
  // Out of the sweep plane: tan χ = tan ψ n_z / n_y at the tip (the header).
  const double ca = std::cos(base.angle_W), sa = std::sin(base.angle_W);
  auto normal_in_A = [&](const Eigen::Vector3d& p_WT) {
    Eigen::Vector3d n_W;
    wall_->SignedDistance(p_WT, nullptr, &n_W);
    return Eigen::Vector3d(ca * n_W.x() + sa * n_W.y(), -sa * n_W.x() + ca * n_W.y(),
                           n_W.z());
  };
  // A normal nearly along the rod (|n_y| small) would need an unbounded
  // bend: the out-of-plane part is capped at kMaxTiltRatio of the in-plane one.
  auto ratio = [&](double psi_c, double chi_c) {
    const Eigen::Vector3d n = normal_in_A(TipPosition(base, psi_c, chi_c));
    return std::abs(n.y()) > 1e-9
               ? std::clamp(n.z() / n.y(), -kMaxTiltRatio, kMaxTiltRatio)
               : 0.0;
  };
  const double psi_plane = psi;
  const double target0 = std::tan(psi) * ratio(psi, 0.0);
  double chi = 0.0;
  if (target0 != 0.0) {
    // g(χ) = d (tan χ − tan ψ(χ) ρ(χ)), ψ(χ) on the surface: negative at 0,
    // ≥ 0 at tan χ = d ρ_max |tan ψ| since |ρ| ≤ ρ_max (when ψ(χ) does not
    // grow past the plane's ψ; else χ stays there), so a root lies between. Where the
    // normal jumps (a concave crease of the mesh, the tip touching both
    // faces) the root is the crease.
    const double d = target0 > 0 ? 1.0 : -1.0;
    bool ok = true;
    auto g = [&](double c) {
      double p = psi_plane;
      if (!SolveTipPsi(base, psi_plane, c, &p)) ok = false;
      return d * (std::tan(c) - std::tan(p) * ratio(p, c));
    };
    const double hi = d * std::atan(kMaxTiltRatio * std::abs(std::tan(psi_plane)));
    const double g_hi = g(hi);
    if (!ok) return false;
    chi = g_hi <= 0 ? hi : RegulaFalsi(g, 0.0, -std::abs(target0), hi, g_hi, 1e-12);
    if (!ok || !SolveTipPsi(base, psi_plane, chi, &psi)) return false;
  }
  if (chi != 0.0) {
    out->kind = ContactKind::kTip;
    out->psi = psi;
    out->chi = chi;
    out->load_distance = length_;
    out->p_WT = TipPosition(base, psi, chi);
    Eigen::Vector3d c;
    wall_->SignedDistance(out->p_WT, &c);
    out->p_WC = c;
    // The rod's base moment for the bend β in the plane φ.
    const double tp = std::tan(psi), tc = std::tan(chi);
    const double beta = std::atan(std::hypot(tp, tc));
    const double moment = statics_->MomentFromDeflection(beta);
    const double phi = std::atan2(tc, tp);
    const Eigen::Vector3d M(0.0, -moment * std::sin(phi), moment * std::cos(phi));
    const Eigen::Vector3d p_AT = statics_->model().TipPositionInA(psi, chi);
    const Eigen::Vector3d e = p_AT.normalized();
    // The force: the across-chord load M × p / |p|² plus the axial load the
    // rigid chord carries, chosen (as in the plane) so that the force's
    // horizontal part is along the wall's; p × F = M either way. A wall met
    // nearly along the chord keeps the across-chord load.
    const Eigen::Vector3d n_A = normal_in_A(out->p_WT);
    const Eigen::Vector3d F_lat = M.cross(p_AT) / p_AT.squaredNorm();
    const double cross_e = e.x() * n_A.y() - e.y() * n_A.x();
    const double cross_f = F_lat.x() * n_A.y() - F_lat.y() * n_A.x();
    const double n_xy = n_A.head<2>().norm();
    const Eigen::Vector3d F = std::abs(cross_e) > 0.2 && n_xy > 0.5
                                  ? Eigen::Vector3d(F_lat - cross_f / cross_e * e)
                                  : F_lat;
    const Eigen::Vector3d M_F = p_AT.cross(F);
    out->gamma = M_F.z();
    out->moment_x = M_F.x();
    out->moment_y = M_F.y();
    out->force_A = F.head<2>();
    out->force_z = F.z();
    return true;
  }
  out->kind = ContactKind::kTip;
  out->psi = psi;
  out->gamma = statics_->MomentFromDeflection(psi);
  out->load_distance = length_;
  out->p_WT = TipPosition(base, psi);
  Eigen::Vector3d c, n_W;
  wall_->SignedDistance(out->p_WT, &c, &n_W);
  out->p_WC = c;
  // A frictionless wall pushes along its normal, scaled so that the force's
  // moment about the base is Γ; the rod carries the axial part in
  // compression. A wall met nearly along the chord would need an unbounded
  // force: there the across-chord load stands (the rod would slip or buckle).
  out->force_A = out->gamma / length_ * Eigen::Vector2d(-std::sin(psi), std::cos(psi));
  const Eigen::Vector2d n_A(ca * n_W.x() + sa * n_W.y(), -sa * n_W.x() + ca * n_W.y());
  const Eigen::Vector3d p_AT = statics_->TipPositionInA(psi);
  const double arm = p_AT.x() * n_A.y() - p_AT.y() * n_A.x();  // (p_AT × n_A)_z
  if (std::abs(arm) > 0.2 * length_ && n_A.norm() > 0.5)
    out->force_A = out->gamma / arm * n_A;
  return true;
}

void RodContactModel::EvaluateAnchor(const RodBase& base, const Eigen::Vector3d& anchor,
                                     double* psi, double* gamma, Eigen::Vector2d* force_A,
                                     double* normal, double* tangential,
                                     Eigen::Vector3d* t_W) const {
  const double c = std::cos(base.angle_W), s = std::sin(base.angle_W);
  const Eigen::Vector2d d = (anchor - base.p_WA).head<2>();
  const Eigen::Vector2d p_A(c * d.x() + s * d.y(), -s * d.x() + c * d.y());
  const double rho = p_A.norm();
  *psi = std::atan2(p_A.y(), p_A.x());
  *gamma = statics_->MomentFromDeflection(*psi);
  const double rho0 = statics_->TipPositionInA(*psi).head<2>().norm();
  // Beam-column: an axial force P magnifies the bend by 1/(1 − P/P_cr), so the
  // shortening s0 = 0.6 L sin²ψ grows to s0/(1 − P/P_cr)²; the chord-length
  // mismatch δ = s − s0 gives P = P_cr (1 − 1/√(1 + δ/s0)) (compression
  // positive, bounded by P_cr: the rod buckles rather than carry more). The
  // straight rod's own axial compliance L/EA is in series at small ψ.
  const double sn = std::sin(*psi);
  const double s0 = 0.6 * length_ * sn * sn + p_cr_ * length_ / EA_;
  const double delta = rho0 - rho;
  const double axial = p_cr_ * (1.0 - 1.0 / std::sqrt(std::max(1.0 + delta / s0, 1e-4)));
  const Eigen::Vector2d e_par = p_A / rho, e_perp(-e_par.y(), e_par.x());
  *force_A = (*gamma / rho) * e_perp - axial * e_par;
  Eigen::Vector3d n_W;
  wall_->SignedDistance(anchor, nullptr, &n_W);
  Eigen::Vector2d n_A(c * n_W.x() + s * n_W.y(), -s * n_W.x() + c * n_W.y());
  n_A.normalize();
  const Eigen::Vector2d t_A(-n_A.y(), n_A.x());
  *normal = force_A->dot(n_A);
  *tangential = force_A->dot(t_A);
  *t_W = Eigen::Vector3d(c * t_A.x() - s * t_A.y(), s * t_A.x() + c * t_A.y(), 0.0);
}

void RodContactModel::Friction(const RodBase& base, const Eigen::Vector3d& anchor0,
                               RodContact* out) const {
  auto project = [&](const Eigen::Vector3d& p) {
    Eigen::Vector3d c, n;
    wall_->SignedDistance(p, &c, &n);
    return Eigen::Vector3d(c + radius_ * n);
  };
  double psi, gamma, N, T;
  Eigen::Vector2d f;
  Eigen::Vector3d t_W;
  const Eigen::Vector3d anchor = project(anchor0);
  EvaluateAnchor(base, anchor, &psi, &gamma, &f, &N, &T, &t_W);
  Eigen::Vector3d p = anchor;
  bool stuck = true;
  if (N > 0 && std::abs(T) > mu_ * N) {
    // Slip against T until |T| = μ N.
    stuck = false;
    const double sigma = T > 0 ? 1.0 : -1.0;
    auto h = [&](double sl) {
      double ps, gs, Ns, Ts;
      Eigen::Vector2d fs;
      Eigen::Vector3d ts;
      EvaluateAnchor(base, project(anchor - sigma * sl * t_W), &ps, &gs, &fs, &Ns, &Ts,
                     &ts);
      return mu_ * Ns - sigma * Ts;  // < 0 while still beyond the cone.
    };
    double lo = 0.0, flo = mu_ * N - sigma * T, hi = 1e-5, fhi = h(hi);
    for (int i = 0; i < 60 && fhi < 0; ++i) {
      lo = hi;
      flo = fhi;
      hi *= 1.8;
      fhi = h(hi);
    }
    const double sl = fhi >= 0 ? RegulaFalsi(h, lo, flo, hi, fhi, 1e-12) : hi;
    p = project(anchor - sigma * sl * t_W);
    EvaluateAnchor(base, p, &psi, &gamma, &f, &N, &T, &t_W);
  }
  if (N < 0) {
    // The anchor would need the wall to pull: it lets go and the tip takes the
    // frictionless position (the free rod still crosses the wall).
    RodContact r = *out;
    if (SolveTip(base, out->psi, &r)) *out = r;
    out->stuck = false;
    return;
  }
  out->kind = ContactKind::kTip;
  out->chi = out->force_z = out->moment_x = out->moment_y = 0.0;  // Planar.
  out->psi = psi;
  out->gamma = gamma;
  out->load_distance = length_;
  out->p_WT = p;
  Eigen::Vector3d c;
  wall_->SignedDistance(p, &c);
  out->p_WC = c;
  out->force_A = f;
  out->stuck = stuck;
}

RodContact RodContactModel::Resolve(const RodBase& base, double psi_free,
                                    const RodContact& prev) const {
  RodContact r;
  r.kind = ContactKind::kFree;
  r.psi = psi_free;
  r.load_distance = length_;
  r.p_WT = TipPosition(base, psi_free);
  if (!wall_) return r;
  // Tip.
  if (TipResidual(base, psi_free) < 0) {
    RodContact tip = r;
    if (friction_ && prev.kind == ContactKind::kTip && !prev.unresolved) {
      Friction(base, prev.p_WT, &tip);
    } else if (!SolveTip(base, psi_free, &tip)) {
      tip.kind = ContactKind::kTip;
      tip.unresolved = true;
      tip.psi = prev.psi;
      tip.gamma = statics_->MomentFromDeflection(prev.psi);
      tip.p_WT = TipPosition(base, prev.psi);
      Eigen::Vector3d c;
      wall_->SignedDistance(tip.p_WT, &c);
      tip.p_WC = c;
      tip.force_A =
          tip.gamma / length_ * Eigen::Vector2d(-std::sin(prev.psi), std::cos(prev.psi));
    } else if (friction_) {
      Friction(base, tip.p_WT, &tip);  // First touch: anchored where it touched.
    }
    if (tip.kind != ContactKind::kFree) r = tip;
  }
  // Shaft: the free rod keeps the shape of its last shaft contact.
  if (shaft_) {
    const bool keep = prev.kind == ContactKind::kShaft && r.kind == ContactKind::kFree;
    const double a = keep ? prev.load_distance : length_;
    const double y_a = LoadDeflectionForChord(r.psi, a);
    double x_hit = 0.0;
    if (FirstShaftCrossing(base, a, y_a, &x_hit)) {
      RodContact s = r;
      s.unresolved = false;
      if (SolveShaft(base, x_hit, ShaftShape(x_hit, a, y_a), &s)) r = s;
    }
  }
  return r;
}

}  // namespace feeler::sim

// The analytic walls (plane, polyline, cylinder, corner, corrugated, step), the
// generic segment query, and MakeWall().
#include "feeler/geometry/wall.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <vector>

#include "feeler/config/resources.h"
#include "feeler/geometry/ply_io.h"

namespace feeler::geometry {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Below this distance (m) the normal is the surface normal rather than (p − c)/d.
constexpr double kOnSurface = 1e-9;
constexpr int kMaxSamplesPerDirection = 200000;

Eigen::Vector2d Left(const Eigen::Vector2d& e) { return Eigen::Vector2d(-e.y(), e.x()); }

// ------------------------------------------------------------------ 2-D path
// A simple path v_0 … v_{m−1} entered by a ray arriving along d_in at v_0 and
// left by a ray along d_out from v_{m−1}; the water is on its left. Exact signed
// distance with the closest feature's (pseudo-)normal.
struct Path2 {
  std::vector<Eigen::Vector2d> v;
  Eigen::Vector2d d_in = Eigen::Vector2d(1, 0);
  Eigen::Vector2d d_out = Eigen::Vector2d(1, 0);
  std::vector<Eigen::Vector2d> dir;  // dir[0] = d_in, dir[i] = segment i, dir[m] = d_out.

  void Finish() {
    const int m = static_cast<int>(v.size());
    dir.assign(m + 1, Eigen::Vector2d::Zero());
    dir[0] = d_in.normalized();
    for (int i = 1; i < m; ++i) dir[i] = (v[i] - v[i - 1]).normalized();
    dir[m] = d_out.normalized();
  }

  struct Result {
    double d;
    Eigen::Vector2d c, n;
  };

  Result Query(const Eigen::Vector2d& q) const {
    const int m = static_cast<int>(v.size());
    double best = std::numeric_limits<double>::infinity();
    Eigen::Vector2d c = v[0];
    int piece = -1, vertex = 0;  // piece >= 0: interior of that piece; else vertex.
    auto consider = [&](const Eigen::Vector2d& x, int pc, int vx) {
      const double d2 = (q - x).squaredNorm();
      if (d2 < best) {
        best = d2;
        c = x;
        piece = pc;
        vertex = vx;
      }
    };
    {
      const double tau = -(q - v[0]).dot(dir[0]);
      if (tau > 0)
        consider(v[0] - tau * dir[0], 0, 0);
      else
        consider(v[0], -1, 0);
    }
    for (int i = 1; i < m; ++i) {
      const Eigen::Vector2d e = v[i] - v[i - 1];
      const double t = (q - v[i - 1]).dot(e) / e.squaredNorm();
      if (t <= 0)
        consider(v[i - 1], -1, i - 1);
      else if (t >= 1)
        consider(v[i], -1, i);
      else
        consider(v[i - 1] + t * e, i, 0);
    }
    {
      const double tau = (q - v[m - 1]).dot(dir[m]);
      if (tau > 0)
        consider(v[m - 1] + tau * dir[m], m, 0);
      else
        consider(v[m - 1], -1, m - 1);
    }
    const Eigen::Vector2d pn =
        piece >= 0
            ? Left(dir[piece])
            : Eigen::Vector2d(Left(dir[vertex]) + Left(dir[vertex + 1])).normalized();
    const Eigen::Vector2d diff = q - c;
    const double d = diff.dot(pn) < 0 ? -std::sqrt(best) : std::sqrt(best);
    Result r{d, c, pn};
    if (std::abs(d) > kOnSurface) r.n = diff / d;
    return r;
  }
};

// Combines a 2-D signed distance in (x, y) with the slab z_min <= z <= z_max
// (the solid is the intersection of the 2-D solid's extrusion and the slab).
double ExtrudeInSlab(const Eigen::Vector3d& p, const Eigen::Vector2d& q, double d2,
                     const Eigen::Vector2d& c2, const Eigen::Vector2d& n2, double z_min,
                     double z_max, Eigen::Vector3d* closest, Eigen::Vector3d* normal) {
  const double z = p.z();
  const double dz = std::max(z_min - z, z - z_max);
  const double zc = std::clamp(z, z_min, z_max);
  const double zn = (z - z_min < z_max - z) ? -1.0 : 1.0;  // Nearer cap's normal.
  double d;
  if (d2 > 0 && dz > 0) {
    d = std::hypot(d2, dz);
    *closest = Eigen::Vector3d(c2.x(), c2.y(), zc);
  } else if (d2 > 0 || (d2 <= 0 && dz <= 0 && d2 >= dz)) {
    d = d2;
    *closest = Eigen::Vector3d(c2.x(), c2.y(), z);
    if (std::abs(d) <= kOnSurface) {
      *normal = Eigen::Vector3d(n2.x(), n2.y(), 0.0);
      return d;
    }
  } else {
    d = dz;
    *closest = dz > 0 ? Eigen::Vector3d(q.x(), q.y(), zc)
                      : Eigen::Vector3d(q.x(), q.y(), zn < 0 ? z_min : z_max);
    if (std::abs(d) <= kOnSurface) {
      *normal = Eigen::Vector3d(0, 0, zn);
      return d;
    }
  }
  *normal = (p - *closest) / d;
  return d;
}

// ------------------------------------------------------------------ meshing
// Adds the extrusion of a 2-D path (points in the (E1, E2) plane of a frame with
// origin o) along E3 over w in [w0, w1]: faces CCW seen from the path's left.
void ExtrudePath(const std::vector<Eigen::Vector2d>& path, bool closed,
                 const Eigen::Vector3d& o, const Eigen::Vector3d& e1,
                 const Eigen::Vector3d& e2, const Eigen::Vector3d& e3, double w0,
                 double w1, double max_edge, TriangleMesh* mesh) {
  const int np = static_cast<int>(path.size());
  const int nw = std::clamp(static_cast<int>(std::ceil((w1 - w0) / max_edge)), 1,
                            kMaxSamplesPerDirection);
  const int base = static_cast<int>(mesh->vertices.size());
  for (int i = 0; i < np; ++i) {
    for (int j = 0; j <= nw; ++j) {
      const double w = w0 + (w1 - w0) * j / nw;
      mesh->vertices.push_back(o + path[i].x() * e1 + path[i].y() * e2 + w * e3);
    }
  }
  const int segments = closed ? np : np - 1;
  for (int i = 0; i < segments; ++i) {
    const int i1 = (i + 1) % np;
    for (int j = 0; j < nw; ++j) {
      const int a = base + i * (nw + 1) + j, d = a + 1;
      const int b = base + i1 * (nw + 1) + j, c = b + 1;
      mesh->triangles.emplace_back(a, d, c);
      mesh->triangles.emplace_back(a, c, b);
    }
  }
}

// Points of a 2-D polyline with no edge longer than max_edge (ends kept).
std::vector<Eigen::Vector2d> Subdivide(const std::vector<Eigen::Vector2d>& pts,
                                       double max_edge) {
  std::vector<Eigen::Vector2d> out;
  if (pts.empty()) return out;
  out.push_back(pts[0]);
  for (size_t i = 1; i < pts.size(); ++i) {
    const double len = (pts[i] - pts[i - 1]).norm();
    if (len < 1e-12) continue;
    const int n = std::clamp(static_cast<int>(std::ceil(len / max_edge)), 1,
                             kMaxSamplesPerDirection);
    for (int k = 1; k <= n; ++k)
      out.push_back(pts[i - 1] + (pts[i] - pts[i - 1]) * k / n);
  }
  return out;
}

// Orthonormal frame (a, n, b = a × n) of a wall with the given normal and an
// along direction (made perpendicular to n).
void WallFrame(const Eigen::Vector3d& normal, const Eigen::Vector3d& along,
               Eigen::Vector3d* a, Eigen::Vector3d* n, Eigen::Vector3d* b) {
  *n = normal.normalized();
  *a = (along - along.dot(*n) * *n).normalized();
  *b = a->cross(*n);
}

// The horizontal tangent n × z of a plane (x projected if the plane is level).
Eigen::Vector3d PlaneAlong(const Eigen::Vector3d& n_unit) {
  const Eigen::Vector3d t = n_unit.cross(Eigen::Vector3d::UnitZ());
  if (t.norm() > 1e-6) return t.normalized();
  return Eigen::Vector3d::UnitX();
}

// ------------------------------------------------------------------ walls
class PlaneWall final : public Wall {
 public:
  PlaneWall(const PlaneWallConfig& c, const WallExtent& extent)
      : p0_W_(c.point_m), n_W_(c.normal.normalized()), extent_(extent) {}

  TriangleMesh ToMesh() const override {
    Eigen::Vector3d a, n, b;
    WallFrame(n_W_, PlaneAlong(n_W_), &a, &n, &b);
    TriangleMesh mesh;
    ExtrudePath(Subdivide({{extent_.along_m[0], 0.0}, {extent_.along_m[1], 0.0}},
                          extent_.max_edge_m),
                false, p0_W_, a, n, b, extent_.z_m[0] - p0_W_.z(),
                extent_.z_m[1] - p0_W_.z(), extent_.max_edge_m, &mesh);
    return mesh;
  }

 protected:
  double DoSignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                          Eigen::Vector3d* normal_W) const override {
    const double d = n_W_.dot(p_W - p0_W_);
    *closest_W = p_W - d * n_W_;
    *normal_W = n_W_;
    return d;
  }
  bool DoFirstContact(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W,
                      double clearance, double* t) const override {
    const double ga = n_W_.dot(a_W - p0_W_) - clearance;
    const double gb = n_W_.dot(b_W - p0_W_) - clearance;
    if (ga <= 0) {
      *t = 0.0;
      return true;
    }
    if (gb > 0) return false;
    *t = ga / (ga - gb);
    return true;
  }

 private:
  Eigen::Vector3d p0_W_, n_W_;
  WallExtent extent_;
};

// Vertical walls over a 2-D path in (x, y): polyline (bounded in z) and corner.
class PathWall final : public Wall {
 public:
  PathWall(Path2 path, bool bounded, double z_min, double z_max, TriangleMesh mesh)
      : path_(std::move(path)),
        bounded_(bounded),
        z_min_(z_min),
        z_max_(z_max),
        mesh_(std::move(mesh)) {
    path_.Finish();
  }
  TriangleMesh ToMesh() const override { return mesh_; }

 protected:
  double DoSignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                          Eigen::Vector3d* normal_W) const override {
    const Eigen::Vector2d q = p_W.head<2>();
    const Path2::Result r = path_.Query(q);
    if (!bounded_) {
      *closest_W = Eigen::Vector3d(r.c.x(), r.c.y(), p_W.z());
      *normal_W = Eigen::Vector3d(r.n.x(), r.n.y(), 0.0);
      return r.d;
    }
    return ExtrudeInSlab(p_W, q, r.d, r.c, r.n, z_min_, z_max_, closest_W, normal_W);
  }

 private:
  Path2 path_;
  bool bounded_;
  double z_min_, z_max_;
  TriangleMesh mesh_;
};

class CylinderWall final : public Wall {
 public:
  CylinderWall(const CylinderWallConfig& c, const WallExtent& extent)
      : c_W_(c.center_m),
        radius_(c.radius_m),
        z_min_(c.z_min_m),
        z_max_(c.z_max_m),
        extent_(extent) {}

  TriangleMesh ToMesh() const override {
    // Inscribed polygon with sagitta R (1 − cos(π/N)) <= tolerance.
    const double x = std::clamp(1.0 - extent_.tolerance_m / radius_, -1.0, 1.0);
    const int n = std::clamp(static_cast<int>(std::ceil(kPi / std::acos(x))), 16,
                             kMaxSamplesPerDirection);
    std::vector<Eigen::Vector2d> ring(n);
    for (int i = 0; i < n; ++i) {
      const double phi = -2.0 * kPi * i / n;  // Clockwise: the water (outside) is left.
      ring[i] = Eigen::Vector2d(radius_ * std::cos(phi), radius_ * std::sin(phi));
    }
    TriangleMesh mesh;
    const Eigen::Vector3d o(c_W_.x(), c_W_.y(), 0.0);
    ExtrudePath(ring, true, o, Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
                Eigen::Vector3d::UnitZ(), z_min_, z_max_, extent_.max_edge_m, &mesh);
    // Caps: fans around the centre (ring is clockwise seen from above).
    for (int cap = 0; cap < 2; ++cap) {
      const double z = cap == 0 ? z_max_ : z_min_;
      const int centre = static_cast<int>(mesh.vertices.size());
      mesh.vertices.emplace_back(c_W_.x(), c_W_.y(), z);
      for (int i = 0; i < n; ++i)
        mesh.vertices.emplace_back(c_W_.x() + ring[i].x(), c_W_.y() + ring[i].y(), z);
      for (int i = 0; i < n; ++i) {
        const int a = centre + 1 + i, b = centre + 1 + (i + 1) % n;
        if (cap == 0)
          mesh.triangles.emplace_back(centre, b, a);  // Up: counter-clockwise.
        else
          mesh.triangles.emplace_back(centre, a, b);
      }
    }
    return mesh;
  }

 protected:
  double DoSignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                          Eigen::Vector3d* normal_W) const override {
    const Eigen::Vector2d q = p_W.head<2>();
    const Eigen::Vector2d r = q - c_W_;
    const double len = r.norm();
    const Eigen::Vector2d u =
        len > 1e-15 ? Eigen::Vector2d(r / len) : Eigen::Vector2d(1, 0);
    return ExtrudeInSlab(p_W, q, len - radius_, c_W_ + radius_ * u, u, z_min_, z_max_,
                         closest_W, normal_W);
  }

  // Exact when the segment stays within the pillar's height and clearance >= 0
  // (then the contact set is the infinite cylinder of radius R + clearance).
  bool DoFirstContact(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W,
                      double clearance, double* t) const override {
    const auto in_slab = [&](double z) { return z >= z_min_ && z <= z_max_; };
    if (clearance < 0 || !in_slab(a_W.z()) || !in_slab(b_W.z()))
      return Wall::DoFirstContact(a_W, b_W, clearance, t);
    const Eigen::Vector2d f = a_W.head<2>() - c_W_;
    const Eigen::Vector2d e = (b_W - a_W).head<2>();
    const double rc = radius_ + clearance;
    const double c0 = f.squaredNorm() - rc * rc;
    if (c0 <= 0) {
      *t = 0.0;
      return true;
    }
    const double a2 = e.squaredNorm(), b1 = f.dot(e);
    if (a2 <= 0 || b1 >= 0) return false;  // Not moving closer.
    const double disc = b1 * b1 - a2 * c0;
    if (disc < 0) return false;
    // Smaller root of a2 t² + 2 b1 t + c0 = 0, in the cancellation-free form.
    const double root = c0 / (-b1 + std::sqrt(disc));
    if (root > 1.0) return false;
    *t = root;
    return true;
  }

 private:
  Eigen::Vector2d c_W_;
  double radius_, z_min_, z_max_;
  WallExtent extent_;
};

// n·(p − p0) = A sin(k s + φ), s = a·(p − p0).
class CorrugatedWall final : public Wall {
 public:
  CorrugatedWall(const CorrugatedWallConfig& c, const WallExtent& extent)
      : p0_W_(c.point_m),
        amplitude_(c.amplitude_m),
        k_(2.0 * kPi / c.wavelength_m),
        phase_(c.phase_rad),
        extent_(extent) {
    WallFrame(c.normal, c.along, &a_W_, &n_W_, &b_W_);
  }

  TriangleMesh ToMesh() const override {
    const double curvature = amplitude_ * k_ * k_;
    double h = std::min(extent_.max_edge_m, 2.0 * kPi / k_ / 8.0);
    // Linear interpolation error of the profile: h² max|f''| / 8 <= tolerance.
    if (curvature > 0) h = std::min(h, std::sqrt(8.0 * extent_.tolerance_m / curvature));
    const double s0 = extent_.along_m[0], s1 = extent_.along_m[1];
    const int n = std::clamp(static_cast<int>(std::ceil((s1 - s0) / h)), 1,
                             kMaxSamplesPerDirection);
    std::vector<Eigen::Vector2d> path(n + 1);
    for (int i = 0; i <= n; ++i) {
      const double s = s0 + (s1 - s0) * i / n;
      path[i] = Eigen::Vector2d(s, Profile(s));
    }
    TriangleMesh mesh;
    ExtrudePath(path, false, p0_W_, a_W_, n_W_, b_W_, extent_.z_m[0] - p0_W_.z(),
                extent_.z_m[1] - p0_W_.z(), extent_.max_edge_m, &mesh);
    return mesh;
  }

 protected:
  double DoSignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                          Eigen::Vector3d* normal_W) const override {
    const Eigen::Vector3d q = p_W - p0_W_;
    const double s = a_W_.dot(q), h = n_W_.dot(q), w = b_W_.dot(q);
    const double sigma = ClosestAbscissa(s, h);
    const double f = Profile(sigma);
    const double dist = std::hypot(sigma - s, f - h);
    const double d = h >= Profile(s) ? dist : -dist;
    *closest_W = p0_W_ + sigma * a_W_ + f * n_W_ + w * b_W_;
    if (std::abs(d) > kOnSurface) {
      *normal_W = (p_W - *closest_W) / d;
    } else {
      *normal_W = (n_W_ - Slope(sigma) * a_W_).normalized();
    }
    return d;
  }

 private:
  double Profile(double s) const { return amplitude_ * std::sin(k_ * s + phase_); }
  double Slope(double s) const { return amplitude_ * k_ * std::cos(k_ * s + phase_); }
  double G(double sigma, double s, double h) const {
    const double ds = sigma - s, dh = Profile(sigma) - h;
    return ds * ds + dh * dh;
  }
  double DG(double sigma, double s, double h) const {  // dG/dσ / 2.
    return (sigma - s) + (Profile(sigma) - h) * Slope(sigma);
  }
  // dG/dσ / 2 and its derivative d²G/dσ² / 2 = 1 + f'² + (f − h) f'', with
  // one sine and one cosine.
  void DG2(double sigma, double s, double h, double* dg, double* ddg) const {
    const double sn = std::sin(k_ * sigma + phase_), cs = std::cos(k_ * sigma + phase_);
    const double f = amplitude_ * sn, f1 = amplitude_ * k_ * cs,
                 f2 = -amplitude_ * k_ * k_ * sn;
    *dg = (sigma - s) + (f - h) * f1;
    *ddg = 1.0 + f1 * f1 + (f - h) * f2;
  }

  // The σ minimising (σ − s)² + (f(σ) − h)²: dense sampling of the interval that
  // can hold the minimum, then Newton's method on the derivative, safeguarded
  // by bisection, within the bracket around each sampled local minimum.
  double ClosestAbscissa(double s, double h) const {
    const double d0 = std::abs(h - Profile(s));  // Distance straight along n: a bound.
    double half = d0;
    const double gap = std::abs(h) - amplitude_;
    if (gap > 0) half = std::min(half, std::sqrt(std::max(0.0, d0 * d0 - gap * gap)));
    if (half <= 0) return s;
    const double wavelength = 2.0 * kPi / k_;
    const int n = std::clamp(
        static_cast<int>(std::ceil(2.0 * half / (wavelength / 64.0))), 8, 100000);
    const double step = 2.0 * half / n;
    double best_sigma = s, best_g = G(s, s, h);
    // Refine every sampled local minimum.
    double g_prev = G(s - half, s, h), g_cur = G(s - half + step, s, h);
    auto refine = [&](double lo, double hi) {
      double dlo = DG(lo, s, h), dhi = DG(hi, s, h);
      double x;
      if (dlo <= 0 && dhi >= 0) {
        x = 0.5 * (lo + hi);
        for (int it = 0; it < 100; ++it) {
          double dg, ddg;
          DG2(x, s, h, &dg, &ddg);
          if (dg <= 0)
            lo = x;
          else
            hi = x;
          double next = ddg > 0 ? x - dg / ddg : 0.5 * (lo + hi);
          if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
          const bool done = std::abs(next - x) <= 1e-15 * (1.0 + std::abs(x)) ||
                            hi - lo <= 1e-15 * (1.0 + std::abs(lo));
          x = next;
          if (done) break;
        }
      } else {
        x = 0.5 * (lo + hi);
      }
      const double g = G(x, s, h);
      if (g < best_g) {
        best_g = g;
        best_sigma = x;
      }
    };
    if (g_prev <= g_cur) refine(s - half, s - half + step);
    for (int i = 1; i < n; ++i) {
      const double g_next = G(s - half + (i + 1) * step, s, h);
      if (g_cur <= g_prev && g_cur <= g_next)
        refine(s - half + (i - 1) * step, s - half + (i + 1) * step);
      g_prev = g_cur;
      g_cur = g_next;
    }
    if (g_cur <= g_prev) refine(s + half - step, s + half);
    return best_sigma;
  }

  Eigen::Vector3d p0_W_, a_W_, n_W_, b_W_;
  double amplitude_, k_, phase_;
  WallExtent extent_;
};

// A plane with a step: the 2-D path (−∞, 0) → (s0, 0) → (s0, H) → (+∞, H) in
// (s, h) = (along, normal) coordinates, extruded along b = a × n.
class StepWall final : public Wall {
 public:
  StepWall(const StepWallConfig& c, const WallExtent& extent)
      : p0_W_(c.point_m), s0_(c.step_at_m), height_(c.height_m), extent_(extent) {
    WallFrame(c.normal, c.along, &a_W_, &n_W_, &b_W_);
    path_.v.emplace_back(s0_, 0.0);
    if (std::abs(height_) > 1e-12) path_.v.emplace_back(s0_, height_);
    path_.d_in = path_.d_out = Eigen::Vector2d(1, 0);
    path_.Finish();
  }

  TriangleMesh ToMesh() const override {
    const double s_lo = extent_.along_m[0], s_hi = extent_.along_m[1];
    std::vector<Eigen::Vector2d> pts;
    auto h_at = [&](double s) { return s >= s0_ ? height_ : 0.0; };
    pts.emplace_back(s_lo, h_at(s_lo));
    if (s_lo < s0_ && s0_ < s_hi) {
      pts.emplace_back(s0_, 0.0);
      pts.emplace_back(s0_, height_);
    }
    pts.emplace_back(s_hi, h_at(s_hi));
    TriangleMesh mesh;
    ExtrudePath(Subdivide(pts, extent_.max_edge_m), false, p0_W_, a_W_, n_W_, b_W_,
                extent_.z_m[0] - p0_W_.z(), extent_.z_m[1] - p0_W_.z(),
                extent_.max_edge_m, &mesh);
    return mesh;
  }

 protected:
  double DoSignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                          Eigen::Vector3d* normal_W) const override {
    const Eigen::Vector3d q = p_W - p0_W_;
    const double w = b_W_.dot(q);
    const Path2::Result r = path_.Query(Eigen::Vector2d(a_W_.dot(q), n_W_.dot(q)));
    *closest_W = p0_W_ + r.c.x() * a_W_ + r.c.y() * n_W_ + w * b_W_;
    *normal_W = r.n.x() * a_W_ + r.n.y() * n_W_;
    return r.d;
  }

 private:
  Eigen::Vector3d p0_W_, a_W_, n_W_, b_W_;
  double s0_, height_;
  WallExtent extent_;
  Path2 path_;
};

std::unique_ptr<Wall> MakePolyline(const PolylineWallConfig& c,
                                   const WallExtent& extent) {
  Path2 path;
  std::vector<Eigen::Vector2d> pts;
  for (int i = 0; i < c.vertices_m.rows(); ++i)
    pts.push_back(c.vertices_m.row(i).transpose());
  path.v = pts;
  const int m = static_cast<int>(pts.size());
  path.d_in = pts[1] - pts[0];
  path.d_out = pts[m - 1] - pts[m - 2];
  TriangleMesh mesh;
  ExtrudePath(Subdivide(pts, extent.max_edge_m), false, Eigen::Vector3d::Zero(),
              Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
              Eigen::Vector3d::UnitZ(), c.z_min_m, c.z_max_m, extent.max_edge_m, &mesh);
  return std::make_unique<PathWall>(std::move(path), true, c.z_min_m, c.z_max_m,
                                    std::move(mesh));
}

std::unique_ptr<Wall> MakeCorner(const CornerWallConfig& c, const WallExtent& extent) {
  const Eigen::Vector2d d1(std::cos(c.heading_1_rad), std::sin(c.heading_1_rad));
  const Eigen::Vector2d d2(std::cos(c.heading_2_rad), std::sin(c.heading_2_rad));
  Path2 path;  // In along wall 2 towards the edge, out along wall 1: water left.
  path.v = {c.vertex_m};
  path.d_in = -d2;
  path.d_out = d1;
  // Arc length s from the vertex: s < 0 on wall 2, s > 0 on wall 1.
  auto at = [&](double s) -> Eigen::Vector2d {
    return s <= 0 ? Eigen::Vector2d(c.vertex_m - s * d2)
                  : Eigen::Vector2d(c.vertex_m + s * d1);
  };
  const double s_lo = extent.along_m[0], s_hi = extent.along_m[1];
  std::vector<Eigen::Vector2d> pts = {at(s_lo)};
  if (s_lo < 0 && s_hi > 0) pts.push_back(c.vertex_m);
  pts.push_back(at(s_hi));
  TriangleMesh mesh;
  ExtrudePath(Subdivide(pts, extent.max_edge_m), false, Eigen::Vector3d::Zero(),
              Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(),
              Eigen::Vector3d::UnitZ(), extent.z_m[0], extent.z_m[1], extent.max_edge_m,
              &mesh);
  return std::make_unique<PathWall>(std::move(path), false, 0.0, 0.0, std::move(mesh));
}

std::unique_ptr<Wall> MakeMeshWall(const MeshWallConfig& c, const std::string& base_dir,
                                   std::string* error) {
  const std::string path = FindWallFile(c.file, base_dir);
  if (path.empty()) {
    *error = "mesh.file: cannot find '" + c.file + "' (looked in '" +
             (base_dir.empty() ? std::string(".") : base_dir) + "' and data/walls/)";
    return nullptr;
  }
  TriangleMesh mesh;
  if (!ReadPly(path, &mesh, error)) return nullptr;
  const Eigen::Matrix3d R_WF =
      Eigen::AngleAxisd(c.transform.yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  for (Eigen::Vector3d& v : mesh.vertices) v = R_WF * v + c.transform.translation_m;
  std::string why;
  std::unique_ptr<MeshWall> wall = MeshWall::Create(std::move(mesh), &why);
  if (!wall) {
    *error = path + ": " + why;
    return nullptr;
  }
  return wall;
}

}  // namespace

double Wall::SignedDistance(const Eigen::Vector3d& p_W, Eigen::Vector3d* closest_W,
                            Eigen::Vector3d* normal_W) const {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (!p_W.allFinite()) {
    if (closest_W) closest_W->setConstant(nan);
    if (normal_W) normal_W->setConstant(nan);
    return nan;
  }
  Eigen::Vector3d c, n;
  const double d = DoSignedDistance(p_W, &c, &n);
  if (closest_W) *closest_W = c;
  if (normal_W) *normal_W = n;
  return d;
}

bool Wall::FirstContactAlongSegment(const Eigen::Vector3d& a_W,
                                    const Eigen::Vector3d& b_W, double clearance,
                                    double* t) const {
  if (!a_W.allFinite() || !b_W.allFinite() || !std::isfinite(clearance) || !t)
    return false;
  return DoFirstContact(a_W, b_W, clearance, t);
}

bool Wall::DoFirstContact(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W,
                          double clearance, double* t) const {
  // Sphere tracing: g(t) = SignedDistance − clearance is 1-Lipschitz in the
  // distance travelled, so a step of g cannot cross the contact set. Near it the
  // step is at least kMinStep; a crossing within the last step is bisected.
  constexpr double kMinStep = 1e-5;      // m.
  constexpr double kResolution = 1e-10;  // m, bisection width.
  Eigen::Vector3d c, n;
  auto g = [&](double s) {
    return DoSignedDistance(a_W + s * (b_W - a_W), &c, &n) - clearance;
  };
  double g_lo = g(0.0);
  if (g_lo <= 0) {
    *t = 0.0;
    return true;
  }
  const double length = (b_W - a_W).norm();
  if (length <= 0) return false;
  double lo = 0.0;
  for (int iter = 0; iter < 10000000; ++iter) {
    const double hi = std::min(1.0, lo + std::max(g_lo, kMinStep) / length);
    const double g_hi = g(hi);
    if (g_hi <= 0) {
      double l = lo, h = hi;
      while ((h - l) * length > kResolution) {
        const double mid = 0.5 * (l + h);
        if (g(mid) <= 0)
          h = mid;
        else
          l = mid;
      }
      *t = h;
      return true;
    }
    if (hi >= 1.0) return false;
    lo = hi;
    g_lo = g_hi;
  }
  return false;
}

std::string FindWallFile(const std::string& file, const std::string& base_dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (file.empty()) return {};
  const fs::path f(file);
  if (f.is_absolute()) return fs::exists(f, ec) ? file : std::string();
  const fs::path local = base_dir.empty() ? f : fs::path(base_dir) / f;
  if (fs::is_regular_file(local, ec)) return local.string();
  return config::FindDataFile((fs::path("walls") / f).string());
}

std::unique_ptr<Wall> MakeWall(const WallConfig& config, const std::string& base_dir,
                               std::string* error) {
  std::string why;
  if (!config.IsValid(&why)) {
    *error = "wall: " + why;
    return nullptr;
  }
  const std::string& type = config.type;
  if (type == "plane") return std::make_unique<PlaneWall>(config.plane, config.extent);
  if (type == "polyline") return MakePolyline(config.polyline, config.extent);
  if (type == "cylinder")
    return std::make_unique<CylinderWall>(config.cylinder, config.extent);
  if (type == "corner") return MakeCorner(config.corner, config.extent);
  if (type == "corrugated")
    return std::make_unique<CorrugatedWall>(config.corrugated, config.extent);
  if (type == "step") return std::make_unique<StepWall>(config.step, config.extent);
  if (type == "mesh") return MakeMeshWall(config.mesh, base_dir, error);
  *error = "wall: type: unknown type '" + type + "'";
  return nullptr;
}

}  // namespace feeler::geometry

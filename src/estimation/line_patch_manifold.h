// The manifold of a line patch's normal whose turn about its line of
// contacts is held (BatchSmoother::Options::Contact::hold_line_patch_turn).
// Ceres stays out of the public headers: this one is included by the
// smoother and its tests only.
#pragma once

#include <ceres/manifold.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace feeler::estimation::internal {

// Options::Contact::hold_line_patch_turn: the normal of a patch touched
// along one line (its contacts spread along u in the plane) turns only about
// a = n₀ × u, the in-plane axis across that line, so that the tilt that sets
// the plane's slope along the line (δn along u: a contact at s along the line
// moves by s δ) stays free, and the turn about the line itself (δn along a:
// a contact at b across the line moves by b δ, b within the tips' scatter)
// is held at its start. x stays a unit vector orthogonal to a:
//   Plus(x, δ) = cos δ x + sin δ (a × x)   (a · x = 0),
//   Minus(y, x) = atan2(a · (x × y), x · y).
class LinePatchNormalManifold : public ceres::Manifold {
 public:
  explicit LinePatchNormalManifold(const Eigen::Vector3d& axis) : a_(axis.normalized()) {}
  int AmbientSize() const override { return 3; }
  int TangentSize() const override { return 1; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    const Eigen::Map<const Eigen::Vector3d> v(x);
    Eigen::Map<Eigen::Vector3d> out(x_plus_delta);
    out = std::cos(delta[0]) * v + std::sin(delta[0]) * a_.cross(v);
    return true;
  }
  bool PlusJacobian(const double* x, double* jacobian) const override {
    Eigen::Map<Eigen::Vector3d> j(jacobian);
    j = a_.cross(Eigen::Map<const Eigen::Vector3d>(x));
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    const Eigen::Map<const Eigen::Vector3d> vy(y), vx(x);
    y_minus_x[0] = std::atan2(a_.dot(vx.cross(vy)), vx.dot(vy));
    return true;
  }
  bool MinusJacobian(const double* x, double* jacobian) const override {
    // At y = x: d atan2(a · (x × y), x · y) / dy = (a × x)ᵀ.
    Eigen::Map<Eigen::Vector3d> j(jacobian);
    j = a_.cross(Eigen::Map<const Eigen::Vector3d>(x));
    return true;
  }
  const Eigen::Vector3d& axis() const { return a_; }

 private:
  Eigen::Vector3d a_;
};

}  // namespace feeler::estimation::internal

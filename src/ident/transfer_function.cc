#include "feeler/ident/transfer_function.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace feeler::ident {

std::vector<std::complex<double>> PolynomialRoots(const Eigen::VectorXd& c) {
  int first = 0;
  while (first < c.size() && c[first] == 0.0) ++first;
  const int n = static_cast<int>(c.size()) - first - 1;  // degree
  std::vector<std::complex<double>> roots;
  if (n <= 0) return roots;
  // Companion matrix of the monic polynomial xⁿ + (c1/c0) xⁿ⁻¹ + … .
  Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(n, n);
  for (int k = 0; k < n; ++k) companion(0, k) = -c[first + 1 + k] / c[first];
  for (int k = 1; k < n; ++k) companion(k, k - 1) = 1.0;
  Eigen::EigenSolver<Eigen::MatrixXd> solver(companion, /*computeEigenvectors=*/false);
  for (int k = 0; k < n; ++k) roots.push_back(solver.eigenvalues()[k]);
  std::sort(roots.begin(), roots.end(),
            [](const std::complex<double>& a, const std::complex<double>& b) {
              if (std::abs(a) != std::abs(b)) return std::abs(a) < std::abs(b);
              return a.imag() < b.imag();
            });
  return roots;
}

Eigen::VectorXd PolynomialFromRoots(const std::vector<std::complex<double>>& roots) {
  std::vector<std::complex<double>> p{1.0};
  for (const auto& r : roots) {
    std::vector<std::complex<double>> q(p.size() + 1, 0.0);
    for (size_t k = 0; k < p.size(); ++k) {
      q[k] += p[k];
      q[k + 1] -= r * p[k];
    }
    p = q;
  }
  Eigen::VectorXd out(p.size());
  for (size_t k = 0; k < p.size(); ++k) out[k] = p[k].real();
  return out;
}

std::vector<Mode> ModesFromPoles(const std::vector<std::complex<double>>& poles) {
  std::vector<Mode> modes;
  for (const auto& p : poles) {
    const double mag = std::abs(p);
    if (!(mag > 0.0) || p.imag() <= 1e-9 * mag) continue;
    Mode m;
    m.natural_frequency_rad_s = mag;
    m.damping_ratio = -p.real() / mag;
    m.pole = p;
    modes.push_back(m);
  }
  std::sort(modes.begin(), modes.end(), [](const Mode& a, const Mode& b) {
    return a.natural_frequency_rad_s < b.natural_frequency_rad_s;
  });
  return modes;
}

bool TransferFunction::IsValid(std::string* error) const {
  auto fail = [&](const std::string& msg) {
    if (error) *error = "TransferFunction: " + msg;
    return false;
  };
  if (numerator.size() == 0 || denominator.size() == 0)
    return fail("empty numerator or denominator");
  if (!numerator.allFinite() || !denominator.allFinite())
    return fail("non-finite coefficient");
  if (denominator[0] == 0.0) return fail("leading denominator coefficient is zero");
  if (numerator.size() > denominator.size())
    return fail("improper: numerator order " + std::to_string(numerator_order()) +
                " > denominator order " + std::to_string(denominator_order()));
  return true;
}

namespace {
std::complex<double> Horner(const Eigen::VectorXd& c, std::complex<double> s) {
  std::complex<double> acc = 0.0;
  for (int k = 0; k < c.size(); ++k) acc = acc * s + c[k];
  return acc;
}
}  // namespace

std::complex<double> TransferFunction::EvaluateAt(std::complex<double> s) const {
  return Horner(numerator, s) / Horner(denominator, s);
}

std::complex<double> TransferFunction::Evaluate(double omega_rad_s) const {
  return EvaluateAt(std::complex<double>(0.0, omega_rad_s));
}

std::vector<std::complex<double>> TransferFunction::Poles() const {
  return PolynomialRoots(denominator);
}
std::vector<std::complex<double>> TransferFunction::Zeros() const {
  return PolynomialRoots(numerator);
}
std::vector<Mode> TransferFunction::Modes() const { return ModesFromPoles(Poles()); }

double TransferFunction::DcGain() const {
  const double d0 = denominator.size() ? denominator[denominator.size() - 1] : 0.0;
  const double n0 = numerator.size() ? numerator[numerator.size() - 1] : 0.0;
  return n0 / d0;
}

namespace {

// RK4 on the controllable canonical form of `tf` from zero state at t_s[0].
// input(k, t) is the input at time t inside the interval (t_s[k−1], t_s[k]];
// output_input(k) the input used for the feedthrough at t_s[k].
template <typename Input, typename OutputInput>
std::vector<double> Integrate(const TransferFunction& tf, const std::vector<double>& t_s,
                              double max_step_s, Input input, OutputInput output_input) {
  if (!tf.IsValid(nullptr) || t_s.empty() || !(max_step_s > 0.0)) return {};
  const int n = tf.denominator_order();
  // Monic denominator s^n + a1 s^(n-1) + … + an, numerator padded to n+1.
  const Eigen::VectorXd a = tf.denominator / tf.denominator[0];
  Eigen::VectorXd b = Eigen::VectorXd::Zero(n + 1);
  b.tail(tf.numerator.size()) = tf.numerator / tf.denominator[0];
  const double d = b[0];  // direct feedthrough
  // x = (z, z', …, z^(n−1)), z^(n) = u − Σ a_{n−i} z^(i), y = Σ (b_{n−i} − d a_{n−i})
  // z^(i) + d u.
  Eigen::VectorXd c_out(n);
  for (int i = 0; i < n; ++i) c_out[i] = b[n - i] - d * a[n - i];
  auto deriv = [&](const Eigen::VectorXd& x, double u) {
    Eigen::VectorXd dx(n);
    for (int i = 0; i + 1 < n; ++i) dx[i] = x[i + 1];
    double top = u;
    for (int i = 0; i < n; ++i) top -= a[n - i] * x[i];
    dx[n - 1] = top;
    return dx;
  };
  std::vector<double> y(t_s.size(), 0.0);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  for (size_t k = 0; k < t_s.size(); ++k) {
    if (k > 0 && n > 0) {
      const double t = t_s[k - 1];
      if (t_s[k] < t) return {};
      const int steps = static_cast<int>(std::ceil((t_s[k] - t) / max_step_s));
      const double h = steps > 0 ? (t_s[k] - t) / steps : 0.0;
      for (int s = 0; s < steps; ++s) {
        const double t0 = t + s * h;
        const double u0 = input(k, t0), um = input(k, t0 + 0.5 * h),
                     u1 = input(k, t0 + h);
        const Eigen::VectorXd k1 = deriv(x, u0);
        const Eigen::VectorXd k2 = deriv(x + 0.5 * h * k1, um);
        const Eigen::VectorXd k3 = deriv(x + 0.5 * h * k2, um);
        const Eigen::VectorXd k4 = deriv(x + h * k3, u1);
        x += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      }
    } else if (k > 0 && t_s[k] < t_s[k - 1]) {
      return {};
    }
    y[k] = (n > 0 ? c_out.dot(x) : 0.0) + d * output_input(k);
  }
  return y;
}

}  // namespace

std::vector<double> TransferFunction::Simulate(
    const std::function<double(double)>& u_of_t, const std::vector<double>& t_s,
    double max_step_s) const {
  return Integrate(
      *this, t_s, max_step_s, [&](size_t, double t) { return u_of_t(t); },
      [&](size_t k) { return u_of_t(t_s[k]); });
}

std::vector<double> TransferFunction::SimulateHeld(const std::vector<double>& t_s,
                                                   const std::vector<double>& u_held,
                                                   double max_step_s) const {
  if (u_held.size() != t_s.size()) return {};
  return Integrate(
      *this, t_s, max_step_s, [&](size_t k, double) { return u_held[k - 1]; },
      [&](size_t k) { return u_held[k]; });
}

}  // namespace feeler::ident

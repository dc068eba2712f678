// Continuous-time rational transfer functions H(s) = N(s)/D(s): evaluation on
// the imaginary axis, poles, zeros, modal parameters and simulation. The
// identification module (tf_fit.h, identify.h) returns its models as this
// type; tests and users simulate them to check a fit in the time domain.
//
// Polynomials are stored highest power first (MATLAB's convention): the motor
// model of SYSTEM.md §5, G(s) = (−8.13 s + 1597)/(s² + 68.11 s + 1597), is
// numerator = [−8.13, 1597], denominator = [1, 68.11, 1597].
#pragma once

#include <Eigen/Core>
#include <complex>
#include <functional>
#include <string>
#include <vector>

namespace feeler::ident {

// Roots of the polynomial c[0] xⁿ + … + c[n] (highest power first), by the
// eigenvalues of the companion matrix. Leading coefficients that are exactly
// zero are dropped (roots at infinity are not reported). A constant or empty
// polynomial has no roots. Sorted by increasing |root|, then by imaginary part.
std::vector<std::complex<double>> PolynomialRoots(const Eigen::VectorXd& c);

// Real polynomial (highest power first) with the given roots; complex roots
// must come in conjugate pairs (the imaginary part of the product is dropped).
Eigen::VectorXd PolynomialFromRoots(const std::vector<std::complex<double>>& roots);

// One resonance: a complex-conjugate pole pair s = −ζω_n ± jω_n√(1−ζ²).
struct Mode {
  double natural_frequency_rad_s = 0.0;  ///< ω_n = |s|.
  double damping_ratio = 0.0;            ///< ζ = −Re(s)/|s| (negative: unstable).
  std::complex<double> pole;             ///< The pole with positive imaginary part.
};

// H(s) = N(s)/D(s) with s in rad/s.
struct TransferFunction {
  Eigen::VectorXd numerator;    ///< N, highest power first.
  Eigen::VectorXd denominator;  ///< D, highest power first (monic after fits).

  int numerator_order() const { return static_cast<int>(numerator.size()) - 1; }
  int denominator_order() const { return static_cast<int>(denominator.size()) - 1; }

  // Both polynomials non-empty and finite, D's leading coefficient non-zero,
  // numerator order ≤ denominator order (proper).
  bool IsValid(std::string* error) const;

  // H(jω); ω in rad/s.
  std::complex<double> Evaluate(double omega_rad_s) const;
  // H(s) at any complex s.
  std::complex<double> EvaluateAt(std::complex<double> s) const;

  std::vector<std::complex<double>> Poles() const;
  std::vector<std::complex<double>> Zeros() const;
  // Complex pole pairs (Im > 0 representative), sorted by ω_n. Poles whose
  // imaginary part is below 1e-9·|s| count as real and are not modes.
  std::vector<Mode> Modes() const;
  // H(0); infinite if D(0) = 0.
  double DcGain() const;

  // Time response from zero initial state at t_s[0] to the input u(t) (a
  // function of time in seconds, evaluated between samples too), by RK4 on the
  // controllable canonical state-space form with steps of at most max_step_s
  // (each stamp is a step boundary). For inputs with jumps use SimulateHeld.
  // t_s must be non-decreasing. Requires IsValid(); returns an empty vector
  // otherwise.
  std::vector<double> Simulate(const std::function<double(double)>& u_of_t,
                               const std::vector<double>& t_s,
                               double max_step_s = 1e-4) const;
  // Response to a piecewise-constant input: u = u_held[k] on [t_s[k], t_s[k+1])
  // (a zero-order hold, like the servo holding its target). Exact up to RK4
  // error; the output at t_s[k] uses u_held[k] for the feedthrough. Returns
  // an empty vector if sizes differ or as Simulate().
  std::vector<double> SimulateHeld(const std::vector<double>& t_s,
                                   const std::vector<double>& u_held,
                                   double max_step_s = 1e-4) const;
};

// Modes of an arbitrary pole set (as TransferFunction::Modes()).
std::vector<Mode> ModesFromPoles(const std::vector<std::complex<double>>& poles);

}  // namespace feeler::ident

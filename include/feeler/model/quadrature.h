// Gauss–Legendre quadrature nodes and weights, for the drag and modal
// integrals along the rod.
#pragma once

namespace feeler::model {

/// Maximum number of points GaussLegendre accepts.
inline constexpr int kMaxGaussPoints = 64;

/// Fills nodes[n] and weights[n] with the n-point Gauss–Legendre rule on
/// [−1, 1] (exact for polynomials of degree 2n − 1), nodes ascending; Newton
/// on the Legendre polynomial to machine precision. Aborts unless
/// 1 <= n <= kMaxGaussPoints (programmer error).
void GaussLegendre(int n, double* nodes, double* weights);

}  // namespace feeler::model

// The scalar part of a value that is either a double or an automatic
// differentiation type (ceres::Jet, possibly nested), for the branches of a
// templated model: a table segment, a contact kind. Found without a Ceres
// include: a Jet's scalar part is its member `a`.
#pragma once

namespace feeler::model {

/// x itself.
inline double ScalarPart(double x) { return x; }

/// The scalar part of a Jet-like x (its member `a`, recursively for nested
/// Jets).
template <typename T>
double ScalarPart(const T& x) {
  return ScalarPart(x.a);
}

}  // namespace feeler::model

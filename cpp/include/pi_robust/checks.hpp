#pragma once
// Argument checks of the configuration calls (constructors and setters, never the per-sample
// path): they throw std::invalid_argument with a message that names the argument.

#include <Eigen/Core>

#include <cmath>
#include <stdexcept>
#include <string>

namespace pi_robust::detail {

/// Throws unless every entry of `m` is finite; the message names `what` and the first bad entry.
template <class Derived>
void require_finite(const Eigen::DenseBase<Derived>& m, const char* what) {
  for (Eigen::Index j = 0; j < m.cols(); ++j)
    for (Eigen::Index i = 0; i < m.rows(); ++i) {
      const double x = m.derived().coeff(i, j);
      if (std::isfinite(x)) continue;
      const std::string at = m.cols() == 1 ? std::to_string(i) : "(" + std::to_string(i) + ", " + std::to_string(j) + ")";
      throw std::invalid_argument(std::string(what) + " must be finite; entry " + at + " is " + std::to_string(x));
    }
}

/// A sample time is NaN (not known) or finite and > 0.
inline void require_sample_time(double ts) {
  if (std::isnan(ts) || (ts > 0.0 && std::isfinite(ts))) return;
  throw std::invalid_argument("sample_time must be finite and > 0 (or NaN: not known), got " + std::to_string(ts));
}

/// The checks of a set_discretization call: Phi, g_v, g_y finite, the sample time as above.
template <class M, class V>
void require_discretization(const M& phi, const V& gv, const V& gy, double sample_time) {
  require_finite(phi, "phi");
  require_finite(gv, "gv");
  require_finite(gy, "gy");
  require_sample_time(sample_time);
}

}  // namespace pi_robust::detail

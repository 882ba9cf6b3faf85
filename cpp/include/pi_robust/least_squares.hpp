#pragma once
// The least-squares solution of a small system of fixed size whose matrix has (generically) full
// column rank, by Householder reflections written out over plain loops: what a generated model's
// disturbance estimate (eta = M(x) E d, section 4.2) solves at every logged step. Eigen's
// complete orthogonal decomposition of the same 1 x 1 to 3 x 3 matrices costs about 7 s of
// compile time per translation unit that uses it (measured on a 3-state model, g++ 12 -O2); this
// costs next to nothing, and for a matrix of full column rank its solution is the same one
// (there is exactly one), to rounding.

#include <Eigen/Core>

#include <cmath>

namespace pi_robust {

/// x minimizing |A x - b| for A with R >= C rows. A column that is numerically dependent on the
/// ones before it (the norm of what the reflections leave of it at most 1e-12 times the largest
/// column norm of A) gets x_k = 0 and is skipped: the basic solution there, where a rank-revealing
/// decomposition would give the minimum-norm one (a generated model uses this only where its
/// matrix has full column rank at generic states; at a state where it drops rank, the estimate
/// stays finite). Allocates nothing, throws nothing.
template <int R, int C>
Eigen::Matrix<double, C, 1> least_squares(Eigen::Matrix<double, R, C> a, Eigen::Matrix<double, R, 1> b) noexcept {
  static_assert(R >= C && C >= 1, "least_squares: needs at least as many rows as columns, and one column");
  double scale = 0.0;
  for (int k = 0; k < C; ++k) {
    double s = 0.0;
    for (int i = 0; i < R; ++i) s += a(i, k) * a(i, k);
    scale = std::fmax(scale, std::sqrt(s));
  }
  const double tol = 1e-12 * scale;
  Eigen::Matrix<double, C, 1> diag;
  Eigen::Matrix<int, C, 1> row;  // the pivot row of column k, or -1 for a skipped column
  int p = 0;
  for (int k = 0; k < C; ++k) {
    row(k) = -1;
    diag(k) = 0.0;
    if (p >= R) continue;
    double s = 0.0;
    for (int i = p; i < R; ++i) s += a(i, k) * a(i, k);
    const double norm = std::sqrt(s);
    if (!(norm > tol)) continue;
    const double alpha = a(p, k) > 0.0 ? -norm : norm;
    a(p, k) -= alpha;  // v = a(p:, k) - alpha e_p, in place
    double vv = 0.0;
    for (int i = p; i < R; ++i) vv += a(i, k) * a(i, k);
    for (int j = k + 1; j < C; ++j) {
      double dot = 0.0;
      for (int i = p; i < R; ++i) dot += a(i, k) * a(i, j);
      const double f = 2.0 * dot / vv;
      for (int i = p; i < R; ++i) a(i, j) -= f * a(i, k);
    }
    double dot = 0.0;
    for (int i = p; i < R; ++i) dot += a(i, k) * b(i);
    const double f = 2.0 * dot / vv;
    for (int i = p; i < R; ++i) b(i) -= f * a(i, k);
    diag(k) = alpha;
    row(k) = p++;
  }
  Eigen::Matrix<double, C, 1> x;
  for (int k = C - 1; k >= 0; --k) {
    if (row(k) < 0) {
      x(k) = 0.0;
      continue;
    }
    double s = b(row(k));
    for (int j = k + 1; j < C; ++j) s -= a(row(k), j) * x(j);
    x(k) = s / diag(k);
  }
  return x;
}

}  // namespace pi_robust

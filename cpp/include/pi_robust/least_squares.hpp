#pragma once
// The least-squares solution of a small system of fixed size whose matrix has (generically) full
// column rank, and the minimum-norm solution of one of full row rank, by Householder reflections
// written out over plain loops: what a generated model's
// disturbance estimate (eta = M(x) E d, section 4.2) solves at every logged step. Eigen's
// complete orthogonal decomposition of the same 1 x 1 to 3 x 3 matrices costs about 7 s of
// compile time per translation unit that uses it (measured on a 3-state model, g++ 12 -O2); this
// costs next to nothing, and for a matrix of full column (row) rank its solution is the same one
// (the least-squares, the minimum-norm solution: there is exactly one), to rounding.

#include <Eigen/Core>

#include <cmath>

namespace pi_robust {

namespace detail {
/// Householder triangularization of the first C columns of `a` (R rows), each reflection also
/// applied to the columns after them (N >= C: a right-hand side appended as column C is reduced
/// with them). A column whose remainder has a norm of at most 1e-12 times the largest column norm
/// of the first C is skipped: row(k) = -1. Otherwise row(k) is its pivot row, diag(k) the diagonal
/// entry of R there, vv(k) = |v|^2 of its reflection, whose v is left in a(row(k):, k).
template <int R, int C, int N>
void householder_columns(Eigen::Matrix<double, R, N>& a, Eigen::Matrix<double, C, 1>& diag,
                         Eigen::Matrix<double, C, 1>& vv, Eigen::Matrix<int, C, 1>& row) noexcept {
  static_assert(N >= C, "householder_columns: the columns to triangularize are the first C of N");
  // The entries through a plain pointer and the storage's own strides, not Eigen's a(i, j): with
  // a(i, j), g++ 12.2 at -O3 with Eigen's assertions off (NDEBUG: the generated models' batch
  // parts) dropped the reflection of the right-hand side of the 1 x 1 case (least_squares<1, 1>
  // returned -b / a; correct at -O2, at -O3 with -fno-tree-vrp or with assertions on). Found
  // 2026-12-24 as a sign flip of a DC motor's d^ between simulate and simulate_batch;
  // tests/test_codegen.py checks the solves at the batch parts' own flags.
  double* const data = a.data();
  const Eigen::Index rs = a.rowStride(), cs = a.colStride();
  auto at = [&](int i, int j) -> double& { return data[i * rs + j * cs]; };
  double scale = 0.0;
  for (int k = 0; k < C; ++k) {
    double s = 0.0;
    for (int i = 0; i < R; ++i) s += at(i, k) * at(i, k);
    scale = std::fmax(scale, std::sqrt(s));
  }
  const double tol = 1e-12 * scale;
  int p = 0;
  for (int k = 0; k < C; ++k) {
    row(k) = -1;
    diag(k) = vv(k) = 0.0;
    if (p >= R) continue;
    double s = 0.0;
    for (int i = p; i < R; ++i) s += at(i, k) * at(i, k);
    const double norm = std::sqrt(s);
    if (!(norm > tol)) continue;
    const double alpha = at(p, k) > 0.0 ? -norm : norm;
    at(p, k) -= alpha;  // v = a(p:, k) - alpha e_p, in place
    double v2 = 0.0;
    for (int i = p; i < R; ++i) v2 += at(i, k) * at(i, k);
    for (int j = k + 1; j < N; ++j) {
      double dot = 0.0;
      for (int i = p; i < R; ++i) dot += at(i, k) * at(i, j);
      const double f = 2.0 * dot / v2;
      for (int i = p; i < R; ++i) at(i, j) -= f * at(i, k);
    }
    diag(k) = alpha;
    vv(k) = v2;
    row(k) = p++;
  }
}
}  // namespace detail

/// x minimizing |A x - b| for A with R >= C rows. A column that is numerically dependent on the
/// ones before it (the norm of what the reflections leave of it at most 1e-12 times the largest
/// column norm of A) gets x_k = 0 and is skipped: the basic solution there, where a rank-revealing
/// decomposition would give the minimum-norm one (a generated model uses this only where its
/// matrix has full column rank at generic states; at a state where it drops rank, the estimate
/// stays finite). Allocates nothing, throws nothing.
template <int R, int C>
Eigen::Matrix<double, C, 1> least_squares(const Eigen::Matrix<double, R, C>& a,
                                          const Eigen::Matrix<double, R, 1>& b) noexcept {
  static_assert(R >= C && C >= 1, "least_squares: needs at least as many rows as columns, and one column");
  Eigen::Matrix<double, R, C + 1> ab;  // b reduced with the columns, as column C
  ab.template leftCols<C>() = a;
  ab.col(C) = b;
  Eigen::Matrix<double, C, 1> diag, vv;
  Eigen::Matrix<int, C, 1> row;  // the pivot row of column k, or -1 for a skipped column
  detail::householder_columns<R, C, C + 1>(ab, diag, vv, row);
  Eigen::Matrix<double, C, 1> x;
  for (int k = C - 1; k >= 0; --k) {
    if (row(k) < 0) {
      x(k) = 0.0;
      continue;
    }
    double s = ab(row(k), C);
    for (int j = k + 1; j < C; ++j) s -= ab(row(k), j) * x(j);
    x(k) = s / diag(k);
  }
  return x;
}

/// The minimum-norm solution of A x = b for A with R <= C rows of full row rank (a generated model
/// with more disturbances than observers): x = Q y, with A^T = Q R by the same Householder
/// reflections and R^T y = b. An equation that is numerically dependent on the ones before it is
/// dropped (its y_k = 0), so the result stays finite where A drops rank. Allocates nothing, throws
/// nothing.
template <int R, int C>
Eigen::Matrix<double, C, 1> min_norm_solve(const Eigen::Matrix<double, R, C>& a,
                                           const Eigen::Matrix<double, R, 1>& b) noexcept {
  static_assert(C >= R && R >= 1, "min_norm_solve: needs at most as many rows as columns, and one row");
  Eigen::Matrix<double, C, R> t = a.transpose();
  Eigen::Matrix<double, R, 1> diag, vv;
  Eigen::Matrix<int, R, 1> row;  // the pivot row of column k of A^T, or -1 for a dropped equation
  detail::householder_columns<C, R, R>(t, diag, vv, row);
  // R^T y = b, forward; y sits at the pivot rows of z = [y; 0]
  Eigen::Matrix<double, C, 1> z = Eigen::Matrix<double, C, 1>::Zero();
  for (int k = 0; k < R; ++k) {
    if (row(k) < 0) continue;
    double s = b(k);
    for (int j = 0; j < k; ++j)
      if (row(j) >= 0) s -= t(row(j), k) * z(row(j));
    z(row(k)) = s / diag(k);
  }
  // x = Q z = H_0 H_1 ... z: the reflections in reverse order
  for (int k = R - 1; k >= 0; --k) {
    if (row(k) < 0) continue;
    double dot = 0.0;
    for (int i = row(k); i < C; ++i) dot += t(i, k) * z(i);
    const double f = 2.0 * dot / vv(k);
    for (int i = row(k); i < C; ++i) z(i) -= f * t(i, k);
  }
  return z;
}

}  // namespace pi_robust

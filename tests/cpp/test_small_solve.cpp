// detail::solve_partial_pivot<N> (the law's division by Gamma) against Eigen's PartialPivLU, and
// least_squares<R, C> and min_norm_solve<R, C> (the generated models' disturbance estimate)
// against the normal equations.

#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/least_squares.hpp>

#include <Eigen/LU>

#include <cmath>
#include <random>
#include <utility>

#include "test_support.hpp"

namespace {

using namespace pi_robust_test;

// The references: Eigen's PartialPivLU at dynamic size, so one instantiation of it serves every
// size below (fixed-size PartialPivLU and inverse() compile anew for each size: 2.5 s of g++ -O1
// apiece; this file took 24.5 s at -O1 and 41.5 s under the sanitizers with them); one factorization
// gives the solution, the condition number and the pivots.
struct Reference {
  Eigen::VectorXd x;   ///< the solution of A x = b
  double condition;    ///< ||A|| ||A^-1|| (Frobenius norms)
  double pivot_ratio;  ///< the pivots' smallest over largest magnitude
};
Reference lu_reference(const Eigen::MatrixXd& a, const Eigen::VectorXd& b) {
  const Eigen::PartialPivLU<Eigen::MatrixXd> lu(a);
  const Eigen::VectorXd pivots = lu.matrixLU().diagonal().cwiseAbs();
  return {lu.solve(b), a.norm() * lu.inverse().norm(), pivots.minCoeff() / pivots.maxCoeff()};
}

/// A random R x C system: A and b with standard normal entries.
template <int R, int C>
std::pair<Eigen::Matrix<double, R, C>, Eigen::Matrix<double, R, 1>> random_system(std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  Eigen::Matrix<double, R, C> a;
  Eigen::Matrix<double, R, 1> b;
  for (int i = 0; i < R; ++i) {
    b(i) = gauss(rng);
    for (int j = 0; j < C; ++j) a(i, j) = gauss(rng);
  }
  return {a, b};
}

template <int N>
void check_solve(std::mt19937_64& rng) {
  using M = Eigen::Matrix<double, N, N>;
  using V = Eigen::Matrix<double, N, 1>;
  for (int trial = 0; trial < 200; ++trial) {
    auto [a, b] = random_system<N, N>(rng);
    if (trial % 4 == 0) a.diagonal() *= 1e-3;  // forces row exchanges
    const Reference ref = lu_reference(a, b);
    V u = b;
    const double ratio = pi_robust::detail::solve_partial_pivot<N>(a, u);
    PR_CHECK_NEAR((u - ref.x).norm() / ref.x.norm(), 0.0, 1e-14 * ref.condition);
    PR_CHECK_NEAR((a * u - b).norm() / (a.norm() * u.norm() + b.norm()), 0.0, 1e-14);
    PR_CHECK_NEAR(ratio, ref.pivot_ratio, 1e-12 * ref.pivot_ratio);
  }
  // a zero column: no pivot, ratio 0
  M singular = M::Identity();
  singular.col(N - 1).setZero();
  V u = V::Ones();
  PR_CHECK(pi_robust::detail::solve_partial_pivot<N>(singular, u) == 0.0);
  // a permutation matrix needs the exchanges to be solved at all
  M perm = M::Zero();
  for (int i = 0; i < N; ++i) perm(i, (i + 1) % N) = 1.0;
  V rhs;
  for (int i = 0; i < N; ++i) rhs(i) = i + 1.0;
  u = rhs;
  PR_CHECK(pi_robust::detail::solve_partial_pivot<N>(perm, u) == 1.0);
  PR_CHECK_NEAR((perm * u - rhs).norm(), 0.0, 1e-15);
}

/// least_squares<R, C> on random matrices of full column rank: the solution of the normal
/// equations A^T A x = A^T b (solved by LU, an independent computation), and the residual
/// orthogonal to the columns; with a column twice another, that column gets 0 and the others
/// the least-squares solution without it.
template <int R, int C>
void check_least_squares(std::mt19937_64& rng) {
  using A = Eigen::Matrix<double, R, C>;
  using B = Eigen::Matrix<double, R, 1>;
  using X = Eigen::Matrix<double, C, 1>;
  for (int trial = 0; trial < 100; ++trial) {
    auto [a, b] = random_system<R, C>(rng);
    const X x = pi_robust::least_squares<R, C>(a, b);
    const Eigen::MatrixXd normal = a.transpose() * a;
    const Reference ref = lu_reference(normal, a.transpose() * b);
    PR_CHECK_NEAR((x - ref.x).norm() / ref.x.norm(), 0.0, 1e-14 * ref.condition);
    PR_CHECK_NEAR((a.transpose() * (a * x - b)).norm() / (a.norm() * b.norm()), 0.0, 1e-13);
  }
  if constexpr (C >= 2) {
    auto [a, b] = random_system<R, C>(rng);
    a.col(1) = 2.0 * a.col(0);  // column 1 depends on column 0
    const X x = pi_robust::least_squares<R, C>(a, b);
    PR_CHECK(x(1) == 0.0);
    Eigen::Matrix<double, R, C - 1> kept;
    kept.col(0) = a.col(0);
    for (int j = 2; j < C; ++j) kept.col(j - 1) = a.col(j);
    const Eigen::MatrixXd normal = kept.transpose() * kept;
    const Eigen::VectorXd reduced = lu_reference(normal, kept.transpose() * b).x;
    PR_CHECK_NEAR(x(0), reduced(0), 1e-10);
    for (int j = 2; j < C; ++j) PR_CHECK_NEAR(x(j), reduced(j - 1), 1e-10);
  }
  // a zero matrix: every column skipped, x = 0 (finite)
  PR_CHECK((pi_robust::least_squares<R, C>(A::Zero(), B::Ones()).array() == 0.0).all());
}

/// min_norm_solve<R, C> on random matrices of full row rank: A^T (A A^T)^-1 b (solved by LU, an
/// independent computation): it solves A x = b and is the shortest solution; with an equation
/// twice another (and b consistent), that equation is dropped and the solution is the same.
template <int R, int C>
void check_min_norm(std::mt19937_64& rng) {
  using A = Eigen::Matrix<double, R, C>;
  using B = Eigen::Matrix<double, R, 1>;
  using X = Eigen::Matrix<double, C, 1>;
  for (int trial = 0; trial < 100; ++trial) {
    auto [a, b] = random_system<R, C>(rng);
    const X x = pi_robust::min_norm_solve<R, C>(a, b);
    const Eigen::MatrixXd gram = a * a.transpose();
    const Reference ref = lu_reference(gram, b);
    const Eigen::VectorXd expected = a.transpose() * ref.x;
    PR_CHECK_NEAR((x - expected).norm() / expected.norm(), 0.0, 1e-14 * ref.condition);
    PR_CHECK_NEAR((a * x - b).norm() / (a.norm() * x.norm() + b.norm()), 0.0, 1e-14 * ref.condition);
  }
  if constexpr (R >= 2) {
    auto [a, b] = random_system<R, C>(rng);
    a.row(1) = 2.0 * a.row(0);
    b(1) = 2.0 * b(0);  // consistent
    const X x = pi_robust::min_norm_solve<R, C>(a, b);
    PR_CHECK_NEAR((a * x - b).norm(), 0.0, 1e-10);
    PR_CHECK(x.allFinite());
  }
  PR_CHECK((pi_robust::min_norm_solve<R, C>(A::Zero(), B::Ones()).array() == 0.0).all());
}

}  // namespace

int main() {
  std::mt19937_64 rng(7);
  check_solve<1>(rng);
  check_solve<2>(rng);
  check_solve<3>(rng);
  check_solve<5>(rng);
  check_least_squares<1, 1>(rng);
  check_least_squares<3, 3>(rng);
  check_least_squares<5, 3>(rng);
  check_least_squares<4, 2>(rng);
  check_min_norm<1, 1>(rng);
  check_min_norm<4, 5>(rng);
  check_min_norm<2, 5>(rng);
  return pi_robust_test::finish("test_small_solve");
}

// detail::solve_partial_pivot<N> (the law's division by Gamma) against Eigen's PartialPivLU.

#include <pi_robust/io_linearizing_controller.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <random>

#include "test_support.hpp"

namespace {

using namespace pi_robust_test;

template <int N>
void check_solve(std::mt19937_64& rng) {
  using M = Eigen::Matrix<double, N, N>;
  using V = Eigen::Matrix<double, N, 1>;
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    M a;
    V b;
    for (int i = 0; i < N; ++i) {
      b(i) = gauss(rng);
      for (int j = 0; j < N; ++j) a(i, j) = gauss(rng);
    }
    if (trial % 4 == 0) a.diagonal() *= 1e-3;  // forces row exchanges
    const Eigen::PartialPivLU<M> lu(a);
    const V expected = lu.solve(b);
    double lo = std::abs(lu.matrixLU()(0, 0)), hi = lo;
    for (int i = 1; i < N; ++i) {
      lo = std::min(lo, std::abs(lu.matrixLU()(i, i)));
      hi = std::max(hi, std::abs(lu.matrixLU()(i, i)));
    }
    V u = b;
    const double ratio = pi_robust::detail::solve_partial_pivot<N>(a, u);
    const double cond = a.norm() * a.inverse().norm();
    PR_CHECK_NEAR((u - expected).norm() / expected.norm(), 0.0, 1e-14 * cond);
    PR_CHECK_NEAR((a * u - b).norm() / (a.norm() * u.norm() + b.norm()), 0.0, 1e-14);
    PR_CHECK_NEAR(ratio, lo / hi, 1e-12 * (lo / hi));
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

}  // namespace

int main() {
  std::mt19937_64 rng(7);
  check_solve<1>(rng);
  check_solve<2>(rng);
  check_solve<3>(rng);
  check_solve<5>(rng);
  return pi_robust_test::finish("test_small_solve");
}

// Rk4: fourth-order convergence (error ratio 2^4 when the step halves) on x' = -x and on a
// harmonic oscillator, and exactness for a right-hand side that is a cubic in t (RK4 reduces to
// Simpson's rule there, which integrates cubics exactly) -- with a quartic as the negative
// control that shows the exactness check can fail.

#include <pi_robust/rk4.hpp>

#include <cmath>

#include "test_support.hpp"

namespace {

template <int N, class F>
Eigen::Matrix<double, N, 1> integrate(F f, Eigen::Matrix<double, N, 1> x, double t_final, int steps) {
  pi_robust::Rk4<N> rk4(x.size());
  const double h = t_final / steps;
  for (int i = 0; i < steps; ++i) rk4.step(f, i * h, h, x);
  return x;
}

void decay_order() {
  auto f = [](double, const Eigen::Matrix<double, 1, 1>& x, Eigen::Matrix<double, 1, 1>& dx) { dx = -x; };
  const Eigen::Matrix<double, 1, 1> x0 = Eigen::Matrix<double, 1, 1>::Constant(1.0);
  double previous = 0.0;
  for (int steps : {8, 16, 32, 64}) {
    const double err = std::abs(integrate<1>(f, x0, 1.0, steps)(0) - std::exp(-1.0));
    if (previous > 0.0) {
      const double ratio = previous / err;
      PR_CHECK(ratio > 14.0 && ratio < 18.0);
      std::printf("x' = -x: steps %3d  error %.3e  ratio %.3f\n", steps, err, ratio);
    }
    previous = err;
  }
  // One step from 1 with h: the Taylor polynomial of exp(-h) to degree 4, exactly.
  const double h = 0.3;
  const double one_step = integrate<1>(f, x0, h, 1)(0);
  PR_CHECK_NEAR(one_step, 1.0 - h + h * h / 2 - h * h * h / 6 + h * h * h * h / 24, 1e-15);
}

void oscillator_order() {
  const double w = 3.0;
  using V = Eigen::Vector2d;
  auto f = [w](double, const V& x, V& dx) {
    dx(0) = x(1);
    dx(1) = -w * w * x(0);
  };
  const V x0(1.0, 0.5);
  const V exact(std::cos(w) + 0.5 / w * std::sin(w), -w * std::sin(w) + 0.5 * std::cos(w));
  double previous = 0.0;
  for (int steps : {16, 32, 64, 128}) {
    const double err = (integrate<2>(f, x0, 1.0, steps) - exact).norm();
    if (previous > 0.0) {
      const double ratio = previous / err;
      PR_CHECK(ratio > 14.0 && ratio < 18.0);
      std::printf("oscillator: steps %3d  error %.3e  ratio %.3f\n", steps, err, ratio);
    }
    previous = err;
  }
  // The dynamic-size workspace gives the same numbers as the fixed-size one.
  auto fd = [w](double, const Eigen::VectorXd& x, Eigen::VectorXd& dx) {
    dx(0) = x(1);
    dx(1) = -w * w * x(0);
  };
  const Eigen::VectorXd xd = integrate<Eigen::Dynamic>(fd, Eigen::VectorXd(x0), 1.0, 32);
  PR_CHECK_MAT_NEAR(xd, integrate<2>(f, x0, 1.0, 32), 0.0);
}

void polynomial_exactness() {
  const double a = 0.7, b = -1.3, c = 2.1, d = 0.9;  // x' = a + b t + c t^2 + d t^3
  auto cubic = [&](double t, const Eigen::Matrix<double, 1, 1>&, Eigen::Matrix<double, 1, 1>& dx) {
    dx(0) = a + t * (b + t * (c + t * d));
  };
  auto exact_cubic = [&](double t) { return t * (a + t * (b / 2 + t * (c / 3 + t * d / 4))); };
  const Eigen::Matrix<double, 1, 1> x0 = Eigen::Matrix<double, 1, 1>::Constant(0.25);
  for (int steps : {1, 3, 7}) {
    const double t_final = 1.7;
    const double got = integrate<1>(cubic, x0, t_final, steps)(0);
    PR_CHECK_NEAR(got, 0.25 + exact_cubic(t_final), 1e-14 * (1.0 + std::abs(got)));
  }
  // x' = t^3 from 0 to 1 in one step: 1/4 exactly.
  auto t3 = [](double t, const Eigen::Matrix<double, 1, 1>&, Eigen::Matrix<double, 1, 1>& dx) { dx(0) = t * t * t; };
  PR_CHECK_NEAR(integrate<1>(t3, Eigen::Matrix<double, 1, 1>::Zero(), 1.0, 1)(0), 0.25, 1e-16);
  // Negative control: x' = t^4 is not integrated exactly (Simpson's error -h^5/2880 f'''' per
  // step): one step over [0, 1] gives 1/4 + ... = 5/24 instead of 1/5.
  auto t4 = [](double t, const Eigen::Matrix<double, 1, 1>&, Eigen::Matrix<double, 1, 1>& dx) { dx(0) = t * t * t * t; };
  const double quartic = integrate<1>(t4, Eigen::Matrix<double, 1, 1>::Zero(), 1.0, 1)(0);
  PR_CHECK_NEAR(quartic, 5.0 / 24.0, 1e-15);
  PR_CHECK(std::abs(quartic - 0.2) > 1e-3);
}

}  // namespace

int main() {
  decay_order();
  oscillator_order();
  polynomial_exactness();
  return pi_robust_test::finish("test_rk4");
}

// ThreeMassChain (eq. 23-27): the dynamics against the spring-force form of eq. 23 and against
// values computed by hand (exact rationals, sympy) at a known state; alpha and Gamma against the
// same hand values and against the time derivatives of the outputs along the nominal dynamics
// (y1'' and y2'''' by nested finite differences along the vector field), and the disturbance
// map of section 4.2 as the inverse of the lumped disturbances.

#include <pi_robust/models/three_mass_chain.hpp>

#include <cmath>
#include <functional>
#include <limits>
#include <stdexcept>

#include "test_support.hpp"

namespace {

using pi_robust::ThreeMassChain;
using State = ThreeMassChain::State;
using Input = ThreeMassChain::Input;
using Dist = ThreeMassChain::Disturbance;

/// eq. 23 written with the spring force F(s) = k s + kp s^3 of each of the three springs.
State spring_form(double m, double k, double kp, const State& x, const Input& u, const Dist& d) {
  auto F = [&](double s) { return k * s + kp * s * s * s; };
  State dx;
  dx.head<3>() = x.tail<3>();
  dx(3) = (-F(x(0)) + F(x(1) - x(0)) + u(0) + d(0)) / m;
  dx(4) = (-F(x(1) - x(0)) + F(x(2) - x(1)) + u(1) + d(1)) / m;
  dx(5) = (-F(x(2) - x(1)) + d(2)) / m;
  return dx;
}

/// d/ds h(x + s F(x)) at s = 0 (the Lie derivative along F), five-point stencil, step chosen so
/// that the displacement is `delta`.
double lie(const std::function<double(const State&)>& h, const std::function<State(const State&)>& F,
           const State& x, double delta) {
  const State f = F(x);
  const double s = delta / f.norm();
  auto at = [&](double c) { return h(x + c * s * f); };
  return (at(-2) - 8 * at(-1) + 8 * at(1) - at(2)) / (12 * s);
}

void hand_values() {
  const ThreeMassChain model;  // m = 0.5, k = 217, kp = 63.5
  PR_CHECK_NEAR(model.m(), 0.5, 0.0);
  PR_CHECK_NEAR(model.k(), 217.0, 0.0);
  PR_CHECK_NEAR(model.kp(), 63.5, 0.0);
  State x;
  x << 0.1, -0.2, 0.3, 0.5, -0.4, 0.2;
  // Exact rational values (sympy, the formulas of docs/paper_notes.rst): dynamics at u = (1.5, -2),
  // d = (0.3, 0.7, -1.1); alpha, Gamma at the same state.
  const Input u(1.5, -2.0);
  const Dist d(0.3, 0.7, -1.1);
  State dx;
  model.dynamics(x, u, d, dx);
  State expected;
  expected << 0.5, -0.4, 0.2, -173.556, 363.904, -235.075;
  PR_CHECK_MAT_NEAR(dx, expected, 1e-12);

  ThreeMassChain::Position f;
  model.nominal_drift(x, f);
  PR_CHECK_MAT_NEAR(f, Eigen::Vector3d(-177.156, 366.504, -232.875), 1e-12);
  ThreeMassChain::Position a;
  model.nominal_acceleration(x, u, a);
  PR_CHECK_MAT_NEAR(a, Eigen::Vector3d(-177.156 + 3.0, 366.504 - 4.0, -232.875), 1e-12);

  ThreeMassChain::Output alpha;
  ThreeMassChain::Decoupling gamma;
  model.linearization(x, alpha, gamma);
  PR_CHECK_NEAR(alpha(0), -44289.0 / 250.0, 1e-12);
  PR_CHECK_NEAR(alpha(1), 1268336703.0 / 4000.0, 1e-9);  // 317084.17575
  PR_CHECK_NEAR(gamma(0, 0), 2.0, 0.0);
  PR_CHECK_NEAR(gamma(0, 1), 0.0, 0.0);
  PR_CHECK_NEAR(gamma(1, 0), 0.0, 0.0);
  PR_CHECK_NEAR(gamma(1, 1), 2117.0 / 2.0, 1e-12);  // (k + 3 kp (x2 - x3)^2) / m^2
}

void against_spring_form() {
  for (double m : {0.5, 1.3}) {
    for (double kp : {63.5, 0.0, 7.0}) {
      const double k = m == 0.5 ? 217.0 : 100.0;
      const ThreeMassChain model(m, k, kp);
      for (int trial = 0; trial < 20; ++trial) {
        const State x = pi_robust_test::random_vector(6);
        const Input u = pi_robust_test::random_vector(2, -10, 10);
        const Dist d = pi_robust_test::random_vector(3, -10, 10);
        State dx;
        model.dynamics(x, u, d, dx);
        const State ref = spring_form(m, k, kp, x, u, d);
        PR_CHECK_MAT_NEAR(dx, ref, 1e-12 * (1.0 + ref.cwiseAbs().maxCoeff()));
        ThreeMassChain::Position a;
        model.nominal_acceleration(x, u, a);
        PR_CHECK_MAT_NEAR(a, spring_form(m, k, kp, x, u, Dist::Zero()).tail<3>(), 1e-12 * (1.0 + ref.cwiseAbs().maxCoeff()));
        ThreeMassChain::Output alpha;
        ThreeMassChain::Decoupling gamma;
        model.linearization(x, alpha, gamma);
        const double d23 = x(1) - x(2);
        PR_CHECK_NEAR(gamma(0, 0), 1.0 / m, 1e-15);
        PR_CHECK_NEAR(gamma(1, 1), (k + 3 * kp * d23 * d23) / (m * m), 1e-12 * gamma(1, 1));
        PR_CHECK(gamma(0, 1) == 0.0 && gamma(1, 0) == 0.0);
      }
    }
  }
}

/// alpha + Gamma u against the output derivatives along the nominal dynamics with u held:
/// y1'' = alpha_1 + Gamma_11 u1 (exact), y2'''' = alpha_2 + Gamma_22 u2 (nested differences).
/// Dropping any term of alpha_2 (the smallest, 6 kp (x2-x3)(x2'-x3')^2 / m, is ~5e-4 of it at
/// these states) would exceed the tolerance.
void against_derivatives() {
  const ThreeMassChain model;
  for (int trial = 0; trial < 10; ++trial) {
    State x = pi_robust_test::random_vector(6, -0.5, 0.5);
    if (trial == 0) x << 0.1, -0.2, 0.3, 0.5, -0.4, 0.2;
    ThreeMassChain::Output alpha;
    ThreeMassChain::Decoupling gamma;
    model.linearization(x, alpha, gamma);
    const double small_term = 6.0 * model.kp() / model.m() * (x(1) - x(2)) * std::pow(x(4) - x(5), 2);
    for (const Input& u : {Input(0.0, 0.0), Input(3.0, -7.0), Input(-20.0, 40.0)}) {
      auto F = [&](const State& s) {
        State ds;
        model.dynamics(s, u, Dist::Zero(), ds);
        return ds;
      };
      const double y1dd = F(x)(3);
      PR_CHECK_NEAR(y1dd, alpha(0) + gamma(0, 0) * u(0), 1e-12 * (1.0 + std::abs(y1dd)));
      auto y2dd = [&](const State& s) { return F(s)(5); };                    // x3'' = f3
      auto y2ddd = [&](const State& s) { return lie(y2dd, F, s, 1e-3); };      // x3'''
      const double y2dddd = lie(y2ddd, F, x, 1e-2);                           // x3''''
      const double model_value = alpha(1) + gamma(1, 1) * u(1);
      const double tol = 1e-6 * std::abs(model_value) + 1e-6;
      PR_CHECK_NEAR(model_value, y2dddd, tol);
      if (trial == 0) PR_CHECK(std::abs(small_term) > 10 * tol);  // the check can see that term
    }
  }
}

/// Section 4.2: for constant d the lumped disturbances are eta1 = d1/m, eta2 = Gamma_22 (d2 - d3)
/// (the difference of y2'''' with and without d), eta3 = d2/m; disturbance_estimate inverts them.
void disturbance_map() {
  const ThreeMassChain model;
  for (int trial = 0; trial < 5; ++trial) {
    const State x = pi_robust_test::random_vector(6, -0.5, 0.5);
    const Dist d = pi_robust_test::random_vector(3, -20, 20);
    const Input u = pi_robust_test::random_vector(2, -5, 5);
    auto F = [&](const Dist& dist) {
      return [&model, &u, dist](const State& s) {
        State ds;
        model.dynamics(s, u, dist, ds);
        return ds;
      };
    };
    const auto Fd = F(d), F0 = F(Dist::Zero());
    auto y4 = [&](const std::function<State(const State&)>& field) {
      auto y2dd = [&](const State& s) { return field(s)(5); };
      auto y2ddd = [&](const State& s) { return lie(y2dd, field, s, 1e-3); };
      return lie(y2ddd, field, x, 1e-2);
    };
    ThreeMassChain::Output alpha;
    ThreeMassChain::Decoupling gamma;
    model.linearization(x, alpha, gamma);
    const double eta2 = y4(Fd) - y4(F0);
    PR_CHECK_NEAR(eta2, gamma(1, 1) * (d(1) - d(2)), 1e-5 * (1.0 + std::abs(eta2)) + 1e-6 * std::abs(alpha(1)));
    ThreeMassChain::Estimates eta(d(0) / model.m(), gamma(1, 1) * (d(1) - d(2)), d(1) / model.m());
    Dist back;
    model.disturbance_estimate(x, eta, back);
    PR_CHECK_MAT_NEAR(back, d, 1e-12 * 20);
  }
}

void invalid_parameters() {
  auto throws = [](double m, double k, double kp) {
    try {
      ThreeMassChain model(m, k, kp);
      (void)model;
    } catch (const std::invalid_argument&) {
      return true;
    }
    return false;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  PR_CHECK(throws(0.0, 217, 63.5));
  PR_CHECK(throws(-1.0, 217, 63.5));
  PR_CHECK(throws(nan, 217, 63.5));
  PR_CHECK(throws(0.5, 0.0, 63.5));
  PR_CHECK(throws(0.5, inf, 63.5));
  PR_CHECK(throws(0.5, 217, -1.0));
  PR_CHECK(throws(0.5, 217, nan));
  PR_CHECK(!throws(0.5, 217, 0.0));
  PR_CHECK(!throws(2.0, 1.0, 1.0));
}

}  // namespace

int main() {
  hand_values();
  against_spring_form();
  against_derivatives();
  disturbance_map();
  invalid_parameters();
  return pi_robust_test::finish("test_three_mass_chain");
}

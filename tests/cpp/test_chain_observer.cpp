// Chain observers (eq. 12): the continuous derivative against the explicit matrix product
// (A_e - L C_e) z + B_e v + L y built from chain.hpp's matrices; the discrete update with an
// exact ZOH discretization computed here (Taylor series with scaling and squaring) against many
// small RK4 steps of the continuous observer with v and y held; PiObserver against both.

#include <Eigen/LU>

#include <limits>

#include <pi_robust/chain.hpp>
#include <pi_robust/pi_observer.hpp>
#include <pi_robust/rk4.hpp>

#include "test_support.hpp"

namespace {

using namespace pi_robust_test;

/// The extended matrices from chain.hpp (PI) or the plain chain (Luenberger), as dynamic ones.
template <int R, bool Integral>
ChainMatrices header_matrices(const VectorXd& gains) {
  ChainMatrices m;
  if constexpr (Integral) {
    // B_e = [N_r; 0], C_e = [C_r, 0] (copied element-wise: a 1 x 1 block assignment trips a
    // GCC 12 -Warray-bounds false positive inside Eigen's SSE path).
    m.A = pi_robust::extended_chain_a<R>();
    const Eigen::Matrix<double, R, 1> b = pi_robust::chain_b<R>();
    const Eigen::Matrix<double, 1, R> c = pi_robust::chain_c<R>();
    m.B = VectorXd::Zero(R + 1);
    m.C = Eigen::RowVectorXd::Zero(R + 1);
    for (int i = 0; i < R; ++i) {
      m.B(i) = b(i);
      m.C(i) = c(i);
    }
  } else {
    m.A = pi_robust::chain_a<R>();
    m.B = pi_robust::chain_b<R>();
    m.C = pi_robust::chain_c<R>();
  }
  m.L = gains;
  m.F = m.A - m.L * m.C;
  return m;
}

/// z(ts) of the continuous observer from z0, v and y held, by `steps` RK4 steps.
VectorXd integrate_observer(int order, bool integral, const VectorXd& gains, const VectorXd& z0, double v,
                            double y, double ts, int steps) {
  pi_robust::Rk4<Eigen::Dynamic> rk4(z0.size());
  auto f = [&](double, const VectorXd& z, VectorXd& dz) {
    pi_robust::chain_observer_derivative(order, integral, gains.data(), z.data(), v, y, dz.data());
  };
  VectorXd z = z0;
  const double h = ts / steps;
  for (int i = 0; i < steps; ++i) rk4.step(f, i * h, h, z);
  return z;
}

template <int R, bool Integral>
void check_order() {
  constexpr int n = R + (Integral ? 1 : 0);
  // Our matrices agree with chain.hpp's.
  const VectorXd gains = random_vector(n, 0.5, 3.0);
  const ChainMatrices ours = chain_matrices(R, Integral, gains);
  const ChainMatrices theirs = header_matrices<R, Integral>(gains);
  PR_CHECK_MAT_NEAR(ours.A, theirs.A, 0.0);
  PR_CHECK_MAT_NEAR(ours.B, theirs.B, 0.0);
  PR_CHECK_MAT_NEAR(ours.C, theirs.C, 0.0);

  // Derivative against the matrix product, random data.
  for (int trial = 0; trial < 20; ++trial) {
    const VectorXd L = random_vector(n, -50.0, 50.0), z = random_vector(n, -2.0, 2.0);
    const double v = uniform(-3.0, 3.0), y = uniform(-3.0, 3.0);
    const ChainMatrices m = header_matrices<R, Integral>(L);
    const VectorXd expected = m.F * z + m.B * v + m.L * y;
    VectorXd dz = VectorXd::Constant(n, 1e300);
    pi_robust::chain_observer_derivative(R, Integral, L.data(), z.data(), v, y, dz.data());
    PR_CHECK_MAT_NEAR(dz, expected, 1e-12 * (1.0 + expected.cwiseAbs().maxCoeff()));
  }

  // Discrete update with the exact ZOH against 2000 RK4 steps with v, y held.
  const double ts = 0.2;
  for (int trial = 0; trial < 5; ++trial) {
    const VectorXd L = random_vector(n, 0.5, 3.0), z = random_vector(n, -2.0, 2.0);
    const double v = uniform(-3.0, 3.0), y = uniform(-3.0, 3.0);
    const Discretization d = discretize_chain(R, Integral, L, ts);
    const ChainMatrices m = chain_matrices(R, Integral, L);
    // The reference exponential itself: exp(F ts) = exp(F ts / 2)^2 through an unbalanced
    // evaluation, and det exp(F ts) = exp(tr(F) ts) = exp(-L_1 ts) (Jacobi's formula).
    const MatrixXd half = expm_taylor(m.F * (ts / 2));
    PR_CHECK_MAT_NEAR(d.phi, half * half, 1e-13);
    PR_CHECK_NEAR(d.phi.determinant(), std::exp(-L(0) * ts), 1e-13);

    VectorXd next(n);
    pi_robust::chain_observer_update(n, d.phi.data(), n, d.gv.data(), d.gy.data(), z.data(), v, y, next.data());
    const VectorXd reference = integrate_observer(R, Integral, L, z, v, y, ts, 2000);
    PR_CHECK_MAT_NEAR(next, reference, 1e-10);
    // Sensitivity: a discretization for a 1% different sample time is visibly wrong.
    const Discretization wrong = discretize_chain(R, Integral, L, 1.01 * ts);
    VectorXd off(n);
    pi_robust::chain_observer_update(n, wrong.phi.data(), n, wrong.gv.data(), wrong.gy.data(), z.data(), v, y,
                                     off.data());
    PR_CHECK((off - reference).cwiseAbs().maxCoeff() > 1e-6);

    // The update of a block inside a larger column-major matrix (leading dimension ld > n).
    const int ld = n + 3;
    MatrixXd big = MatrixXd::Constant(ld, ld, 7.0);
    big.block(2, 2, n, n) = d.phi;
    VectorXd next_block(n);
    pi_robust::chain_observer_update(n, big.data() + 2 + 2 * ld, ld, d.gv.data(), d.gy.data(), z.data(), v, y,
                                     next_block.data());
    PR_CHECK_MAT_NEAR(next_block, next, 0.0);

    // PiObserver: same derivative, same update on its internal state.
    using Obs = pi_robust::PiObserver<R, Integral>;
    static_assert(Obs::size == n, "observer size");
    Obs obs{typename Obs::Vector(L)};
    PR_CHECK_MAT_NEAR(obs.state(), VectorXd::Zero(n), 0.0);
    obs.set_discretization(typename Obs::Matrix(d.phi), typename Obs::Vector(d.gv), typename Obs::Vector(d.gy));
    obs.set_state(typename Obs::Vector(z));
    typename Obs::Vector dz_obs;
    obs.derivative(typename Obs::Vector(z), v, y, dz_obs);
    PR_CHECK_MAT_NEAR(VectorXd(dz_obs), m.F * z + m.B * v + m.L * y, 1e-12 * (1.0 + (m.L * y).cwiseAbs().maxCoeff()));
    PR_CHECK(obs.update(v, y));
    PR_CHECK_MAT_NEAR(VectorXd(obs.state()), reference, 1e-10);
    PR_CHECK_NEAR(obs.disturbance(), Integral ? obs.state()(n - 1) : 0.0, 0.0);
    // Two updates equal the discretization for 2 ts.
    const Discretization d2 = discretize_chain(R, Integral, L, 2 * ts);
    obs.set_state(typename Obs::Vector(z));
    obs.update(v, y);
    obs.update(v, y);
    PR_CHECK_MAT_NEAR(VectorXd(obs.state()), VectorXd(d2.phi * z + d2.gv * v + d2.gy * y), 1e-12);
  }
}

/// The paper's high-gain observers (poles at 500 rad/s, L_5 ~ 3e13) at Ts = 1e-4: the balanced
/// discretization still matches RK4; compared in balanced units (state i divided by 500^i).
template <int R>
void check_paper_gains() {
  constexpr int n = R + 1;
  const double w = 500.0, ts = 1e-4;
  const VectorXd L = butterworth_gains(n, w);
  const Discretization d = discretize_chain(R, true, L, ts);
  VectorXd scale(n);
  for (int i = 0; i < n; ++i) scale(i) = std::pow(w, i);
  const VectorXd z = scale.cwiseProduct(random_vector(n));
  const double v = 1e3 * uniform(-1.0, 1.0), y = uniform(-1.0, 1.0);
  VectorXd next(n);
  pi_robust::chain_observer_update(n, d.phi.data(), n, d.gv.data(), d.gy.data(), z.data(), v, y, next.data());
  const VectorXd reference = integrate_observer(R, true, L, z, v, y, ts, 1000);
  PR_CHECK_MAT_NEAR(next.cwiseQuotient(scale), reference.cwiseQuotient(scale), 1e-10);
  // det Phi = exp(tr(F) ts) = exp(-L_1 ts): the product of exp(pole ts) over the Butterworth
  // poles, from the balanced T^-1 Phi T (same determinant, reasonably scaled entries).
  const MatrixXd balanced = scale.cwiseInverse().asDiagonal() * d.phi * scale.asDiagonal();
  PR_CHECK_NEAR(balanced.determinant(), std::exp(-L(0) * ts), 1e-12);
}

/// PiObserver refuses non-finite gains, matrices and states and a bad sample time, and does
/// not pretend to update before it has a discretization.
template <bool Integral>
void observer_checked() {
  using Obs = pi_robust::PiObserver<2, Integral>;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  typename Obs::Vector bad = Obs::Vector::Ones();
  bad(1) = nan;
  PR_CHECK(throws_invalid([&] { Obs o(bad); }, "gains must be finite; entry 1 is nan"));
  Obs obs{typename Obs::Vector(Obs::Vector::Constant(4.0))};
  PR_CHECK(!obs.discretized() && std::isnan(obs.sample_time()));
  obs.set_state(Obs::Vector::Ones());
  PR_CHECK(!obs.update(1.0, 2.0));  // no discretization yet: not advanced
  PR_CHECK_MAT_NEAR(VectorXd(obs.state()), VectorXd::Ones(Obs::size), 0.0);
  typename Obs::Matrix phi = 0.5 * Obs::Matrix::Identity();
  const typename Obs::Vector g = Obs::Vector::Ones();
  PR_CHECK(throws_invalid([&] { obs.set_discretization(phi, bad, g); }, "gv must be finite"));
  PR_CHECK(throws_invalid([&] { obs.set_discretization(phi, g, bad); }, "gy must be finite"));
  PR_CHECK(throws_invalid([&] { obs.set_discretization(phi, g, g, -1e-3); }, "sample_time must be finite and > 0"));
  phi(0, 1) = std::numeric_limits<double>::infinity();
  PR_CHECK(throws_invalid([&] { obs.set_discretization(phi, g, g); }, "phi must be finite; entry (0, 1) is inf"));
  PR_CHECK(!obs.discretized());  // nothing taken from the refused calls
  PR_CHECK(throws_invalid([&] { obs.set_state(bad); }, "z must be finite"));
  obs.set_discretization(0.5 * Obs::Matrix::Identity(), g, g, 1e-3);
  PR_CHECK(obs.discretized() && obs.sample_time() == 1e-3);
  PR_CHECK(obs.update(1.0, 2.0));  // z = 0.5 z + g 1 + g 2 = 3.5
  PR_CHECK_MAT_NEAR(VectorXd(obs.state()), VectorXd::Constant(Obs::size, 3.5), 0.0);
}

}  // namespace

int main() {
  observer_checked<true>();
  observer_checked<false>();
  check_order<1, true>();
  check_order<2, true>();
  check_order<3, true>();
  check_order<4, true>();
  check_order<5, true>();
  check_order<1, false>();
  check_order<2, false>();
  check_order<3, false>();
  check_order<4, false>();
  check_order<5, false>();
  check_paper_gains<2>();
  check_paper_gains<4>();
  return pi_robust_test::finish("test_chain_observer");
}

// The controller on a model of the general class (model.hpp) written by hand: relative degree 1
// and one zero-dynamics coordinate the controller integrates. Checks the layout (bank + zeta),
// the continuous derivative and the per-sample RK4 of zeta against their closed forms, the
// refused discretization without a sample time, a held input when the reconstruction fails,
// no heap allocation in step(), a closed loop whose zeta estimate converges at the rate of
// the zero dynamics, and (a second model, Gamma = x) a law that holds its input where x^ stepped
// over the singular surface x = 0, in double and in lanes.
//
//   x1' = -x1 + x2 + u + d,  x2' = x1 - 2 x2,  y = x1:  r = 1 < n = 2, zero dynamics x2' = -2 x2.

#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "this test must be compiled with -DEIGEN_RUNTIME_NO_MALLOC"
#endif

#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/model.hpp>
#include <pi_robust/simulation.hpp>

#include <cmath>
#include <cstdlib>

#include "test_support.hpp"

#include "counting_new.hpp"

namespace {

using namespace pi_robust_test;

struct TwoState {
  static constexpr int NX = 2, NU = 1, NY = 1, ND = 1, NM = 1, NE = 0, NZD = 1;
  static constexpr std::array<int, 1> relative_degree{{1}};
  static constexpr std::array<int, 1> output_coordinate{{0}};
  using State = Eigen::Vector2d;
  using Input = Eigen::Matrix<double, 1, 1>;
  using Output = Input;
  using Decoupling = Input;
  using Disturbance = Input;
  using Measurement = Input;
  using Estimates = Input;
  using ZeroState = Input;
  using Chains = Input;
  double zeta_nominal = 0.5;
  bool fail = false;  ///< make reconstruct refuse (to test the guard)

  void measure(const State& x, Measurement& y) const noexcept { y(0) = x(0); }
  void output(const State& x, Output& y) const noexcept { y(0) = x(0); }
  void dynamics(const State& x, const Input& u, const Disturbance& d, State& dx) const noexcept {
    dx(0) = -x(0) + x(1) + u(0) + d(0);
    dx(1) = x(0) - 2.0 * x(1);
  }
  void linearization(const State& x, Output& alpha, Decoupling& gamma) const noexcept {
    alpha(0) = -x(0) + x(1);
    gamma(0, 0) = 1.0;
  }
  bool reconstruct(const Measurement&, const Chains& chains, const ZeroState& zeta, State& x) const noexcept {
    if (fail) return false;
    x(0) = chains(0);
    x(1) = zeta(0);
    return true;
  }
  void zero_dynamics_rate(const State& x, const Input&, ZeroState& dzeta) const noexcept {
    dzeta(0) = x(0) - 2.0 * x(1);
  }
  void nominal_zero_state(ZeroState& zeta) const noexcept { zeta(0) = zeta_nominal; }
  void disturbance_estimate(const State&, const Estimates& eta, Disturbance& d) const noexcept { d = eta; }
};

using Ctrl = pi_robust::IoLinearizingController<TwoState, pi_robust::PiObservers>;

Ctrl make(const TwoState& model, double ts) {
  const VectorXd L = butterworth_gains(2, 50.0);
  typename Ctrl::FeedbackGains K;
  K << 5.0;
  Ctrl c(model, Ctrl::ObserverGains(L), K, Ctrl::Output(1.0));
  const Discretization d = discretize_chain(1, true, L, ts);
  c.set_discretization(Ctrl::ObserverMatrix(d.phi), Ctrl::ObserverGains(d.gv), Ctrl::ObserverGains(d.gy), ts);
  return c;
}

void layout_and_derivative() {
  static_assert(pi_robust::check_model<TwoState>(), "TwoState is a model");
  PR_CHECK(Ctrl::NB == 2 && Ctrl::NZD == 1 && Ctrl::NZ == 3);
  const TwoState model;
  const Ctrl c = make(model, 1e-3);
  const Ctrl::Measurement y(0.3);
  const Ctrl::ObserverState z0 = c.initial_observer_state(y);
  PR_CHECK_NEAR(z0(0), 0.3, 0.0);
  PR_CHECK_NEAR(z0(1), 0.0, 0.0);
  PR_CHECK_NEAR(z0(2), 0.5, 0.0);  // the nominal zero state
  Ctrl::ObserverState z = z0;
  z(2) = 0.7;
  Ctrl::Evaluation ev = c.initial_evaluation();
  c.law(y, z, ev);
  PR_CHECK_NEAR(ev.x_hat(0), 0.3, 0.0);
  PR_CHECK_NEAR(ev.x_hat(1), 0.7, 0.0);
  // u = Gamma^-1 (v - alpha), v = -K (y - ref) - d^ = -5 (0.3 - 1) - 0
  PR_CHECK_NEAR(ev.u(0), 3.5 - (-0.3 + 0.7), 1e-15);
  Ctrl::ObserverState dz;
  c.observer_derivative(y, z, ev, dz);
  PR_CHECK_NEAR(dz(2), 0.3 - 2.0 * 0.7, 1e-15);
}

void sampled_zeta_is_rk4_of_the_zero_dynamics() {
  const TwoState model;
  const double ts = 1e-2, y = 0.3, zeta0 = 0.7;
  Ctrl c = make(model, ts);
  c.reset(Ctrl::Measurement(y));
  Ctrl::ObserverState z = c.observer_state();
  z(2) = zeta0;
  c.set_observer_state(z);
  c.step(Ctrl::Measurement(y));
  // zeta' = y - 2 zeta with y held: zeta(Ts) = y / 2 + (zeta0 - y / 2) e^(-2 Ts); RK4 to O(Ts^5)
  const double exact = y / 2.0 + (zeta0 - y / 2.0) * std::exp(-2.0 * ts);
  PR_CHECK_NEAR(c.observer_state()(2), exact, 1e-10);
  // a discretization without a sample time is refused: zeta needs Ts
  const Discretization d = discretize_chain(1, true, butterworth_gains(2, 50.0), ts);
  PR_CHECK(throws_invalid(
      [&] { c.set_discretization(Ctrl::ObserverMatrix(d.phi), Ctrl::ObserverGains(d.gv), Ctrl::ObserverGains(d.gy)); },
      "sample_time must be given"));
}

void failed_reconstruction_holds_the_input() {
  TwoState model;
  Ctrl c = make(model, 1e-3);
  c.reset(Ctrl::Measurement(0.2));
  const double u_prev = c.step(Ctrl::Measurement(0.2))(0);
  model.fail = true;
  Ctrl broken = make(model, 1e-3);
  broken.reset(Ctrl::Measurement(0.2));
  broken.set_observer_state(c.observer_state());
  const double u = broken.step(Ctrl::Measurement(0.2))(0);
  PR_CHECK(broken.last_evaluation().status & pi_robust::kReconstructionFailed);
  PR_CHECK_NEAR(u, 0.0, 0.0);  // its held input: zero after reset
  PR_CHECK(std::isfinite(u) && std::isfinite(u_prev));
}

void no_allocation_in_step() {
  const TwoState model;
  Ctrl c = make(model, 1e-3);
  c.reset(Ctrl::Measurement(0.0));
  TwoState::State x(0.0, 0.2);
  double sum = 0.0;
  const long before = pi_robust_test::g_news.load();
  Eigen::internal::set_is_malloc_allowed(false);
  for (int k = 0; k < 2000; ++k) {
    const double u = c.step(Ctrl::Measurement(x(0)))(0);
    x(0) += 1e-3 * (-x(0) + x(1) + u);  // the plant, forward Euler (only to move y)
    x(1) += 1e-3 * (x(0) - 2.0 * x(1));
    sum += u;
  }
  Eigen::internal::set_is_malloc_allowed(true);
  PR_CHECK(pi_robust_test::g_news.load() - before == 0);
  PR_CHECK(std::isfinite(sum));
  PR_CHECK(std::abs(x(0) - 1.0) < 1e-2);  // y tracked its reference 1
}

void zeta_estimate_converges_at_the_zero_dynamics_rate() {
  // x2 starts 0.5 away from the controller's estimate; with y held at 1 the error obeys e' = -2 e
  TwoState model;
  model.zeta_nominal = 0.0;
  const Ctrl c = make(model, 1e-3);
  pi_robust::SimulationOptions opt;
  opt.t_final = 3.0;
  opt.dt = 1e-3;
  opt.record_every = 100;
  TwoState::State x0(1.0, 0.5);
  const std::vector<pi_robust::Signal> d{pi_robust::Signal(0.4)};
  for (long every : {0L, 1L}) {
    opt.sample_every = every;
    const pi_robust::SimulationLog log =
        pi_robust::simulate(model, c, d, x0, c.initial_observer_state(Ctrl::Measurement(1.0)), opt);
    PR_CHECK(!log.diverged);
    const double e1 = std::abs(log.x_hat(1, 10) - log.x(1, 10)), e2 = std::abs(log.x_hat(1, 20) - log.x(1, 20));
    PR_CHECK_NEAR(std::log(e1 / e2), 2.0 * 1.0, 0.05);  // one second apart: a factor e^2
    PR_CHECK(std::abs(log.x(0, log.x.cols() - 1) - 1.0) < 1e-3);  // the constant d rejected
  }
}

/// y' = x u + d, y = x: Gamma = x, singular on the surface x = 0, which a law evaluated at
/// discrete points steps over to a Gamma that is regular again (model.hpp: NSF and
/// singular_factors, det Gamma's factors that can vanish). A template on its scalar type, so
/// that W controllers of it run side by side in lanes.
template <class S>
struct CrossingTpl {
  using Scalar = S;
  static constexpr int NX = 1, NU = 1, NY = 1, ND = 1, NM = 1, NE = 0, NZD = 0, NSF = 1;
  static constexpr std::array<int, 1> relative_degree{{1}};
  static constexpr std::array<int, 1> output_coordinate{{0}};
  using State = Eigen::Matrix<S, 1, 1>;
  using Input = State;
  using Output = State;
  using Decoupling = State;
  using Disturbance = State;
  using Measurement = State;
  using Estimates = State;
  using Chains = State;
  using ZeroState = Eigen::Matrix<S, 0, 1>;
  template <class T>
  using Rebind = CrossingTpl<T>;
  static CrossingTpl gather(const CrossingTpl<double>* const*) { return {}; }
  CrossingTpl<double> lane(int) const { return {}; }

  void measure(const State& x, Measurement& y) const noexcept { y = x; }
  void output(const State& x, Output& y) const noexcept { y = x; }
  void dynamics(const State& x, const Input& u, const Disturbance& d, State& dx) const noexcept {
    dx(0) = x(0) * u(0) + d(0);
  }
  void linearization(const State& x, Output& alpha, Decoupling& gamma) const noexcept {
    alpha(0) = S(0.0);
    gamma(0, 0) = x(0);
  }
  pi_robust::MaskOf<S> reconstruct(const Measurement&, const Chains& chains, const ZeroState&, State& x) const noexcept {
    x(0) = chains(0);
    return pi_robust::MaskOf<S>(true);
  }
  void singular_factors(const State& x, Eigen::Matrix<S, 1, 1>& s) const noexcept { s(0) = x(0); }
  void disturbance_estimate(const State&, const Estimates& eta, Disturbance& d) const noexcept { d = eta; }
};

void a_crossed_singular_surface_holds_the_input() {
  using Model = CrossingTpl<double>;
  using C = pi_robust::IoLinearizingController<Model, pi_robust::PiObservers>;
  typename C::FeedbackGains K;
  K << 5.0;
  const C c(Model{}, C::ObserverGains(butterworth_gains(2, 50.0)), K, C::Output(0.0));
  PR_CHECK(C::NSF == 1);
  const C::ObserverState z = C::ObserverState::Zero();
  // x^ = y: 0.5, then -0.25 (x = 0 stepped over: Gamma = -0.25 is regular), -0.5, then 0.75
  const double ys[4] = {0.5, -0.25, -0.5, 0.75};
  const unsigned want[4] = {pi_robust::kNominal, pi_robust::kSingularDecoupling, pi_robust::kSingularDecoupling,
                            pi_robust::kNominal};
  C::Evaluation ev = c.initial_evaluation();
  PR_CHECK(ev.side(0) == 0.0);  // nothing to compare with at the first evaluation
  double u[4], side[4];
  for (int k = 0; k < 4; ++k) {
    c.law(C::Measurement(ys[k]), z, ev);
    u[k] = ev.u(0);
    side[k] = ev.side(0);
    PR_CHECK(ev.status == want[k]);
  }
  PR_CHECK_NEAR(u[0], -5.0 * 0.5 / 0.5, 1e-15);  // v / Gamma, v = -K y (y_ref = 0, eta^ = 0)
  PR_CHECK(u[1] == 0.0 && u[2] == 0.0);          // the held input (zero before any step)
  PR_CHECK_NEAR(u[3], -5.0, 1e-15);              // back on the side it started: the law again
  PR_CHECK(side[0] == 0.5 && side[1] == 0.5 && side[2] == 0.5 && side[3] == 0.75);  // kept while flagged
#if defined(PI_ROBUST_HAS_LANES)
  // the same decisions per lane: lane 0 steps over x = 0, lane 1 stays on its side
  using LC = pi_robust::IoLinearizingController<CrossingTpl<pi_robust::Lanes<2>>, pi_robust::PiObservers>;
  const C* pair[2] = {&c, &c};
  const LC g = LC::gather(pair);
  LC::Evaluation lev = g.initial_evaluation();
  const LC::ObserverState lz = LC::ObserverState::Zero();
  const double other[4] = {0.5, 0.25, 0.5, 0.75};
  for (int k = 0; k < 4; ++k) {
    LC::Measurement y;
    pi_robust::set_lane_of(y, 0, Eigen::Matrix<double, 1, 1>(ys[k]));
    pi_robust::set_lane_of(y, 1, Eigen::Matrix<double, 1, 1>(other[k]));
    g.law(y, lz, lev);
    PR_CHECK(lev.status[0] == want[k] && lev.status[1] == pi_robust::kNominal);
    PR_CHECK(pi_robust::lane_of(lev.u, 0)(0) == u[k]);
    PR_CHECK(pi_robust::lane_of(lev.side, 0)(0) == side[k] && pi_robust::lane_of(lev.side, 1)(0) == other[k]);
    PR_CHECK_NEAR(pi_robust::lane_of(lev.u, 1)(0), -5.0, 1e-15);
  }
#endif
}

}  // namespace

int main() {
  layout_and_derivative();
  sampled_zeta_is_rk4_of_the_zero_dynamics();
  failed_reconstruction_holds_the_input();
  no_allocation_in_step();
  zeta_estimate_converges_at_the_zero_dynamics_rate();
  a_crossed_singular_surface_holds_the_input();
  return pi_robust_test::finish("test_general_model");
}

// "No heap allocation in step" (DESIGN.md, STYLE.md), proven with EIGEN_RUNTIME_NO_MALLOC:
// while Eigen::internal::set_is_malloc_allowed(false) is in force, any Eigen heap allocation
// trips eigen_assert and aborts. A counting global operator new catches non-Eigen allocations
// (std::string, std::vector, ...) as well. A forked child first proves that the guard is live:
// allocating an Eigen::VectorXd while disallowed must abort it.

#ifndef EIGEN_RUNTIME_NO_MALLOC
#error "this test must be compiled with -DEIGEN_RUNTIME_NO_MALLOC"
#endif
#ifdef NDEBUG
#error "this test needs eigen_assert active: compile it without NDEBUG"
#endif

#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/models/three_mass_chain.hpp>
#include <pi_robust/pi_observer.hpp>
#include <pi_robust/rk4.hpp>
#include <pi_robust/simulation.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cstdlib>
#include <fcntl.h>

#include "test_support.hpp"

// ---- a counting operator new (every C++ heap allocation of this process goes through it) ----
#include "counting_new.hpp"

namespace {

using namespace pi_robust_test;
using pi_robust::ThreeMassChain;

/// Runs `body` in a forked child (stderr silenced); returns the child's wait status.
template <class F>
int in_child(F body) {
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    const int devnull = open("/dev/null", O_WRONLY);
    if (devnull >= 0) dup2(devnull, 2);
    body();
    _exit(0);
  }
  int status = 0;
  if (pid < 0 || waitpid(pid, &status, 0) != pid) return -1;
  return status;
}

void guard_is_live() {
  // Negative control: a dynamic-size Eigen vector while malloc is disallowed aborts.
  const int bad = in_child([] {
    Eigen::internal::set_is_malloc_allowed(false);
    Eigen::VectorXd v(10);
    v.setOnes();
    volatile double sink = v.sum();
    (void)sink;
  });
  PR_CHECK(bad != -1 && WIFSIGNALED(bad) && WTERMSIG(bad) == SIGABRT);
  // Positive control: the same child with malloc allowed exits normally (the harness does not
  // report every child as aborted).
  const int good = in_child([] {
    Eigen::VectorXd v(10);
    v.setOnes();
    volatile double sink = v.sum();
    (void)sink;
  });
  PR_CHECK(good != -1 && WIFEXITED(good) && WEXITSTATUS(good) == 0);
  // And the allocation counter counts.
  const long before = pi_robust_test::g_news.load();
  {
    void* volatile p = ::operator new(24);  // an explicit call: not subject to new-elision
    ::operator delete(p);
  }
  const long counted = pi_robust_test::g_news.load() - before;
  std::printf("explicit operator new counted %ld time(s)\n", counted);
  PR_CHECK(counted == 1);
}

/// x1 - 0.25 at time t of the Luenberger loop in continuous time, from rest: alpha1 depends on
/// the measured displacements only, so the x1 chain is linear, y'' = v + d1 / m with
/// v = -100 (y - 0.25) - 20 w^ and the observer y^' = w^ + l1 (y - y^), w^' = v + l2 (y - y^)
/// (l1 = sqrt(2) 500, l2 = 500^2); its steady offset is (d1 / m)(1 + 20 l1 / l2) / 100 = 0.105657,
/// at t = 1 s the (s + 10)^2 transient still leaves 0.105479 (by the reference matrix exponential).
/// The loop of run_loop is sampled at 1e-4 s: measured 0.105520, 4.0e-5 above (the ZOH); held
/// to 2e-4 (a derivative gain 10 % off moves it by 2.2e-4).
double luenberger_x1_offset(double t) {
  const double l1 = std::sqrt(2.0) * 500.0, l2 = 500.0 * 500.0, eta = 5.0 / 0.5;
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(5, 5);  // (y, y', y^, w^, 1)
  M(0, 1) = 1.0;
  M(1, 0) = -100.0, M(1, 3) = -20.0, M(1, 4) = 25.0 + eta;
  M(2, 0) = l1, M(2, 2) = -l1, M(2, 3) = 1.0;
  M(3, 0) = l2 - 100.0, M(3, 2) = -l2, M(3, 3) = -20.0, M(3, 4) = 25.0;
  Eigen::VectorXd s0 = Eigen::VectorXd::Zero(5);
  s0(4) = 1.0;
  return (expm_taylor(M * t) * s0)(0) - 0.25;
}

template <bool Integral, bool Current = false>
void run_loop() {
  using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::ObserverKindFor<Integral>>;
  // Setup: allowed to allocate.
  const ThreeMassChain model;
  typename Ctrl::FeedbackGains K;
  K << 100, 20, 6250000, 500000, 15000, 200;
  const int na = Ctrl::layout.dim[0], nb = Ctrl::layout.dim[1];
  typename Ctrl::ObserverState L;
  L << butterworth_gains(na, 500), butterworth_gains(nb, 500), butterworth_gains(na, 500);
  typename Ctrl::ObserverMatrix phi = Ctrl::ObserverMatrix::Zero();
  typename Ctrl::ObserverState gv, gy;
  for (std::size_t k = 0; k < Ctrl::layout.dim.size(); ++k) {
    const int off = Ctrl::layout.offset[k], n = Ctrl::layout.dim[k];
    const Discretization d = discretize_chain(Ctrl::layout.order[k], Integral, L.segment(off, n), 1e-4);
    phi.block(off, off, n, n) = d.phi;
    gv.segment(off, n) = d.gv;
    gy.segment(off, n) = d.gy;
  }
  Ctrl reference_ctrl(model, L, K, typename Ctrl::Output(0.25, 0.3));
  reference_ctrl.set_discretization(phi, gv, gy);
  if constexpr (Current) {  // the current form's correction (M ~ L Ts: what matters here is the heap)
    reference_ctrl.set_correction(L * 1e-4);
    PR_CHECK(reference_ctrl.current_form());
  }
  Ctrl ctrl(reference_ctrl);
  using Obs = pi_robust::PiObserver<4, Integral>;
  Obs observer{typename Obs::Vector(butterworth_gains(nb, 500))};
  {
    const Discretization d = discretize_chain(4, Integral, butterworth_gains(nb, 500), 1e-4);
    observer.set_discretization(typename Obs::Matrix(d.phi), typename Obs::Vector(d.gv), typename Obs::Vector(d.gy));
  }

  // The loop a C++ user would run: plant (RK4, fixed size), controller step, plus the pieces the
  // continuous-time mode calls. Identical inputs with malloc allowed first, as the reference.
  auto loop = [&](Ctrl& c, int steps, double& checksum) {
    ThreeMassChain::State x = ThreeMassChain::State::Zero();
    ThreeMassChain::Input u = ThreeMassChain::Input::Zero();
    pi_robust::Rk4<ThreeMassChain::NX> rk4;
    c.reset(x.template head<3>());
    typename Ctrl::Evaluation ev;
    typename Ctrl::ObserverState dz, zn;
    typename Obs::Vector oz;
    checksum = 0.0;
    for (int i = 0; i < steps; ++i) {
      const double t = i * 1e-4;
      const ThreeMassChain::Disturbance d(5.0, 10.0 * std::sin(5 * t), 20.0 * std::sin(10 * t));
      const typename Ctrl::Measurement y = x.template head<3>();
      u = c.step(y);
      c.law(y, c.observer_state(), ev);
      c.observer_derivative(y, c.observer_state(), ev, dz);
      c.observer_update(y, c.observer_state(), ev, zn);
      observer.update(ev.w(1), y(2));
      observer.derivative(observer.state(), ev.w(1), y(2), oz);
      auto rhs = [&](double, const ThreeMassChain::State& s, ThreeMassChain::State& ds) { model.dynamics(s, u, d, ds); };
      for (int j = 0; j < 10; ++j) rk4.step(rhs, t + j * 1e-5, 1e-5, x);
      checksum += u.sum() + dz.sum() + zn.sum() + oz.sum() + c.lumped_disturbance(zn).sum();
    }
    return x;
  };
  const int steps = 10000;
  double ref_sum = 0.0, sum = 0.0;
  const ThreeMassChain::State x_ref = loop(reference_ctrl, steps, ref_sum);
  observer.set_state(Obs::Vector::Zero());

  const long news_before = pi_robust_test::g_news.load();
  Eigen::internal::set_is_malloc_allowed(false);
  const ThreeMassChain::State x = loop(ctrl, steps, sum);
  Eigen::internal::set_is_malloc_allowed(true);
  const long news = pi_robust_test::g_news.load() - news_before;

  PR_CHECK(news == 0);
  PR_CHECK(std::isfinite(sum) && sum == ref_sum);  // the loop really ran, deterministically
  PR_CHECK_MAT_NEAR(x, x_ref, 0.0);
  // and controlled the plant: the PI loop settles x1 at 0.25 (measured -1.0e-4 at t = 1 s); the
  // Luenberger loop at the analytic offset of its linear x1 chain (luenberger_x1_offset)
  if constexpr (!Current) {
    if constexpr (Integral) {
      PR_CHECK(std::abs(x(0) - 0.25) < 1e-3);
    } else {
      PR_CHECK_NEAR(x(0) - 0.25, luenberger_x1_offset(1.0), 2e-4);
    }
  }
}

/// simulate_into a log that already has the run's sizes allocates no Eigen storage (Eigen's
/// resize to the same size keeps it) and gives what a fresh log gets, bit for bit; into a fresh
/// log, with Eigen allocation disallowed, it aborts (the negative control, in a child).
void simulate_into_reuses_the_log() {
  using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;
  const ThreeMassChain plant;
  typename Ctrl::FeedbackGains K;
  K << 100, 20, 6250000, 500000, 15000, 200;
  typename Ctrl::ObserverState L;
  L << butterworth_gains(3, 500), butterworth_gains(5, 500), butterworth_gains(3, 500);
  const Ctrl ctrl(plant, L, K, typename Ctrl::Output(0.25, 0.3));
  const std::vector<pi_robust::Signal> dist{pi_robust::Signal(5.0),
                                            pi_robust::Signal(0.0, {pi_robust::Sine{10.0, 5.0, 0.0}}),
                                            pi_robust::Signal(0.0, {pi_robust::Sine{20.0, 10.0, 0.0}})};
  const ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
  const typename Ctrl::ObserverState z0 = ctrl.initial_observer_state(x0.head<3>());
  pi_robust::SimulationOptions opt;
  opt.t_final = 0.2;
  opt.dt = 1e-4;
  opt.record_every = 1;

  const pi_robust::SimulationLog fresh = pi_robust::simulate(plant, ctrl, dist, {}, x0, z0, opt);
  pi_robust::SimulationLog log;
  pi_robust::simulate_into(log, plant, ctrl, dist, {}, x0, z0, opt);  // sizes the log
  log.x.setZero();
  const double* storage = log.x.data();
  Eigen::internal::set_is_malloc_allowed(false);
  pi_robust::simulate_into(log, plant, ctrl, dist, {}, x0, z0, opt);
  Eigen::internal::set_is_malloc_allowed(true);
  PR_CHECK(!log.diverged && log.steps == 2000 && log.x.cols() == 2001);
  PR_CHECK(log.x.data() == storage);
  PR_CHECK_MAT_NEAR(log.x, fresh.x, 0.0);
  PR_CHECK_MAT_NEAR(log.z, fresh.z, 0.0);
  PR_CHECK_MAT_NEAR(log.d_hat, fresh.d_hat, 0.0);
  // the loop ran and controlled the plant: x3 (poles -50) near 0.3 at t = 0.2 s (0.2968 in Python)
  PR_CHECK(std::abs(log.x(2, 2000) - 0.3) < 1e-2);

  const int aborted = in_child([&] {
    pi_robust::SimulationLog empty;
    Eigen::internal::set_is_malloc_allowed(false);
    pi_robust::simulate_into(empty, plant, ctrl, dist, {}, x0, z0, opt);
  });
  PR_CHECK(aborted != -1 && WIFSIGNALED(aborted) && WTERMSIG(aborted) == SIGABRT);
}

}  // namespace

int main() {
  guard_is_live();
  run_loop<true>();
  run_loop<false>();
  run_loop<true, true>();  // the current observer form
  simulate_into_reuses_the_log();
  return pi_robust_test::finish("test_no_malloc");
}

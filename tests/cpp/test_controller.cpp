// IoLinearizingController<ThreeMassChain, PI / Luenberger>: the observer layout, the law against
// the paper's formulas (eq. 26, 27, 31, 32 and docs/paper_notes.rst) written out here, the observer
// derivative and update against per-block matrix products, step() = law + update, and the
// helpers (initial state, lumped and original-coordinate disturbance estimates).

#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/models/three_mass_chain.hpp>

#include <array>
#include <cmath>
#include <limits>

#include "test_support.hpp"

namespace {

using namespace pi_robust_test;
using pi_robust::ThreeMassChain;

const double kM = 0.5, kK = 217.0, kKp = 63.5;

template <bool Integral>
struct Expected {
  VectorXd x_hat, w;
  Eigen::Vector2d u;
};

/// The law by hand. Observer blocks: a on x1 (order 2), b on x3 (order 4), c on x2 (order 2).
template <bool Integral>
Expected<Integral> hand_law(const Eigen::Vector3d& y, const VectorXd& z, const VectorXd& K, const Eigen::Vector2d& ref) {
  const int a = 0, b = Integral ? 3 : 2, c = Integral ? 8 : 6;
  Expected<Integral> e;
  e.x_hat = VectorXd(6);
  e.x_hat << y(0), y(1), y(2), z(a + 1), z(c + 1), z(b + 1);
  const double eta1 = Integral ? z(a + 2) : 0.0, eta2 = Integral ? z(b + 4) : 0.0;
  const double v1 = -K(0) * (y(0) - ref(0)) - K(1) * z(a + 1) - eta1;
  const double v2 = -K(2) * (y(2) - ref(1)) - K(3) * z(b + 1) - K(4) * z(b + 2) - K(5) * z(b + 3) - eta2;
  const double x1 = y(0), x2 = y(1), x3 = y(2), w2 = e.x_hat(4), w3 = e.x_hat(5);
  const double f1 = (kK * (-2 * x1 + x2) + kKp * (-x1 * x1 * x1 + std::pow(x2 - x1, 3))) / kM;
  const double f2 = (kK * (x1 - 2 * x2 + x3) + kKp * (std::pow(x3 - x2, 3) - std::pow(x2 - x1, 3))) / kM;
  const double f3 = (kK * (x2 - x3) + kKp * std::pow(x2 - x3, 3)) / kM;
  // docs/paper_notes.rst: f2 - f3 = [k (x1 - 3 x2 + 2 x3) + kp (2 (x3 - x2)^3 - (x2 - x1)^3)] / m
  const double f23 = (kK * (x1 - 3 * x2 + 2 * x3) + kKp * (2 * std::pow(x3 - x2, 3) - std::pow(x2 - x1, 3))) / kM;
  PR_CHECK_NEAR(f2 - f3, f23, 1e-10 * (1 + std::abs(f23)));
  const double bb = (kK + 3 * kKp * (x2 - x3) * (x2 - x3)) / (kM * kM);
  const double aa = 6 * kKp * (x2 - x3) * (w2 - w3) * (w2 - w3) / kM + (kK + 3 * kKp * (x2 - x3) * (x2 - x3)) / kM * f23;
  e.u(0) = kM * (v1 - f1);
  e.u(1) = (v2 - aa) / bb;
  e.w = VectorXd(3);
  e.w << v1, v2, f2 + e.u(1) / kM;
  return e;
}

template <bool Integral>
void check_controller() {
  using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::ObserverKindFor<Integral>>;
  constexpr int NZ = Ctrl::NZ;
  // Layout.
  PR_CHECK(NZ == (Integral ? 11 : 8));
  PR_CHECK(Ctrl::NK == 6);
  PR_CHECK(Ctrl::NO == 3);
  const std::array<int, 3> offsets = Integral ? std::array<int, 3>{0, 3, 8} : std::array<int, 3>{0, 2, 6};
  const std::array<int, 3> dims = Integral ? std::array<int, 3>{3, 5, 3} : std::array<int, 3>{2, 4, 2};
  const std::array<int, 3> orders{2, 4, 2}, coords{0, 2, 1};
  for (std::size_t k = 0; k < 3; ++k) {
    PR_CHECK(Ctrl::layout.offset[k] == offsets[k]);
    PR_CHECK(Ctrl::layout.dim[k] == dims[k]);
    PR_CHECK(Ctrl::layout.order[k] == orders[k]);
    PR_CHECK(Ctrl::coordinate[k] == coords[k]);
  }
  PR_CHECK(Ctrl::layout.size == NZ);
  PR_CHECK(Ctrl::feedback_offset[0] == 0 && Ctrl::feedback_offset[1] == 2);

  const ThreeMassChain model(kM, kK, kKp);
  typename Ctrl::FeedbackGains K;
  K << 100, 20, 6250000, 500000, 15000, 200;
  typename Ctrl::ObserverState L;
  {
    const VectorXd la = butterworth_gains(dims[0], 500), lb = butterworth_gains(dims[1], 500);
    L << la, lb, la;
  }
  const typename Ctrl::Output ref(0.25, 0.3);
  Ctrl ctrl(model, L, K, ref);
  PR_CHECK_MAT_NEAR(ctrl.observer_gains(), L, 0.0);
  PR_CHECK_MAT_NEAR(ctrl.feedback_gains(), K, 0.0);
  PR_CHECK_MAT_NEAR(ctrl.reference(), ref, 0.0);
  PR_CHECK(ctrl.model().m() == kM);

  // Block-diagonal random discretization (its values do not matter for the algebra).
  typename Ctrl::ObserverMatrix phi = Ctrl::ObserverMatrix::Zero();
  for (std::size_t k = 0; k < 3; ++k) phi.block(offsets[k], offsets[k], dims[k], dims[k]) = MatrixXd::Random(dims[k], dims[k]);
  const typename Ctrl::ObserverState gv = random_vector(NZ), gy = random_vector(NZ);
  ctrl.set_discretization(phi, gv, gy);

  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Vector3d y = random_vector(3, -0.5, 0.5);
    typename Ctrl::ObserverState z = random_vector(NZ, -1, 1);
    const Expected<Integral> e = hand_law<Integral>(y, z, K, ref);

    typename Ctrl::Evaluation ev;
    ctrl.law(y, z, ev);
    PR_CHECK_MAT_NEAR(ev.x_hat, e.x_hat, 0.0);
    PR_CHECK_MAT_NEAR(ev.u, e.u, 1e-9 * (1 + e.u.cwiseAbs().maxCoeff()));
    PR_CHECK_MAT_NEAR(ev.w, e.w, 1e-9 * (1 + e.w.cwiseAbs().maxCoeff()));
    typename Ctrl::State x_hat;
    ctrl.reconstruct(y, z, x_hat);
    PR_CHECK_MAT_NEAR(x_hat, e.x_hat, 0.0);

    // The linearizing property at x^: alpha + Gamma u = v.
    ThreeMassChain::Output alpha;
    ThreeMassChain::Decoupling gamma;
    model.linearization(ev.x_hat, alpha, gamma);
    PR_CHECK_MAT_NEAR(alpha + gamma * ev.u, ev.w.template head<2>(), 1e-9 * (1 + ev.w.cwiseAbs().maxCoeff()));

    // Observer derivative: per block (A - L C) z_k + B w_k + L y_coord.
    typename Ctrl::ObserverState dz, dz_ref;
    ctrl.observer_derivative(y, z, ev, dz);
    typename Ctrl::ObserverState zn, zn_ref;
    ctrl.observer_update(y, z, ev, zn);
    for (std::size_t k = 0; k < 3; ++k) {
      const double wk = e.w(static_cast<Eigen::Index>(k));
      const ChainMatrices m = chain_matrices(orders[k], Integral, L.segment(offsets[k], dims[k]));
      const VectorXd zk = z.segment(offsets[k], dims[k]);
      const double yk = y(coords[k]);
      dz_ref.segment(offsets[k], dims[k]) = m.F * zk + m.B * wk + m.L * yk;
      zn_ref.segment(offsets[k], dims[k]) = phi.block(offsets[k], offsets[k], dims[k], dims[k]) * zk +
                                            gv.segment(offsets[k], dims[k]) * wk + gy.segment(offsets[k], dims[k]) * yk;
    }
    PR_CHECK_MAT_NEAR(dz, dz_ref, 1e-9 * (1 + dz_ref.cwiseAbs().maxCoeff()));
    PR_CHECK_MAT_NEAR(zn, zn_ref, 1e-12 * (1 + zn_ref.cwiseAbs().maxCoeff()));

    // step() = law + observer_update on the internal state, returning u_k.
    ctrl.set_observer_state(z);
    PR_CHECK_MAT_NEAR(ctrl.observer_state(), z, 0.0);
    const typename Ctrl::Input u = ctrl.step(y);
    PR_CHECK_MAT_NEAR(u, ev.u, 0.0);
    PR_CHECK_MAT_NEAR(ctrl.last_evaluation().u, ev.u, 0.0);
    PR_CHECK_MAT_NEAR(ctrl.last_evaluation().w, ev.w, 0.0);
    PR_CHECK_MAT_NEAR(ctrl.last_evaluation().x_hat, ev.x_hat, 0.0);
    PR_CHECK_MAT_NEAR(ctrl.observer_state(), zn, 0.0);

    // Disturbance estimates (section 4.2).
    const Eigen::Vector3d eta = ctrl.lumped_disturbance(z);
    typename Ctrl::Disturbance d;
    ctrl.disturbance_estimate(z, e.x_hat, d);
    if constexpr (Integral) {
      PR_CHECK_MAT_NEAR(eta, Eigen::Vector3d(z(2), z(7), z(10)), 0.0);
      const double d23 = e.x_hat(1) - e.x_hat(2);
      const double bb = (kK + 3 * kKp * d23 * d23) / (kM * kM);
      PR_CHECK_MAT_NEAR(d, Eigen::Vector3d(kM * z(2), kM * z(10), kM * z(10) - z(7) / bb), 1e-12);
    } else {
      PR_CHECK_MAT_NEAR(eta, Eigen::Vector3d::Zero(), 0.0);
      PR_CHECK_MAT_NEAR(d, Eigen::Vector3d::Zero(), 0.0);
    }

    // Observers at rest at the measured positions.
    const typename Ctrl::ObserverState z0 = ctrl.initial_observer_state(y);
    typename Ctrl::ObserverState z0_ref = Ctrl::ObserverState::Zero();
    z0_ref(offsets[0]) = y(0);
    z0_ref(offsets[1]) = y(2);
    z0_ref(offsets[2]) = y(1);
    PR_CHECK_MAT_NEAR(z0, z0_ref, 0.0);
    ctrl.reset(y);
    PR_CHECK_MAT_NEAR(ctrl.observer_state(), z0_ref, 0.0);
  }

  // The reference enters only through the position error.
  ctrl.set_reference(typename Ctrl::Output(0.1, -0.2));
  const Eigen::Vector3d y(0.05, 0.02, -0.1);
  const typename Ctrl::ObserverState z = random_vector(NZ, -1, 1);
  typename Ctrl::Evaluation ev;
  ctrl.law(y, z, ev);
  const Expected<Integral> e = hand_law<Integral>(y, z, K, Eigen::Vector2d(0.1, -0.2));
  PR_CHECK_MAT_NEAR(ev.u, e.u, 1e-9 * (1 + e.u.cwiseAbs().maxCoeff()));
}

/// The constructor and the configuration setters refuse what would make the loop silently
/// wrong, naming the argument; a refused call leaves the controller as it was.
template <bool Integral>
void configuration_checked() {
  using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::ObserverKindFor<Integral>>;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const typename Ctrl::ObserverState L = Ctrl::ObserverState::Constant(3.0);
  const typename Ctrl::FeedbackGains K = Ctrl::FeedbackGains::Constant(2.0);
  const typename Ctrl::Output ref(0.25, 0.3);
  typename Ctrl::ObserverState bad_l = L;
  bad_l(4) = nan;
  PR_CHECK(throws_invalid([&] { Ctrl c(ThreeMassChain(), bad_l, K, ref); }, "observer_gains must be finite; entry 4 is nan"));
  typename Ctrl::FeedbackGains bad_k = K;
  bad_k(1) = inf;
  PR_CHECK(throws_invalid([&] { Ctrl c(ThreeMassChain(), L, bad_k, ref); }, "feedback_gains must be finite; entry 1 is inf"));
  PR_CHECK(throws_invalid([&] { Ctrl c(ThreeMassChain(), L, K, typename Ctrl::Output(0.1, nan)); }, "reference must be finite"));

  Ctrl c(ThreeMassChain(), L, K, ref);
  // Limits: infinite bounds are fine, NaN or u_min > u_max is not.
  c.set_input_limits(typename Ctrl::Input(-inf, -5.0), typename Ctrl::Input(10.0, inf));
  PR_CHECK(throws_invalid([&] { c.set_input_limits(typename Ctrl::Input(-1.0, 3.0), typename Ctrl::Input(1.0, 2.0)); },
                          "u_min must be <= u_max; input 1"));
  PR_CHECK(throws_invalid([&] { c.set_input_limits(typename Ctrl::Input(nan, 0.0), typename Ctrl::Input(1.0, 2.0)); },
                          "must not be NaN"));
  PR_CHECK(c.input_min()(1) == -5.0 && c.input_max()(0) == 10.0);  // unchanged by the refused calls
  // The guard.
  c.set_min_rcond(2.0);  // > 1 is legal: every evaluation counts as singular
  PR_CHECK(throws_invalid([&] { c.set_min_rcond(-1e-3); }, "min_rcond must be finite and >= 0"));
  PR_CHECK(throws_invalid([&] { c.set_min_rcond(nan); }, "min_rcond"));
  PR_CHECK(c.min_rcond() == 2.0);
  // The discretization and its sample time.
  typename Ctrl::ObserverMatrix phi = Ctrl::ObserverMatrix::Identity();
  const typename Ctrl::ObserverState g = Ctrl::ObserverState::Zero();
  phi(2, 1) = nan;
  PR_CHECK(throws_invalid([&] { c.set_discretization(phi, g, g, 1e-4); }, "phi must be finite; entry (2, 1) is nan"));
  typename Ctrl::ObserverState bad_g = g;
  bad_g(0) = -inf;
  PR_CHECK(throws_invalid([&] { c.set_discretization(Ctrl::ObserverMatrix::Identity(), bad_g, g); }, "gv must be finite"));
  PR_CHECK(throws_invalid([&] { c.set_discretization(Ctrl::ObserverMatrix::Identity(), g, bad_g); }, "gy must be finite"));
  PR_CHECK(throws_invalid([&] { c.set_discretization(Ctrl::ObserverMatrix::Identity(), g, g, 0.0); }, "sample_time must be finite and > 0"));
  PR_CHECK(throws_invalid([&] { c.set_discretization(Ctrl::ObserverMatrix::Identity(), g, g, inf); }, "sample_time"));
  PR_CHECK(!c.discretized());
  c.set_discretization(Ctrl::ObserverMatrix::Identity(), g, g);  // sample time not known: NaN, accepted
  PR_CHECK(c.discretized() && std::isnan(c.sample_time()));
  // The observer state.
  bad_l = L;
  bad_l(Ctrl::NZ - 1) = nan;
  PR_CHECK(throws_invalid([&] { c.set_observer_state(bad_l); }, "z must be finite"));
  PR_CHECK(c.observer_state().allFinite());
  // The per-sample reference: every coefficient (values and derivatives up to r_i) kept as given.
  typename Ctrl::ReferenceState given;
  for (Eigen::Index k = 0; k < given.size(); ++k) given(k) = 0.1 * static_cast<double>(k + 1) - 0.35;
  c.set_reference_state(given);
  PR_CHECK(c.reference_state() == given);
  // The per-sample reference is not checked, but a non-finite one never reaches the plant.
  c.set_min_rcond(1e-12);
  c.reset(Eigen::Vector3d(0.1, 0.2, 0.3));
  typename Ctrl::ReferenceState r = Ctrl::ReferenceState::Zero();
  r(Ctrl::reference_offset[1]) = nan;
  c.set_reference_state(r);
  const typename Ctrl::Input u = c.step(Eigen::Vector3d(0.1, 0.2, 0.3));
  PR_CHECK((c.last_evaluation().status & pi_robust::kNonFiniteInput) != 0);
  PR_CHECK(u.allFinite() && c.observer_state().allFinite());
}

/// A missing sample counts, a good one resets the count, and the count stops at
/// kMaxConsecutiveMissing instead of overflowing (a long of 32 bits after 2.5 days at 10 kHz).
void missing_count_saturates() {
  using pi_robust::detail::kMaxConsecutiveMissing;
  using pi_robust::detail::next_missing_count;
  static_assert(kMaxConsecutiveMissing == 2147483647L, "the least LONG_MAX C and C++ allow");
  static_assert(next_missing_count(0, true) == 1 && next_missing_count(41, true) == 42, "a missing sample counts");
  static_assert(next_missing_count(41, false) == 0, "a good sample resets the count");
  static_assert(next_missing_count(kMaxConsecutiveMissing - 1, true) == kMaxConsecutiveMissing, "up to the cap");
  static_assert(next_missing_count(kMaxConsecutiveMissing, true) == kMaxConsecutiveMissing, "and no further");
  PR_CHECK(next_missing_count(kMaxConsecutiveMissing, false) == 0);
  // through step(): the paper's controller, a NaN sample twice, then a good one
  using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;
  Ctrl c(ThreeMassChain(), Ctrl::ObserverState::Constant(3.0), Ctrl::FeedbackGains::Constant(2.0),
         Ctrl::Output(0.25, 0.3));
  c.set_discretization(Ctrl::ObserverMatrix::Identity(), Ctrl::ObserverState::Zero(), Ctrl::ObserverState::Zero(), 1e-4);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  c.reset(Eigen::Vector3d(0.1, 0.2, 0.3));
  c.step(Eigen::Vector3d(nan, 0.2, 0.3));
  c.step(Eigen::Vector3d(0.1, nan, 0.3));
  PR_CHECK(c.consecutive_missing() == 2 && (c.last_evaluation().status & pi_robust::kMeasurementMissing) != 0);
  c.step(Eigen::Vector3d(0.1, 0.2, 0.3));
  PR_CHECK(c.consecutive_missing() == 0 && (c.last_evaluation().status & pi_robust::kMeasurementMissing) == 0);
}

}  // namespace

int main() {
  missing_count_saturates();
  check_controller<true>();
  check_controller<false>();
  configuration_checked<true>();
  configuration_checked<false>();
  return pi_robust_test::finish("test_controller");
}

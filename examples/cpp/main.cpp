// The paper's controller (section 5: eq. 26-32, PI-observers, disturbance rejection) in a
// fixed-rate sampled loop, the way a C++ user embeds pi_robust in a real-time task:
//
//   every Ts = 1e-4 s (10 kHz): read the displacements y_k, u_k = controller.step(y_k), hold u_k;
//   in between, the "plant" (here a simulation: RK4 at dt = 1e-5 s with the disturbances
//   d = (5, 10 sin 5t, 20 sin 10t)) moves on.
//
// The observers' exact zero-order-hold discretization is computed here from the gains, by a
// Taylor series with scaling and squaring of the balanced augmented matrix (what
// pi_robust.design.discretize_observer does with scipy's expm): design math, done once before
// the loop. Prints the tracking errors and the latency of controller.step(). Exits non-zero if
// the tracking errors after t = 1 s exceed 1e-3.

#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/models/three_mass_chain.hpp>
#include <pi_robust/rk4.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

/// exp(A): Taylor series of A / 2^s with ||A / 2^s||_inf <= 1/2, then s squarings.
MatrixXd expm(const MatrixXd& A) {
  const double norm = A.cwiseAbs().rowwise().sum().maxCoeff();
  const int s = norm > 0.5 ? static_cast<int>(std::ceil(std::log2(norm / 0.5))) : 0;
  const MatrixXd B = A / std::ldexp(1.0, s);
  MatrixXd term = MatrixXd::Identity(A.rows(), A.cols()), sum = term;
  for (int k = 1; k <= 30; ++k) {
    term = (term * B) / static_cast<double>(k);
    sum += term;
  }
  for (int i = 0; i < s; ++i) sum = (sum * sum).eval();
  return sum;
}

struct Zoh {
  MatrixXd phi;
  VectorXd gv, gy;
};

/// Exact ZOH discretization over ts of the PI-observer z' = (A_e - L C_e) z + B_e v + L y of a
/// chain of order r (n = r + 1 states), from exp([[F, B_e, L], [0, 0, 0]] ts). The chain is
/// balanced first by T = diag(1, w, w^2, ...), w = max |L_i|^(1/i): high-gain observers have
/// L_i ~ w^i (here up to 3e13), which the unbalanced matrix would turn into rounding noise.
Zoh discretize(int order, const VectorXd& L, double ts) {
  const int n = static_cast<int>(L.size());
  double w = 1.0;
  for (int i = 0; i < n; ++i) w = std::max(w, std::pow(std::abs(L(i)), 1.0 / (i + 1)));
  VectorXd t(n);
  for (int i = 0; i < n; ++i) t(i) = std::pow(w, i);
  MatrixXd M = MatrixXd::Zero(n + 2, n + 2);
  for (int i = 0; i + 1 < n; ++i) M(i, i + 1) = t(i + 1) / t(i);  // T^-1 A_e T
  for (int i = 0; i < n; ++i) {
    M(i, 0) -= L(i) / t(i);      // T^-1 (-L C_e) T, C_e T = C_e
    M(i, n + 1) = L(i) / t(i);   // T^-1 L
  }
  M(order - 1, n) = 1.0 / t(order - 1);  // T^-1 B_e
  const MatrixXd E = expm(M * ts);
  Zoh z;
  z.phi = t.asDiagonal() * E.topLeftCorner(n, n) * t.cwiseInverse().asDiagonal();
  z.gv = t.asDiagonal() * E.col(n).head(n);
  z.gy = t.asDiagonal() * E.col(n + 1).head(n);
  return z;
}

/// Gains putting all n observer poles on the Butterworth pattern of radius w: L_i = c_i w^i.
VectorXd butterworth_gains(int n, double w) {
  static const double c3[] = {2.0, 2.0, 1.0};
  static const double c5[] = {3.2360679774997897, 5.2360679774997897, 5.2360679774997897, 3.2360679774997897, 1.0};
  VectorXd L(n);
  for (int i = 0; i < n; ++i) L(i) = (n == 3 ? c3[i] : c5[i]) * std::pow(w, i + 1);
  return L;
}

}  // namespace

int main() {
  using Model = pi_robust::ThreeMassChain;
  using Controller = pi_robust::IoLinearizingController<Model, pi_robust::PiObservers>;
  constexpr int NZ = Controller::NZ;

  // ---- design (once, may allocate) ------------------------------------------------------
  const double ts = 1e-4, dt = 1e-5, t_final = 2.0, bandwidth = 500.0;
  const int substeps = static_cast<int>(std::lround(ts / dt));
  const Model model(0.5, 217.0, 63.5);  // nominal model = plant here
  Controller::FeedbackGains K;
  K << 100.0, 20.0, 6250000.0, 500000.0, 15000.0, 200.0;  // eq. 31, 32: (s+10)^2, (s+50)^4
  Controller::ObserverState L;
  Controller::ObserverMatrix phi = Controller::ObserverMatrix::Zero();
  Controller::ObserverState gv, gy;
  for (std::size_t k = 0; k < Controller::layout.dim.size(); ++k) {
    const int off = Controller::layout.offset[k], n = Controller::layout.dim[k];
    const VectorXd Lk = butterworth_gains(n, bandwidth);
    const Zoh d = discretize(Controller::layout.order[k], Lk, ts);
    L.segment(off, n) = Lk;
    phi.block(off, off, n, n) = d.phi;
    gv.segment(off, n) = d.gv;
    gy.segment(off, n) = d.gy;
  }
  Controller controller(model, L, K, Controller::Output(0.25, 0.3));
  controller.set_discretization(phi, gv, gy);

  // ---- the fixed-rate loop ---------------------------------------------------------------
  Model::State x = Model::State::Zero();
  controller.reset(x.head<3>());
  Model::Input u = Model::Input::Zero();
  Model::Disturbance d;
  pi_robust::Rk4<Model::NX> rk4;
  auto plant = [&](double t, const Model::State& s, Model::State& ds) {
    d << 5.0, 10.0 * std::sin(5.0 * t), 20.0 * std::sin(10.0 * t);
    model.dynamics(s, u, d, ds);
  };

  using Clock = std::chrono::steady_clock;
  const long samples = std::lround(t_final / ts);
  double latency_sum = 0.0, latency_max = 0.0, worst1 = 0.0, worst3 = 0.0;
  for (long k = 0; k < samples; ++k) {
    const double t = static_cast<double>(k) * ts;
    const Model::Position y = x.head<3>();  // the measured displacements
    const Clock::time_point start = Clock::now();
    u = controller.step(y);
    const double ns = std::chrono::duration<double, std::nano>(Clock::now() - start).count();
    latency_sum += ns;
    latency_max = std::max(latency_max, ns);
    if (t >= 1.0) {
      worst1 = std::max(worst1, std::abs(y(0) - 0.25));
      worst3 = std::max(worst3, std::abs(y(2) - 0.3));
    }
    for (int j = 0; j < substeps; ++j) rk4.step(plant, t + j * dt, dt, x);
  }

  Model::Disturbance d_hat;
  controller.disturbance_estimate(controller.observer_state(), controller.last_evaluation().x_hat, d_hat);
  std::printf("pi_robust paper loop: Ts = %g s (%ld samples), plant RK4 dt = %g s, observers at %g rad/s\n", ts,
              samples, dt, bandwidth);
  std::printf("final tracking errors at t = %g s: x1 - 0.25 = %+.3e, x3 - 0.3 = %+.3e\n", t_final, x(0) - 0.25,
              x(2) - 0.3);
  std::printf("max |error| for t >= 1 s:         x1: %.3e, x3: %.3e\n", worst1, worst3);
  std::printf("disturbance estimate d_hat = (%.3f, %.3f, %.3f), true d = (%.3f, %.3f, %.3f)\n", d_hat(0), d_hat(1),
              d_hat(2), 5.0, 10.0 * std::sin(5.0 * t_final), 20.0 * std::sin(10.0 * t_final));
  std::printf("controller.step() latency: mean %.1f ns, max %.1f ns (steady_clock, %ld calls, NZ = %d)\n",
              latency_sum / static_cast<double>(samples), latency_max, samples, NZ);
  const bool ok = worst1 < 1e-3 && worst3 < 1e-3;
  if (!ok) std::printf("FAILED: tracking error above 1e-3 after t = 1 s\n");
  return ok ? 0 : 1;
}

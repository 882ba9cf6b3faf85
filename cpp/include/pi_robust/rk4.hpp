#pragma once
// Classical fixed-step fourth-order Runge-Kutta over a callable, stages in a workspace.

#include <Eigen/Core>

namespace pi_robust {

/// Fixed-step RK4 for x' = f(t, x). The four stages and the stage point live in the object, so
/// a step performs no heap allocation for fixed N (for N = Eigen::Dynamic the workspace is
/// allocated once, in the constructor).
///
/// `f` is any callable `f(double t, const Vector& x, Vector& dx)` that writes the derivative.
/// S: the scalar type (double, or Lanes<W> for W systems side by side, lanes.hpp).
template <int N, class S = double>
class Rk4 {
 public:
  using Vector = Eigen::Matrix<S, N, 1>;

  explicit Rk4(Eigen::Index size = (N == Eigen::Dynamic ? 0 : N))
      : k1_(size), k2_(size), k3_(size), k4_(size), stage_(size) {}

  /// Advances x from t to t + h in place.
  template <class F>
  void step(F&& f, double t, double h, Vector& x) {
    const double half = 0.5 * h;
    step_on_grid([&](int k, const Vector& s, Vector& ds) { f(k == 0 ? t : (k == 1 ? t + half : t + h), s, ds); },
                 h, x);
  }

  /// The same step with the stage times passed as half-steps after the start of the step,
  /// k = 0, 1, 1, 2 (`f(int k, const Vector& x, Vector& dx)`): a loop on a fixed grid looks its
  /// signals up by index instead of by time (see SignalGrid).
  template <class F>
  void step_on_grid(F&& f, double h, Vector& x) {
    const double half = 0.5 * h;
    f(0, x, k1_);
    stage_ = x + half * k1_;
    f(1, stage_, k2_);
    stage_ = x + half * k2_;
    f(1, stage_, k3_);
    stage_ = x + h * k3_;
    f(2, stage_, k4_);
    x += (h / 6.0) * (k1_ + 2.0 * (k2_ + k3_) + k4_);
  }

 private:
  Vector k1_, k2_, k3_, k4_, stage_;
};

}  // namespace pi_robust

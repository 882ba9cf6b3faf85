#pragma once
// The high-gain PI-observer of one integrator chain (eq. 12) and, as the special case without a
// disturbance state, the plain Luenberger observer.
//
// For a chain y^(r) = v + d the extended observer state is z = [y^, y^', ..., y^(r-1), d^]:
//
//     z' = A_e z + B_e v + L (y - z_0),            A_e the (r+1)-shift, B_e = e_{r-1}
//
// and its exact zero-order-hold discretization over a sample time Ts (v and y held) is
//
//     z_{k+1} = Phi z_k + g_v v_k + g_y y_k,
//
// with Phi, g_v, g_y computed at design time (pi_robust.design.discretize_observer).

#include <Eigen/Core>

#include <limits>
#include <type_traits>

#include "attributes.hpp"
#include "checks.hpp"

namespace pi_robust {

/// Continuous derivative of one chain observer whose n = order + integral states start at z.
/// The shift structure is used directly: no matrix product. S: double or Lanes<W> (lanes.hpp).
template <class S>
inline void chain_observer_derivative(int order, bool integral, const S* gains, const S* z, const S& v,
                                      const S& y, S* dz) noexcept {
  const int n = order + (integral ? 1 : 0);
  const S e = y - z[0];
  for (int i = 0; i + 1 < n; ++i) dz[i] = z[i + 1] + gains[i] * e;
  dz[n - 1] = gains[n - 1] * e;
  dz[order - 1] += v;
}

/// Discrete update z_next = Phi z + g_v v + g_y y of one observer of n states. `phi` points at
/// element (0, 0) of the observer's block inside a column-major matrix of leading dimension ld.
template <class S>
inline void chain_observer_update(int n, const S* phi, int ld, const S* gv, const S* gy, const S* z, const S& v,
                                  const S& y, S* z_next) noexcept {
  PI_ROBUST_UNROLL
  for (int i = 0; i < n; ++i) {
    S acc = gv[i] * v + gy[i] * y;
    PI_ROBUST_UNROLL
    for (int j = 0; j < n; ++j) acc += phi[i + j * ld] * z[j];
    z_next[i] = acc;
  }
}

namespace detail {
/// The observer kinds that discretize the continuous chain observer exactly (ZOH): the state
/// update is z_next = Phi z + g_v w + g_y y, the derivative that of eq. 12.
template <bool Integral>
struct ZohChainObservers {
  static constexpr bool integral = Integral;  ///< carries a lumped-input (disturbance) state
  /// States of one observer of a chain of this order.
  static constexpr int dim(int order) noexcept { return order + (Integral ? 1 : 0); }
  template <class S>
  static void derivative(int order, const S* gains, const S* z, const S& w, const S& y, S* dz) noexcept {
    chain_observer_derivative(order, Integral, gains, z, w, y, dz);
  }
  template <class S>
  static void update(int n, const S* phi, int ld, const S* gv, const S* gy, const S* z, const S& w, const S& y,
                     S* z_next) noexcept {
    chain_observer_update(n, phi, ld, gv, gy, z, w, y, z_next);
  }
};
}  // namespace detail

/// Observer kinds: the policy types IoLinearizingController composes, one observer of the kind
/// per chain. A kind states whether it estimates the lumped input (`integral`), how many states
/// an observer of a chain of order r has (`dim`), its continuous derivative and its per-sample
/// update; its Python name is `name`. A new kind (e.g. a discrete-time current form) is one
/// more such type and one entry in Python's registry (pi_robust.controller.OBSERVER_KINDS).
struct PiObservers : detail::ZohChainObservers<true> {
  static constexpr const char* name = "pi";  ///< PI-observers (eq. 12): states and lumped input
};
/// The plain Luenberger observers of the classical comparison (Fig. 3): no disturbance state.
struct LuenbergerObservers : detail::ZohChainObservers<false> {
  static constexpr const char* name = "luenberger";
};
/// PiObservers (true) or LuenbergerObservers (false), for code that chooses by a flag.
template <bool Integral>
using ObserverKindFor = std::conditional_t<Integral, PiObservers, LuenbergerObservers>;

/// A stand-alone chain observer of order R with its own state, for C++ users who need one
/// observer rather than a whole controller. `Integral = false` is the Luenberger observer.
/// The constructor, `set_discretization` and `set_state` throw std::invalid_argument for
/// non-finite values (or a sample time not > 0);
/// `derivative` and `update` allocate nothing and throw nothing.
template <int R, bool Integral = true>
class PiObserver {
  static_assert(R >= 1, "a chain has order >= 1");

 public:
  static constexpr int order = R;
  static constexpr int size = R + (Integral ? 1 : 0);
  using Vector = Eigen::Matrix<double, size, 1>;
  using Matrix = Eigen::Matrix<double, size, size>;

  explicit PiObserver(const Vector& gains) : gains_(gains) {
    detail::require_finite(gains, "gains");
    z_.setZero();
    phi_.setIdentity();
    gv_.setZero();
    gy_.setZero();
  }

  /// Sets the exact ZOH discretization (from pi_robust.design.discretize_observer) and the
  /// sample time Ts [s] it was computed for, if known (NaN: not given).
  void set_discretization(const Matrix& phi, const Vector& gv, const Vector& gy,
                          double sample_time = std::numeric_limits<double>::quiet_NaN()) {
    detail::require_discretization(phi, gv, gy, sample_time);
    phi_ = phi;
    gv_ = gv;
    gy_ = gy;
    sample_time_ = sample_time;
    discretized_ = true;
  }
  bool discretized() const noexcept { return discretized_; }
  /// The sample time the discretization was computed for [s]; NaN if not given or not discretized.
  double sample_time() const noexcept { return sample_time_; }

  /// z' for the given state, input v and measurement y.
  void derivative(const Vector& z, double v, double y, Vector& dz) const noexcept {
    chain_observer_derivative(R, Integral, gains_.data(), z.data(), v, y, dz.data());
  }

  /// One sample of the discrete observer on the internal state. Returns false, and leaves the
  /// state as it is, before `set_discretization` (there is no update to apply yet).
  bool update(double v, double y) noexcept {
    if (!discretized_) return false;
    Vector next;
    chain_observer_update(size, phi_.data(), size, gv_.data(), gy_.data(), z_.data(), v, y,
                          next.data());
    z_ = next;
    return true;
  }

  const Vector& state() const noexcept { return z_; }
  void set_state(const Vector& z) {
    detail::require_finite(z, "z");
    z_ = z;
  }
  const Vector& gains() const noexcept { return gains_; }
  /// The disturbance estimate d^ (zero for the Luenberger observer).
  double disturbance() const noexcept { return Integral ? z_(size - 1) : 0.0; }

 private:
  Vector gains_;
  Vector z_;
  Matrix phi_;
  Vector gv_, gy_;
  double sample_time_ = std::numeric_limits<double>::quiet_NaN();
  bool discretized_ = false;
};

template <int R>
using LuenbergerObserver = PiObserver<R, false>;

}  // namespace pi_robust

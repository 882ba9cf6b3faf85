#pragma once
// Integrator chains: the normal form of one input-output linearized output (eq. 10, 11), and
// the layout of the observers that watch them.

#include <Eigen/Core>

#include "attributes.hpp"

#include <array>
#include <type_traits>
#include <utility>

namespace pi_robust {

/// A_r: the r x r shift matrix (eq. 11).
template <int R>
Eigen::Matrix<double, R, R> chain_a() {
  Eigen::Matrix<double, R, R> a = Eigen::Matrix<double, R, R>::Zero();
  for (int i = 0; i + 1 < R; ++i) a(i, i + 1) = 1.0;
  return a;
}

/// B_r = N_r: the last unit vector (eq. 11).
template <int R>
Eigen::Matrix<double, R, 1> chain_b() {
  Eigen::Matrix<double, R, 1> b = Eigen::Matrix<double, R, 1>::Zero();
  b(R - 1) = 1.0;
  return b;
}

/// C_r: the first unit row (eq. 11).
template <int R>
Eigen::Matrix<double, 1, R> chain_c() {
  Eigen::Matrix<double, 1, R> c = Eigen::Matrix<double, 1, R>::Zero();
  c(0) = 1.0;
  return c;
}

/// A_e = [[A_r, N_r], [0, 0]] of the PI-observer (eq. 12): the (r+1) x (r+1) shift matrix.
template <int R>
Eigen::Matrix<double, R + 1, R + 1> extended_chain_a() {
  return chain_a<R + 1>();
}

/// Sizes and offsets of a bank of chain observers stored in one flat state vector.
///
/// Observer k watches a chain of order `order[k]`; with a disturbance (integral) state its
/// state has order[k] + 1 entries, without it order[k]. Everything is constexpr so the loops
/// over the bank unroll.
template <std::size_t NO>
struct ObserverBankLayout {
  std::array<int, NO> order{};
  std::array<int, NO> dim{};
  std::array<int, NO> offset{};
  int size = 0;

  constexpr ObserverBankLayout(const std::array<int, NO>& orders, bool integral) {
    for (std::size_t k = 0; k < NO; ++k) {
      order[k] = orders[k];
      dim[k] = orders[k] + (integral ? 1 : 0);
      offset[k] = size;
      size += dim[k];
    }
  }
};

namespace detail {
template <class F, int... K>
constexpr void static_for_impl(F&& f, std::integer_sequence<int, K...>) {
  (f(std::integral_constant<int, K>{}), ...);
}
}  // namespace detail

/// Calls f(std::integral_constant<int, K>{}) for K = 0 .. N-1: a loop over the observers of a
/// bank whose index is a compile-time constant, so `layout.order[K]` etc. are constants in the
/// body and the per-observer loops have fixed trip counts (the compiler unrolls them).
template <int N, class F>
constexpr void static_for(F&& f) {
  detail::static_for_impl(f, std::make_integer_sequence<int, N>{});
}

namespace detail {
/// a[i] for an int index: sizes and layouts are int (as Eigen's), std::array wants size_t; one
/// cast here keeps -Wsign-conversion quiet in the headers a user compiles.
template <class T, std::size_t N>
constexpr const T& at(const std::array<T, N>& a, int i) noexcept {
  return a[static_cast<std::size_t>(i)];
}
template <class T, std::size_t N>
constexpr T& at(std::array<T, N>& a, int i) noexcept {
  return a[static_cast<std::size_t>(i)];
}
}  // namespace detail

}  // namespace pi_robust

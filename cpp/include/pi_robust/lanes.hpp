#pragma once
// Runs side by side in SIMD lanes: the scalar type Lanes<W> (W doubles, one per run) that the
// models, the controller and the batch's lane loops are instantiated with, next to double.
//
// The model and controller code is written once, generic over its scalar type S (the way Drake
// and pinocchio template on it): S = double is the scalar step of the real-time loop and of
// `simulate`, S = Lanes<W> steps W runs of the same model type together. Lanes<W> holds a GCC /
// Clang vector of W doubles, so its arithmetic is compiled into the vector instructions of the
// function's target (2 doubles per SSE2 instruction, 4 with AVX2, 8 with AVX-512). Written as
// plain loops over W doubles, left to the auto-vectorizer, the same lane loops ran no faster than
// one run at a time (measured: 406 against 423 ns per run-step at W = 8); with vectors, 99 ns at
// W = 4. A branch of the scalar code is a per-lane mask here
// (`select`, `all_of`), and the few operations that cannot be masked (pivoted elimination of a
// general N x N Gamma, a Newton reconstruction that stops when it converges, a least-squares
// solve) run lane by lane through the scalar code (`lane`, `set_lane`).
//
// Every operation of Lanes<W> is, in each lane, the IEEE operation of the scalar code, in the
// same order: a lane's result is bit-identical to the scalar run of the same data. The
// transcendental functions (sin, exp, ...) therefore call the C library lane by lane: Eigen 3.4
// has no vectorized double sin/cos (packet_traits<double>::HasSin is 0), and its vectorized
// exp/log differ from the C library in the last bit, which the high-gain observers amplify
// (gains up to 1e13) into differences far above 1e-12. Those functions are rare in the loop (the
// signal grid rotates its sines instead of evaluating them); the arithmetic is what vectorizes.

#include <Eigen/Core>

#include <cmath>
#include <cstddef>
#include <type_traits>

// The lane loops of width W are compiled for the instruction set whose vectors hold W doubles
// (GCC and Clang on x86-64 Linux): W = 2 for the portable baseline (SSE2), W = 4 with
// target("avx2"), W = 8 with target("avx512f"). The batch calls a width only on a CPU that has
// its instructions (max_lane_width), so one portable binary uses AVX-512 where it exists and
// runs on any x86-64. None of these targets enables FMA: no multiply-add is fused, and every
// lane computes exactly what the portable scalar code computes. Elsewhere (aarch64, macOS,
// MSVC) or when the whole build already targets a wider set, no attribute.
#if (defined(__x86_64__) || defined(__i386__)) && (defined(__GNUC__) || defined(__clang__)) && \
    defined(__linux__) && !defined(PI_ROBUST_NO_LANE_DISPATCH) && !defined(__AVX2__)
#define PI_ROBUST_LANE_ISA_DISPATCH 1
#endif

#if defined(PI_ROBUST_LANE_ISA_DISPATCH)
#define PI_ROBUST_LANE_TARGET_2
#define PI_ROBUST_LANE_TARGET_4 __attribute__((target("avx2")))
#define PI_ROBUST_LANE_TARGET_8 __attribute__((target("avx512f")))
#else
#define PI_ROBUST_LANE_TARGET_2
#define PI_ROBUST_LANE_TARGET_4
#define PI_ROBUST_LANE_TARGET_8
#endif

// A function of Lanes<4> arithmetic compiled twice, for AVX2 and for the portable target, the
// one the CPU has chosen when the program loads (GCC / Clang function multiversioning), with
// what it calls inlined into each: the signal grid's block evaluation (simulation.hpp). As for
// the lane loops, no FMA: every lane computes what the scalar code computes.
#if defined(PI_ROBUST_LANE_ISA_DISPATCH)
#define PI_ROBUST_LANE_CLONES_4 __attribute__((target_clones("avx2", "default"), flatten))
#elif defined(__GNUC__) || defined(__clang__)
#define PI_ROBUST_LANE_CLONES_4 __attribute__((flatten))
#else
#define PI_ROBUST_LANE_CLONES_4
#endif

namespace pi_robust {

#if defined(__GNUC__) || defined(__clang__)
#define PI_ROBUST_HAS_LANES 1

namespace detail {
/// The vector types of W lanes (GCC / Clang vector extensions): every operation on them is
/// compiled into the vector instructions of the function's target (4 SSE2 or 1 AVX-512
/// instruction for 8 doubles), not left to the auto-vectorizer.
template <int W>
struct LaneVectors {
  typedef double D __attribute__((vector_size(W * sizeof(double))));
  typedef long long M __attribute__((vector_size(W * sizeof(double))));
  typedef unsigned long long U __attribute__((vector_size(W * sizeof(double))));
};
}  // namespace detail

/// Per-lane truth values of a comparison of Lanes<W> (all bits set or none, per lane).
template <int W>
struct LaneMask {
  using M = typename detail::LaneVectors<W>::M;
  M m;
  LaneMask() = default;
  explicit LaneMask(bool b) noexcept : m(M{} - static_cast<long long>(b)) {}
  explicit LaneMask(const M& bits) noexcept : m(bits) {}
  bool operator[](int l) const noexcept { return m[l] != 0; }
  void set(int l, bool b) noexcept { m[l] = b ? -1LL : 0LL; }
};

template <int W>
inline LaneMask<W> operator&(const LaneMask<W>& a, const LaneMask<W>& b) noexcept {
  return LaneMask<W>(a.m & b.m);
}
template <int W>
inline LaneMask<W> operator|(const LaneMask<W>& a, const LaneMask<W>& b) noexcept {
  return LaneMask<W>(a.m | b.m);
}
template <int W>
inline LaneMask<W> operator!(const LaneMask<W>& a) noexcept {
  return LaneMask<W>(~a.m);
}
template <int W>
inline LaneMask<W>& operator&=(LaneMask<W>& a, const LaneMask<W>& b) noexcept {
  return a = a & b;
}
template <int W>
inline LaneMask<W>& operator|=(LaneMask<W>& a, const LaneMask<W>& b) noexcept {
  return a = a | b;
}

/// Per-lane ControlStatus flags (the controller's `unsigned` status, one per lane).
template <int W>
struct LaneStatus {
  using U = typename detail::LaneVectors<W>::U;
  U s;
  LaneStatus() noexcept : s(U{}) {}
  explicit LaneStatus(unsigned v) noexcept : s(U{} + static_cast<unsigned long long>(v)) {}
  explicit LaneStatus(const U& bits) noexcept : s(bits) {}
  unsigned operator[](int l) const noexcept { return static_cast<unsigned>(s[l]); }
  void set(int l, unsigned v) noexcept { s[l] = v; }
  LaneStatus& operator|=(const LaneStatus& o) noexcept {
    s |= o.s;
    return *this;
  }
  LaneStatus& operator|=(unsigned v) noexcept {
    s |= static_cast<unsigned long long>(v);
    return *this;
  }
};

/// W doubles, one per run, with the arithmetic of double lane by lane.
template <int W>
struct Lanes {
  static_assert(W >= 2 && (W & (W - 1)) == 0, "Lanes<W>: W must be a power of two >= 2");
  static constexpr int width = W;
  using D = typename detail::LaneVectors<W>::D;
  D v;

  Lanes() = default;
  /// Every lane s (implicit: constants of the scalar code become broadcasts).
  Lanes(double s) noexcept : v(D{} + s) {}  // NOLINT(google-explicit-constructor)
  explicit Lanes(const D& d) noexcept : v(d) {}
  double operator[](int l) const noexcept { return v[l]; }
  void set(int l, double x) noexcept { v[l] = x; }

  Lanes& operator+=(const Lanes& o) noexcept { v += o.v; return *this; }
  Lanes& operator-=(const Lanes& o) noexcept { v -= o.v; return *this; }
  Lanes& operator*=(const Lanes& o) noexcept { v *= o.v; return *this; }
  Lanes& operator/=(const Lanes& o) noexcept { v /= o.v; return *this; }
  Lanes& operator+=(double o) noexcept { v += o; return *this; }
  Lanes& operator-=(double o) noexcept { v -= o; return *this; }
  Lanes& operator*=(double o) noexcept { v *= o; return *this; }
  Lanes& operator/=(double o) noexcept { v /= o; return *this; }
};

#define PI_ROBUST_LANES_BINARY(op)                                                              \
  template <int W>                                                                              \
  inline Lanes<W> operator op(const Lanes<W>& a, const Lanes<W>& b) noexcept {                  \
    return Lanes<W>(a.v op b.v);                                                                \
  }                                                                                             \
  template <int W>                                                                              \
  inline Lanes<W> operator op(const Lanes<W>& a, double b) noexcept {                           \
    return Lanes<W>(a.v op b);                                                                  \
  }                                                                                             \
  template <int W>                                                                              \
  inline Lanes<W> operator op(double a, const Lanes<W>& b) noexcept {                           \
    return Lanes<W>(a op b.v);                                                                  \
  }
PI_ROBUST_LANES_BINARY(+)
PI_ROBUST_LANES_BINARY(-)
PI_ROBUST_LANES_BINARY(*)
PI_ROBUST_LANES_BINARY(/)
#undef PI_ROBUST_LANES_BINARY

template <int W>
inline Lanes<W> operator-(const Lanes<W>& a) noexcept {
  return Lanes<W>(-a.v);
}
template <int W>
inline const Lanes<W>& operator+(const Lanes<W>& a) noexcept {
  return a;
}

#define PI_ROBUST_LANES_COMPARE(op)                                                                     \
  template <int W>                                                                                      \
  inline LaneMask<W> operator op(const Lanes<W>& a, const Lanes<W>& b) noexcept {                       \
    return LaneMask<W>((typename LaneMask<W>::M)(a.v op b.v));                                          \
  }                                                                                                     \
  template <int W>                                                                                      \
  inline LaneMask<W> operator op(const Lanes<W>& a, double b) noexcept {                                \
    return LaneMask<W>((typename LaneMask<W>::M)(a.v op(typename Lanes<W>::D{} + b)));                  \
  }                                                                                                     \
  template <int W>                                                                                      \
  inline LaneMask<W> operator op(double a, const Lanes<W>& b) noexcept {                                \
    return LaneMask<W>((typename LaneMask<W>::M)((typename Lanes<W>::D{} + a) op b.v));                 \
  }
PI_ROBUST_LANES_COMPARE(<)
PI_ROBUST_LANES_COMPARE(<=)
PI_ROBUST_LANES_COMPARE(>)
PI_ROBUST_LANES_COMPARE(>=)
PI_ROBUST_LANES_COMPARE(==)
PI_ROBUST_LANES_COMPARE(!=)
#undef PI_ROBUST_LANES_COMPARE

#else  // no vector extensions: no lanes (the batch steps every run alone)
template <int W>
struct Lanes;
template <int W>
struct LaneMask;
template <int W>
struct LaneStatus;
#endif

// ---- what generic code needs of its scalar type, for double and for Lanes<W> ----------------

/// The scalar type's lane count, mask and status types.
template <class S>
struct ScalarTraits {
  static constexpr int width = 1;
  using Mask = bool;
  using Status = unsigned;
};
template <int W>
struct ScalarTraits<Lanes<W>> {
  static constexpr int width = W;
  using Mask = LaneMask<W>;
  using Status = LaneStatus<W>;
};
template <class S>
using MaskOf = typename ScalarTraits<S>::Mask;
template <class S>
using StatusOf = typename ScalarTraits<S>::Status;
template <class S>
inline constexpr bool is_lanes_v = ScalarTraits<S>::width > 1;
template <class S>
inline constexpr int lane_width_v = ScalarTraits<S>::width;

inline bool all_of(bool m) noexcept { return m; }
inline bool any_of(bool m) noexcept { return m; }
template <int W>
inline bool all_of(const LaneMask<W>& m) noexcept {
  long long r = -1;
  for (int l = 0; l < W; ++l) r &= m.m[l];
  return r != 0;
}
template <int W>
inline bool any_of(const LaneMask<W>& m) noexcept {
  long long r = 0;
  for (int l = 0; l < W; ++l) r |= m.m[l];
  return r != 0;
}

/// m ? a : b, per lane.
inline double select(bool m, double a, double b) noexcept { return m ? a : b; }
template <int W>
inline Lanes<W> select(const LaneMask<W>& m, const Lanes<W>& a, const Lanes<W>& b) noexcept {
  return Lanes<W>(m.m ? a.v : b.v);
}
/// The same for fixed-size Eigen vectors and matrices, coefficient by coefficient.
template <class M, class Derived>
inline void select_into(const M& mask, const Eigen::MatrixBase<Derived>& a, Eigen::MatrixBase<Derived>& target) noexcept {
  for (Eigen::Index i = 0; i < target.size(); ++i)
    target.derived().coeffRef(i) = select(mask, a.derived().coeff(i), target.derived().coeff(i));
}

/// `bits` where m holds, 0 elsewhere (a status flag per lane).
inline unsigned flag(bool m, unsigned bits) noexcept { return m ? bits : 0u; }
template <int W>
inline LaneStatus<W> flag(const LaneMask<W>& m, unsigned bits) noexcept {
  return LaneStatus<W>((typename LaneStatus<W>::U)m.m & static_cast<unsigned long long>(bits));
}
/// Where a status has none of `bits`.
inline bool none_of_flags(unsigned s, unsigned bits) noexcept { return (s & bits) == 0u; }
template <int W>
inline LaneMask<W> none_of_flags(const LaneStatus<W>& s, unsigned bits) noexcept {
  const typename LaneStatus<W>::U masked = s.s & static_cast<unsigned long long>(bits);
  return LaneMask<W>((typename LaneMask<W>::M)(masked == 0ULL));
}

/// Lane l of a scalar (double: itself) and its assignment.
inline double lane(double a, int) noexcept { return a; }
template <int W>
inline double lane(const Lanes<W>& a, int l) noexcept {
  return a[l];
}
inline void set_lane(double& a, int, double value) noexcept { a = value; }
template <int W>
inline void set_lane(Lanes<W>& a, int l, double value) noexcept {
  a.set(l, value);
}
inline bool lane(bool m, int) noexcept { return m; }
template <int W>
inline bool lane(const LaneMask<W>& m, int l) noexcept {
  return m[l];
}
inline unsigned lane(unsigned s, int) noexcept { return s; }
template <int W>
inline unsigned lane(const LaneStatus<W>& s, int l) noexcept {
  return s[l];
}
inline void set_lane(unsigned& s, int, unsigned value) noexcept { s = value; }
template <int W>
inline void set_lane(LaneStatus<W>& s, int l, unsigned value) noexcept {
  s.set(l, value);
}
inline void set_lane(bool& m, int, bool value) noexcept { m = value; }
template <int W>
inline void set_lane(LaneMask<W>& m, int l, bool value) noexcept {
  m.set(l, value);
}

/// Lane l of a fixed-size Eigen matrix of S, as the same matrix of double.
template <class Derived>
inline Eigen::Matrix<double, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime> lane_of(
    const Eigen::MatrixBase<Derived>& a, int l) noexcept {
  Eigen::Matrix<double, Derived::RowsAtCompileTime, Derived::ColsAtCompileTime> r;
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    for (Eigen::Index j = 0; j < a.cols(); ++j) r(i, j) = lane(a.derived().coeff(i, j), l);
  return r;
}
/// Sets lane l of a fixed-size Eigen matrix of S from the same matrix of double.
template <class Derived, class Other>
inline void set_lane_of(Eigen::MatrixBase<Derived>& a, int l, const Eigen::MatrixBase<Other>& value) noexcept {
  for (Eigen::Index i = 0; i < a.rows(); ++i)
    for (Eigen::Index j = 0; j < a.cols(); ++j) set_lane(a.derived().coeffRef(i, j), l, value.derived().coeff(i, j));
}

/// Whether every entry is finite, per lane (double: one bool).
template <class Derived>
inline MaskOf<typename Derived::Scalar> all_finite(const Eigen::MatrixBase<Derived>& a) noexcept {
  using S = typename Derived::Scalar;
  if constexpr (is_lanes_v<S>) {
    // x - x is +0 for a finite x and NaN otherwise, and one NaN makes the sum NaN: one
    // comparison per lane vector instead of one per entry (each is a mask conversion under
    // AVX-512: with a comparison per entry the W = 8 loop took 140 ns per run-step, with this
    // 101, bench/cpp/bench_lanes).
    S acc(0.0);
    for (Eigen::Index i = 0; i < a.size(); ++i) acc += a.derived().coeff(i) - a.derived().coeff(i);
    return acc == 0.0;
  } else {
    return a.allFinite();
  }
}
/// Whether every entry satisfies |a_i| <= bound, per lane (false for NaN).
template <class Derived>
inline MaskOf<typename Derived::Scalar> all_within(const Eigen::MatrixBase<Derived>& a, double bound) noexcept {
  using S = typename Derived::Scalar;
  if constexpr (is_lanes_v<S>) {
    // The same with two comparisons: the largest |a_i| against the bound, and the sum of the
    // |a_i|, which is NaN exactly when an entry is (a sum of non-negative terms: inf stays inf).
    S sum(0.0), peak(0.0);
    for (Eigen::Index i = 0; i < a.size(); ++i) {
      const S m = abs(a.derived().coeff(i));
      sum += m;
      peak = max(peak, m);
    }
    return (sum == sum) & (peak <= bound);
  } else {
    return (a.array().abs() <= bound).all();
  }
}

/// Whether a value is finite, per lane.
inline bool is_finite(double a) noexcept { return std::isfinite(a); }
template <int W>
inline LaneMask<W> is_finite(const Lanes<W>& a) noexcept {
  return a - a == 0.0;  // NaN - NaN and inf - inf are NaN
}

// ---- math functions lane by lane (found by argument-dependent lookup from generic code) -------

/// |a| per lane: the sign bit cleared, as std::abs does (also for -0 and NaN).
template <int W>
inline Lanes<W> abs(const Lanes<W>& a) noexcept {
  using U = typename LaneStatus<W>::U;
  return Lanes<W>((typename Lanes<W>::D)((U)a.v & 0x7fffffffffffffffULL));
}

#define PI_ROBUST_LANES_UNARY(fn)                                \
  template <int W>                                               \
  inline Lanes<W> fn(const Lanes<W>& a) noexcept {               \
    Lanes<W> r;                                                  \
    for (int l = 0; l < W; ++l) r.set(l, std::fn(a[l]));         \
    return r;                                                    \
  }
PI_ROBUST_LANES_UNARY(sqrt)
PI_ROBUST_LANES_UNARY(cbrt)
PI_ROBUST_LANES_UNARY(sin)
PI_ROBUST_LANES_UNARY(cos)
PI_ROBUST_LANES_UNARY(tan)
PI_ROBUST_LANES_UNARY(asin)
PI_ROBUST_LANES_UNARY(acos)
PI_ROBUST_LANES_UNARY(atan)
PI_ROBUST_LANES_UNARY(sinh)
PI_ROBUST_LANES_UNARY(cosh)
PI_ROBUST_LANES_UNARY(tanh)
PI_ROBUST_LANES_UNARY(asinh)
PI_ROBUST_LANES_UNARY(acosh)
PI_ROBUST_LANES_UNARY(atanh)
PI_ROBUST_LANES_UNARY(exp)
PI_ROBUST_LANES_UNARY(expm1)
PI_ROBUST_LANES_UNARY(log)
PI_ROBUST_LANES_UNARY(log1p)
PI_ROBUST_LANES_UNARY(log2)
PI_ROBUST_LANES_UNARY(log10)
PI_ROBUST_LANES_UNARY(floor)
PI_ROBUST_LANES_UNARY(ceil)
PI_ROBUST_LANES_UNARY(erf)
#undef PI_ROBUST_LANES_UNARY

#define PI_ROBUST_LANES_BINARY_FN(fn)                                              \
  template <int W>                                                                 \
  inline Lanes<W> fn(const Lanes<W>& a, const Lanes<W>& b) noexcept {              \
    Lanes<W> r;                                                                    \
    for (int l = 0; l < W; ++l) r.set(l, std::fn(a[l], b[l]));                     \
    return r;                                                                      \
  }                                                                                \
  template <int W>                                                                 \
  inline Lanes<W> fn(const Lanes<W>& a, double b) noexcept {                       \
    Lanes<W> r;                                                                    \
    for (int l = 0; l < W; ++l) r.set(l, std::fn(a[l], b));                        \
    return r;                                                                      \
  }                                                                                \
  template <int W>                                                                 \
  inline Lanes<W> fn(double a, const Lanes<W>& b) noexcept {                       \
    Lanes<W> r;                                                                    \
    for (int l = 0; l < W; ++l) r.set(l, std::fn(a, b[l]));                        \
    return r;                                                                      \
  }
PI_ROBUST_LANES_BINARY_FN(pow)
PI_ROBUST_LANES_BINARY_FN(atan2)
PI_ROBUST_LANES_BINARY_FN(hypot)
PI_ROBUST_LANES_BINARY_FN(fmod)
#undef PI_ROBUST_LANES_BINARY_FN

/// std::max / std::min per lane (the same operand order: max(a, b) is b where a < b).
inline double max(double a, double b) noexcept { return a < b ? b : a; }
inline double min(double a, double b) noexcept { return b < a ? b : a; }
template <int W>
inline Lanes<W> max(const Lanes<W>& a, const Lanes<W>& b) noexcept {
  return select(a < b, b, a);
}
template <int W>
inline Lanes<W> min(const Lanes<W>& a, const Lanes<W>& b) noexcept {
  return select(b < a, b, a);
}

#if defined(PI_ROBUST_LANE_ISA_DISPATCH) && defined(__OPTIMIZE__)
// ---- W = 8: the comparisons and the mask logic compiled for AVX-512 --------------------------
// The templates above are compiled for the portable target. For W = 8 that is not enough:
// GCC 12 gives a comparison of 512-bit vectors made in a portable function and combined with
// another mask (`(a == 0) | (b == 0)`, then `select`) one scalar comparison per lane, even once
// it is inlined into the AVX-512 loop (seen in the assembly: 16 `vucomisd` for one `select`).
// These overloads of the same operations carry the AVX-512 target, so inlined into the W = 8
// loop they are `vcmppd`, mask and blend instructions. They take precedence over the templates
// (non-template, exact match). Like the rest of the W = 8 code, they run only where
// max_lane_width() is 8. Measured (bench/cpp/bench_lanes, 256 runs, 1 thread): the W = 8 loop
// took 101 ns per run-step without them, 72 with them (W = 4: 116).
// gnu_inline: the body serves inlining only and no out-of-line copy is ever emitted, so a call
// that is not inlined into AVX-512 code (a portable function calling one: its vectors would
// then be passed with another ABI) fails to link instead of running wrong. Only in optimized
// builds, where the flattened W = 8 loop inlines them (at -O0 the templates above serve).
#define PI_ROBUST_LANE8_INLINE PI_ROBUST_LANE_TARGET_8 __attribute__((gnu_inline)) inline
#define PI_ROBUST_LANES8_COMPARE(op)                                                                   \
  PI_ROBUST_LANE8_INLINE LaneMask<8> operator op(const Lanes<8>& a, const Lanes<8>& b) noexcept { \
    return LaneMask<8>((LaneMask<8>::M)(a.v op b.v));                                                   \
  }                                                                                                    \
  PI_ROBUST_LANE8_INLINE LaneMask<8> operator op(const Lanes<8>& a, double b) noexcept {        \
    return LaneMask<8>((LaneMask<8>::M)(a.v op(Lanes<8>::D{} + b)));                                     \
  }                                                                                                    \
  PI_ROBUST_LANE8_INLINE LaneMask<8> operator op(double a, const Lanes<8>& b) noexcept {        \
    return LaneMask<8>((LaneMask<8>::M)((Lanes<8>::D{} + a) op b.v));                                    \
  }
PI_ROBUST_LANES8_COMPARE(<)
PI_ROBUST_LANES8_COMPARE(<=)
PI_ROBUST_LANES8_COMPARE(>)
PI_ROBUST_LANES8_COMPARE(>=)
PI_ROBUST_LANES8_COMPARE(==)
PI_ROBUST_LANES8_COMPARE(!=)
#undef PI_ROBUST_LANES8_COMPARE
PI_ROBUST_LANE8_INLINE LaneMask<8> operator&(const LaneMask<8>& a, const LaneMask<8>& b) noexcept {
  return LaneMask<8>(a.m & b.m);
}
PI_ROBUST_LANE8_INLINE LaneMask<8> operator|(const LaneMask<8>& a, const LaneMask<8>& b) noexcept {
  return LaneMask<8>(a.m | b.m);
}
PI_ROBUST_LANE8_INLINE LaneMask<8> operator!(const LaneMask<8>& a) noexcept { return LaneMask<8>(~a.m); }
PI_ROBUST_LANE8_INLINE LaneMask<8>& operator&=(LaneMask<8>& a, const LaneMask<8>& b) noexcept {
  return a = a & b;
}
PI_ROBUST_LANE8_INLINE LaneMask<8>& operator|=(LaneMask<8>& a, const LaneMask<8>& b) noexcept {
  return a = a | b;
}
PI_ROBUST_LANE8_INLINE Lanes<8> select(const LaneMask<8>& m, const Lanes<8>& a, const Lanes<8>& b) noexcept {
  return Lanes<8>(m.m ? a.v : b.v);
}
PI_ROBUST_LANE8_INLINE LaneStatus<8> flag(const LaneMask<8>& m, unsigned bits) noexcept {
  return LaneStatus<8>((LaneStatus<8>::U)m.m & static_cast<unsigned long long>(bits));
}
PI_ROBUST_LANE8_INLINE LaneMask<8> none_of_flags(const LaneStatus<8>& s, unsigned bits) noexcept {
  const LaneStatus<8>::U masked = s.s & static_cast<unsigned long long>(bits);
  return LaneMask<8>((LaneMask<8>::M)(masked == 0ULL));
}
PI_ROBUST_LANE8_INLINE Lanes<8> max(const Lanes<8>& a, const Lanes<8>& b) noexcept {
  return Lanes<8>(a.v < b.v ? b.v : a.v);
}
PI_ROBUST_LANE8_INLINE Lanes<8> min(const Lanes<8>& a, const Lanes<8>& b) noexcept {
  return Lanes<8>(b.v < a.v ? b.v : a.v);
}
#undef PI_ROBUST_LANE8_INLINE
#endif

/// The math functions generated model code calls (`math::sin(x)`): std's for double, the lane
/// versions above for Lanes<W>.
namespace math {
using std::abs, std::sqrt, std::cbrt, std::sin, std::cos, std::tan, std::asin, std::acos, std::atan, std::sinh,
    std::cosh, std::tanh, std::asinh, std::acosh, std::atanh, std::exp, std::expm1, std::log, std::log1p, std::log2,
    std::log10, std::floor, std::ceil, std::erf, std::pow, std::atan2, std::hypot, std::fmod;
using pi_robust::abs, pi_robust::sqrt, pi_robust::cbrt, pi_robust::sin, pi_robust::cos, pi_robust::tan,
    pi_robust::asin, pi_robust::acos, pi_robust::atan, pi_robust::sinh, pi_robust::cosh, pi_robust::tanh,
    pi_robust::asinh, pi_robust::acosh, pi_robust::atanh, pi_robust::exp, pi_robust::expm1, pi_robust::log,
    pi_robust::log1p, pi_robust::log2, pi_robust::log10, pi_robust::floor, pi_robust::ceil, pi_robust::erf,
    pi_robust::pow, pi_robust::atan2, pi_robust::hypot, pi_robust::fmod;
}  // namespace math

// ---- run-time choice of the lane width ------------------------------------------------------

/// The lane widths this CPU runs at its own speed: 2 always (SSE2, NEON), 4 with AVX2, 8 with
/// AVX-512 (portable x86-64 Linux builds with GCC or Clang, chosen at run time; a build for one
/// instruction set, e.g. -march=native, by what it was compiled for; elsewhere 2).
inline int max_lane_width() noexcept {
#if defined(PI_ROBUST_LANE_ISA_DISPATCH)
  if (__builtin_cpu_supports("avx512f")) return 8;
  if (__builtin_cpu_supports("avx2")) return 4;
#elif defined(__AVX512F__)  // a build for the machine (-march=native): its own vectors
  return 8;
#elif defined(__AVX2__)
  return 4;
#endif
  return 2;
}

/// The lane width the batch uses by default: the widest this CPU runs, max_lane_width().
/// Measured on this project's AVX-512 machine (bench/cpp/bench_lanes, the paper's loop, 256
/// runs, 1 thread, in one process): about 72 ns per run-step with W = 8, 116 with W = 4, 325
/// one run at a time. (Before the W = 8 comparisons were compiled for AVX-512, W = 8 was the
/// slower one, and the default was 4.) A batch of fewer runs than W fills the spare lanes with
/// copies, so for a handful of runs a narrower `lanes` can be faster.
inline int default_lane_width() noexcept { return max_lane_width(); }

/// The instruction set the lanes of width W are compiled for: "sse2" (or the portable build's),
/// "avx2" for W = 4, "avx512f" for W = 8 (see PI_ROBUST_LANE_TARGET).
inline const char* lane_isa(int width) noexcept {
#if defined(PI_ROBUST_LANE_ISA_DISPATCH)
  if (width >= 8) return "avx512f";
  if (width >= 4) return "avx2";
  return "sse2";
#else
  (void)width;
  return "the build's own";  // a build for one instruction set (e.g. -march=native), or not x86-64
#endif
}

}  // namespace pi_robust

namespace Eigen {
/// Lanes<W> as an Eigen scalar: fixed-size matrices of it hold W runs' vectors side by side.
template <int W>
struct NumTraits<pi_robust::Lanes<W>> : NumTraits<double> {
  using Real = pi_robust::Lanes<W>;
  using NonInteger = pi_robust::Lanes<W>;
  using Nested = pi_robust::Lanes<W>;
  using Literal = double;
  enum {
    IsComplex = 0,
    IsInteger = 0,
    IsSigned = 1,
    RequireInitialization = 0,
    ReadCost = W,
    AddCost = W,
    MulCost = W
  };
};
template <int W, typename BinaryOp>
struct ScalarBinaryOpTraits<pi_robust::Lanes<W>, double, BinaryOp> {
  using ReturnType = pi_robust::Lanes<W>;
};
template <int W, typename BinaryOp>
struct ScalarBinaryOpTraits<double, pi_robust::Lanes<W>, BinaryOp> {
  using ReturnType = pi_robust::Lanes<W>;
};
}  // namespace Eigen

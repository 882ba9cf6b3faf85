#pragma once
// Shared helpers of the C++ tests: a tiny check/report harness (no framework), a reference
// matrix exponential (Taylor series with scaling and squaring, written here so that the tests
// do not depend on the code they check), the exact ZOH discretization of a chain observer built
// on it, and the paper's gains (Butterworth observers, eq. 31-32 feedback).

#include <Eigen/Core>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace pi_robust_test {

// ---- checks ---------------------------------------------------------------------------------

struct Tally {
  int passed = 0;
  int failed = 0;
};

inline Tally& tally() {
  static Tally t;
  return t;
}

/// Counts one check; prints `what` if it failed. (A const char* overload, so that a plain
/// PR_CHECK allocates nothing: test_no_malloc counts heap allocations.)
inline bool record(bool ok, const char* file, int line, const char* what) {
  if (ok) {
    ++tally().passed;
  } else {
    ++tally().failed;
    std::fprintf(stderr, "%s:%d: CHECK FAILED: %s\n", file, line, what);
  }
  return ok;
}
inline bool record(bool ok, const char* file, int line, const std::string& what) {
  return record(ok, file, line, what.c_str());
}

template <class... Args>
std::string fmt(const char* format, Args... args) {
  char buf[256];
  std::snprintf(buf, sizeof buf, format, args...);
  return buf;
}

/// True if fn() throws std::invalid_argument whose message contains `needle` (prints the
/// message it got otherwise, to make a failed check readable).
template <class F>
bool throws_invalid(F&& fn, const std::string& needle) {
  try {
    fn();
  } catch (const std::invalid_argument& e) {
    if (std::string(e.what()).find(needle) != std::string::npos) return true;
    std::fprintf(stderr, "invalid_argument without '%s': %s\n", needle.c_str(), e.what());
    return false;
  }
  std::fprintf(stderr, "no invalid_argument (expected one with '%s')\n", needle.c_str());
  return false;
}

/// Prints the closing line and returns the process exit code.
inline int finish(const char* name) {
  const Tally& t = tally();
  std::printf("%s: %d passed, %d failed\n", name, t.passed, t.failed);
  if (t.passed == 0) {
    std::printf("%s: no check ran\n", name);
    return 1;
  }
  return t.failed == 0 ? 0 : 1;
}

}  // namespace pi_robust_test

#define PR_CHECK(cond) ::pi_robust_test::record(static_cast<bool>(cond), __FILE__, __LINE__, #cond)

/// |a - b| <= tol (NaN fails).
#define PR_CHECK_NEAR(a, b, tol) \
  ::pi_robust_test::check_near((a), (b), (tol), #a " ~ " #b, __FILE__, __LINE__)

/// Matrices/vectors of equal shape: max |A - B| <= tol (NaN fails).
#define PR_CHECK_MAT_NEAR(A, B, tol) \
  ::pi_robust_test::check_mat_near((A), (B), (tol), #A " ~ " #B, __FILE__, __LINE__)

namespace pi_robust_test {

inline bool check_near(double a, double b, double tol, const char* what, const char* file, int line) {
  const bool ok = std::abs(a - b) <= tol;
  if (ok) return record(true, file, line, what);
  return record(false, file, line, std::string(what) + ": " + fmt("%.17g vs %.17g (tol %.3g)", a, b, tol));
}

template <class X, class Y>
bool check_mat_near(const Eigen::MatrixBase<X>& a, const Eigen::MatrixBase<Y>& b, double tol, const char* what,
                    const char* file, int line) {
  if (a.rows() != b.rows() || a.cols() != b.cols())
    return record(false, file, line,
                  std::string(what) + ": " + fmt("shapes %ldx%ld vs %ldx%ld", static_cast<long>(a.rows()),
                                                 static_cast<long>(a.cols()), static_cast<long>(b.rows()),
                                                 static_cast<long>(b.cols())));
  const double err = a.size() == 0 ? 0.0 : (a.derived() - b.derived()).cwiseAbs().maxCoeff();
  if (err <= tol) return record(true, file, line, what);
  return record(false, file, line, std::string(what) + ": " + fmt("max abs diff %.3g (tol %.3g)", err, tol));
}

}  // namespace pi_robust_test

namespace pi_robust_test {

using Eigen::MatrixXd;
using Eigen::VectorXd;

// ---- reference matrix exponential -----------------------------------------------------------

/// exp(A) by a Taylor series on A / 2^s (||A / 2^s||_inf <= 1/2) followed by s squarings.
inline MatrixXd expm_taylor(const MatrixXd& A) {
  const double norm = A.cwiseAbs().rowwise().sum().maxCoeff();
  int s = 0;
  if (norm > 0.5) s = static_cast<int>(std::ceil(std::log2(norm / 0.5)));
  const MatrixXd B = A / std::ldexp(1.0, s);
  const Eigen::Index n = A.rows();
  MatrixXd term = MatrixXd::Identity(n, n), sum = MatrixXd::Identity(n, n);
  for (int k = 1; k <= 40; ++k) {
    term = (term * B) / static_cast<double>(k);
    sum += term;
    if (term.cwiseAbs().maxCoeff() <= 1e-18 * sum.cwiseAbs().maxCoeff()) break;
  }
  for (int i = 0; i < s; ++i) sum = (sum * sum).eval();
  return sum;
}

/// The continuous chain observer as matrices: z' = F z + B v + L y, F = A - L C (eq. 12).
struct ChainMatrices {
  MatrixXd A, F;
  VectorXd B, L;
  Eigen::RowVectorXd C;
};

inline ChainMatrices chain_matrices(int order, bool integral, const VectorXd& gains) {
  const int n = order + (integral ? 1 : 0);
  ChainMatrices m;
  m.A = MatrixXd::Zero(n, n);
  for (int i = 0; i + 1 < n; ++i) m.A(i, i + 1) = 1.0;
  m.B = VectorXd::Zero(n);
  m.B(order - 1) = 1.0;  // v enters the r-th state (B_e = [N_r; 0])
  m.C = Eigen::RowVectorXd::Zero(n);
  m.C(0) = 1.0;
  m.L = gains;
  m.F = m.A - m.L * m.C;
  return m;
}

struct Discretization {
  MatrixXd phi;
  VectorXd gv, gy;
};

/// Exact ZOH discretization over ts, from exp([[F, B, L], [0, 0, 0]] ts). The chain is first
/// balanced by T = diag(1, s, s^2, ...), s = max |L_i|^(1/i): T^-1 F T = s (A - (L_i / s^i) C),
/// whose norm is O(s), so high-gain observers (L_5 ~ 1e13) stay well conditioned.
inline Discretization discretize_chain(int order, bool integral, const VectorXd& gains, double ts) {
  const ChainMatrices c = chain_matrices(order, integral, gains);
  const Eigen::Index n = c.F.rows();
  double s = 1.0;
  for (Eigen::Index i = 0; i < n; ++i)
    s = std::max(s, std::pow(std::abs(gains(i)), 1.0 / static_cast<double>(i + 1)));
  VectorXd t(n);
  for (Eigen::Index i = 0; i < n; ++i) t(i) = std::pow(s, static_cast<double>(i));
  MatrixXd M = MatrixXd::Zero(n + 2, n + 2);
  M.topLeftCorner(n, n) = t.cwiseInverse().asDiagonal() * c.F * t.asDiagonal();
  M.block(0, n, n, 1) = t.cwiseInverse().asDiagonal() * c.B;
  M.block(0, n + 1, n, 1) = t.cwiseInverse().asDiagonal() * c.L;
  const MatrixXd E = expm_taylor(M * ts);
  Discretization d;
  d.phi = t.asDiagonal() * E.topLeftCorner(n, n) * t.cwiseInverse().asDiagonal();
  d.gv = t.asDiagonal() * E.block(0, n, n, 1);
  d.gy = t.asDiagonal() * E.block(0, n + 1, n, 1);
  return d;
}

// ---- the paper's gains ----------------------------------------------------------------------

/// Observer gains with all poles on the Butterworth pattern of radius w: L_i = c_i w^i, c the
/// coefficients of the Butterworth polynomial of degree n (s^n + c_1 s^(n-1) + ... + c_n).
inline VectorXd butterworth_gains(int n, double w) {
  static const std::vector<std::vector<double>> c = {
      {1.0},
      {1.4142135623730951, 1.0},
      {2.0, 2.0, 1.0},
      {2.6131259297527530, 3.4142135623730950, 2.6131259297527530, 1.0},
      {3.2360679774997897, 5.2360679774997897, 5.2360679774997897, 3.2360679774997897, 1.0},
  };
  VectorXd g(n);
  for (int i = 0; i < n; ++i) g(i) = c[static_cast<std::size_t>(n - 1)][static_cast<std::size_t>(i)] * std::pow(w, i + 1);
  return g;
}

/// Deterministic random numbers for the cross-checks.
inline std::mt19937_64& rng() {
  static std::mt19937_64 gen(20240613u);
  return gen;
}
inline double uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng()); }
inline VectorXd random_vector(Eigen::Index n, double lo = -1.0, double hi = 1.0) {
  VectorXd v(n);
  for (Eigen::Index i = 0; i < n; ++i) v(i) = uniform(lo, hi);
  return v;
}

}  // namespace pi_robust_test

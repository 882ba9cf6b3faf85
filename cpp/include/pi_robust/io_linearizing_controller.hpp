#pragma once
// The generic controller of section 3: one observer per output chain (PI-observer, eq. 12, or
// Luenberger), extra observers for the velocities no chain gives (eq. 30, mechanical class), the
// zero-dynamics coordinates integrated alongside (r < n, not measured), the state reconstructed
// from the chains (x^ = Phi^-1), state feedback with disturbance rejection v_i = -K_i e_i - d^_i
// (eq. 15, 31, 32) and the linearizing law u = Gamma(x^)^-1 (v - alpha(x^)) (eq. 3), for any
// model of the concept in model.hpp.
//
// Written once for the model's scalar type S (lanes.hpp): S = double is the real-time
// controller; S = Lanes<W> (a lane-capable model rebound, Model::Rebind<Lanes<W>>) is W
// controllers side by side, gathered from W double ones (`gather`), for the batch's lane loops.
// Every branch of the law is a per-lane mask there, so each lane computes what its own double
// controller computes, bit for bit.

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <type_traits>
#include <utility>

#include "chain.hpp"
#include "checks.hpp"
#include "fault_monitor.hpp"
#include "model.hpp"
#include "pi_observer.hpp"

namespace pi_robust {

namespace detail {
template <class Model>
constexpr std::array<int, Model::NY + Model::NE> observer_coordinates() {
  std::array<int, Model::NY + Model::NE> coords{};
  for (int k = 0; k < Model::NY + Model::NE; ++k) at(coords, k) = observer_coordinate<Model>(k);
  return coords;
}
template <class Model>
constexpr std::array<int, Model::NY> feedback_offsets() {
  std::array<int, Model::NY> off{};
  int s = 0;
  for (int i = 0; i < Model::NY; ++i) {
    at(off, i) = s;
    s += at(Model::relative_degree, i);
  }
  return off;
}
template <class Model>
constexpr std::array<int, Model::NY> reference_offsets() {
  std::array<int, Model::NY> off{};
  int s = 0;
  for (int i = 0; i < Model::NY; ++i) {
    at(off, i) = s;
    s += at(Model::relative_degree, i) + 1;
  }
  return off;
}
template <class Model>
constexpr int feedback_size() {
  int s = 0;
  for (int i = 0; i < Model::NY; ++i) s += at(Model::relative_degree, i);
  return s;
}

/// What the law needs of the accelerations for the extra velocity observers (mechanical class,
/// NE > 0): the drift a(x) and input matrix G(x) from the model's joint linearization. Empty
/// for the other models.
template <class Model, bool Extra = (Model::NE > 0)>
struct ExtraObserverTerms {};
template <class Model>
struct ExtraObserverTerms<Model, true> {
  Eigen::Matrix<ScalarOf<Model>, Model::NQ, 1> drift;
  Eigen::Matrix<ScalarOf<Model>, Model::NQ, Model::NU> input_matrix;
};

/// Solves A u = b in place (b becomes u) for a small fixed-size A, written out for a
/// compile-time size so that it unrolls (for the 2 x 2 of the paper a few flops instead of a
/// blocked factorization): N = 1 one division, N = 2 the adjugate over the determinant (one
/// division between A and u), N > 2 Gaussian elimination with partial pivoting (the algorithm
/// of Eigen's PartialPivLU, each pivot's reciprocal formed once and multiplied). Returns the
/// pivot ratio min|U_ii| / max|U_ii| of partial pivoting's LU factorization (for N = 2: p0 =
/// max(|a00|, |a10|), |U_11| = |det A| / p0), 0 for a zero pivot (b is then left unusable).
template <int N>
inline double solve_partial_pivot(const Eigen::Matrix<double, N, N>& matrix, Eigen::Matrix<double, N, 1>& b) noexcept;

/// The same for W systems side by side (one per lane): N = 1 and N = 2 with per-lane masks
/// (the same operations as the double version in every lane), larger N lane by lane through it.
/// A lane whose pivot is zero gets ratio 0 and an unusable b, as in the double version.
template <int N, int W>
inline Lanes<W> solve_partial_pivot(const Eigen::Matrix<Lanes<W>, N, N>& matrix,
                                    Eigen::Matrix<Lanes<W>, N, 1>& b) noexcept {
  using L = Lanes<W>;
  if constexpr (N == 1) {
    const L p = abs(matrix(0, 0));
    b(0) = b(0) * (1.0 / matrix(0, 0));
    return select(p == 0.0, L(0.0), L(1.0));
  } else if constexpr (N == 2) {
    const L a00 = matrix(0, 0), a01 = matrix(0, 1), a10 = matrix(1, 0), a11 = matrix(1, 1);
    const L p0 = max(abs(a00), abs(a10));
    const L det = a00 * a11 - a01 * a10;
    const L p1 = abs(det) / p0;
    const L inv = 1.0 / det;
    const L b0 = b(0), b1 = b(1);
    b(0) = (a11 * b0 - a01 * b1) * inv;
    b(1) = (a00 * b1 - a10 * b0) * inv;
    return select((p0 == 0.0) | (det == 0.0), L(0.0), min(p0, p1) / max(p0, p1));
  } else {
    L ratio;
    for (int lane_index = 0; lane_index < W; ++lane_index) {
      Eigen::Matrix<double, N, N> a = lane_of(matrix, lane_index);
      Eigen::Matrix<double, N, 1> x = lane_of(b, lane_index);
      set_lane(ratio, lane_index, solve_partial_pivot<N>(a, x));
      set_lane_of(b, lane_index, x);
    }
    return ratio;
  }
}

template <int N>
inline double solve_partial_pivot(const Eigen::Matrix<double, N, N>& matrix, Eigen::Matrix<double, N, 1>& b) noexcept {
  if constexpr (N == 1) {
    const double p = std::abs(matrix(0, 0));
    b(0) = b(0) * (1.0 / matrix(0, 0));
    return p == 0.0 ? 0.0 : 1.0;
  } else if constexpr (N == 2) {
    // u = adj(A) b / det(A): one division on the way from A to u (elimination has two, one
    // after the other, and the law sits on the critical path of every RK4 stage). The guard's
    // pivots are partial pivoting's: p0 = max(|a00|, |a10|) and |U_11| = |det A| / p0, formed
    // off that path. Nothing returns early, so a singular A leaves b non-finite, as in the lanes.
    const double a00 = matrix(0, 0), a01 = matrix(0, 1), a10 = matrix(1, 0), a11 = matrix(1, 1);
    const double p0 = std::max(std::abs(a00), std::abs(a10));
    const double det = a00 * a11 - a01 * a10;
    const double p1 = std::abs(det) / p0;
    const double inv = 1.0 / det;
    const double b0 = b(0), b1 = b(1);
    b(0) = (a11 * b0 - a01 * b1) * inv;
    b(1) = (a00 * b1 - a10 * b0) * inv;
    if (p0 == 0.0 || det == 0.0) return 0.0;
    return std::min(p0, p1) / std::max(p0, p1);
  }
  constexpr std::size_t n = static_cast<std::size_t>(N);
  double a[n][n + 1];  // [A | b], rows permuted through `row` (nothing is moved)
  double inv[n];       // 1 / U_kk
  int row[n];
  for (int i = 0; i < N; ++i) {
    row[i] = i;
    for (int j = 0; j < N; ++j) a[i][j] = matrix(i, j);
    a[i][N] = b(i);
  }
  double lo = std::numeric_limits<double>::infinity(), hi = 0.0;
  for (int k = 0; k < N; ++k) {
    int p = k;
    double best = std::abs(a[row[k]][k]);
    for (int i = k + 1; i < N; ++i) {
      const double v = std::abs(a[row[i]][k]);
      if (v > best) {
        best = v;
        p = i;
      }
    }
    std::swap(row[k], row[p]);
    if (best == 0.0) return 0.0;
    lo = std::min(lo, best);
    hi = std::max(hi, best);
    const double* pivot = a[row[k]];
    inv[k] = 1.0 / pivot[k];
    for (int i = k + 1; i < N; ++i) {
      double* r = a[row[i]];
      const double l = r[k] * inv[k];
      for (int j = k + 1; j <= N; ++j) r[j] -= l * pivot[j];
    }
  }
  for (int k = N - 1; k >= 0; --k) {
    const double* r = a[row[k]];
    double acc = r[N];
    for (int j = k + 1; j < N; ++j) acc -= r[j] * b(j);
    b(k) = acc * inv[k];
  }
  return lo / hi;
}
}  // namespace detail

/// What happened in one evaluation of the law (bit flags; 0 = nominal).
enum ControlStatus : unsigned {
  kNominal = 0u,
  kMeasurementMissing = 1u,   ///< a measurement was NaN/inf: replaced by the observer's prediction
  kSaturated = 2u,            ///< u was clipped to the input limits
  kSingularDecoupling = 4u,   ///< Gamma(x^) near-singular (pivot ratio below min_rcond), or x^ crossed a
                              ///< surface where it is singular (a model's singular_factors changed
                              ///< sign): previous input held
  kNonFiniteInput = 8u,       ///< the law gave a non-finite u: the previous input is held
  kNotDiscretized = 16u,      ///< `step` was called before `set_discretization`: observers not advanced
  kReconstructionFailed = 32u,  ///< x^ = Phi^-1(...) could not be computed (no convergence, singular
                                ///< Jacobian): the previous x^ and the previous input are held
  kFaultAlarm = 64u,  ///< the fault monitor (set_monitor) has a residual channel above its threshold
};
/// How many ControlStatus flags there are (bits 0 .. kControlStatusBits - 1).
inline constexpr int kControlStatusBits = 7;
static_assert(kFaultAlarm == 1u << (kControlStatusBits - 1), "kControlStatusBits must count every flag");

/// Everything the law computes from one measurement and one observer state. `x_hat` is also
/// the warm start of the next reconstruction that uses this evaluation (a Newton solve):
/// start from IoLinearizingController::initial_evaluation().
template <class Model>
struct ControlEvaluation {
  using S = ScalarOf<Model>;
  Eigen::Matrix<S, Model::NU, 1> u = Eigen::Matrix<S, Model::NU, 1>::Zero();  ///< plant input
  Eigen::Matrix<S, Model::NY + Model::NE, 1> w =
      Eigen::Matrix<S, Model::NY + Model::NE, 1>::Zero();  ///< observer inputs: v_i, then a_j
  Eigen::Matrix<S, Model::NX, 1> x_hat = Eigen::Matrix<S, Model::NX, 1>::Zero();  ///< x^
  StatusOf<S> status{kNominal};  ///< ControlStatus flags (one per lane for S = Lanes<W>)
  /// The model's singular factors (det Gamma's that can vanish, model.hpp) at the last evaluation
  /// that gave an input (0: none yet): the law compares their signs with the new ones.
  Eigen::Matrix<S, detail::singular_factor_count<Model>(), 1> side =
      Eigen::Matrix<S, detail::singular_factor_count<Model>(), 1>::Zero();
};

namespace detail {
/// The fault monitor of a controller: one FaultMonitor for double, one per lane for Lanes<W>.
template <int NRES, class S>
struct MonitorFor {
  using type = FaultMonitor<NRES>;
};
template <int NRES, int W>
struct MonitorFor<NRES, Lanes<W>> {
  using type = std::array<FaultMonitor<NRES>, static_cast<std::size_t>(W)>;
};
/// Samples in a row with a missing measurement: long for double, one per lane for Lanes<W>.
template <class S>
struct CountFor {
  using type = long;
};
template <int W>
struct CountFor<Lanes<W>> {
  using type = std::array<long, static_cast<std::size_t>(W)>;
};
/// Where the count of missing samples stops: 2^31 - 1, the least LONG_MAX C and C++ allow (the
/// C export counts in a long too, 32 bits on a Cortex-M), reached after 2.5 days of missing
/// samples at 10 kHz; the count stays there instead of overflowing.
inline constexpr long kMaxConsecutiveMissing = 2147483647L;
/// The count after a sample: one more (up to kMaxConsecutiveMissing) if it was missing, else 0.
constexpr long next_missing_count(long count, bool missing) noexcept {
  return missing ? (count < kMaxConsecutiveMissing ? count + 1 : kMaxConsecutiveMissing) : 0;
}
}  // namespace detail

/// The IO-linearizing controller with observers, templated on the model (a type of the concept
/// in model.hpp, sizes fixed at compile time) and on the observer kind (a policy type of
/// pi_observer.hpp: PiObservers, the paper's; LuenbergerObservers, the classical comparison of
/// Fig. 3).
///
/// State layout: the observers' states are stacked in one vector z, output chains first (in
/// output order), then the extra velocity observers (mechanical class), then the NZD
/// zero-dynamics coordinates the controller integrates (r < n, not measured). Chain i holds
/// [y_i^, y_i^', ..., y_i^(r_i - 1)] (+ d^_i); an extra observer holds [q_j^, q_j^'] (+ eta^_j).
/// The first NB entries are the observer bank (gains, discretization); the last NZD entries
/// are integrated with the nominal zero dynamics (continuously, or by RK4 over a sample).
///
/// `step` (the sampled real-time use) allocates nothing and throws nothing. The constructor and
/// the configuration setters (limits, guard, discretization, observer state) throw
/// std::invalid_argument, naming the argument, for values that would make the loop silently
/// wrong (non-finite gains or matrices, u_min > u_max, ...).
template <class Model, class Observers = PiObservers>
class IoLinearizingController {
  static_assert(check_model<Model>(), "pi_robust: the model type does not satisfy the model concept (model.hpp)");

 public:
  static constexpr int NX = Model::NX, NU = Model::NU, NY = Model::NY, NM = Model::NM;
  static constexpr int ND = Model::ND, NE = Model::NE, NO = NY + NE, NZD = Model::NZD;
  static constexpr int NSF = detail::singular_factor_count<Model>();  ///< det Gamma factors watched (model.hpp)
  static constexpr bool integral = Observers::integral;
  using Kind = Observers;
  using Scalar = ScalarOf<Model>;  ///< double, or Lanes<W> for W controllers side by side
  using Mask = MaskOf<Scalar>;
  using Status = StatusOf<Scalar>;
  using Chains = ChainLayout<Model>;
  static constexpr ObserverBankLayout<static_cast<std::size_t>(NO)> layout{Chains::order, Observers::integral};
  static constexpr std::array<int, static_cast<std::size_t>(NO)> coordinate = detail::observer_coordinates<Model>();
  static constexpr std::array<int, static_cast<std::size_t>(NY)> feedback_offset = detail::feedback_offsets<Model>();
  static constexpr std::array<int, static_cast<std::size_t>(NY)> reference_offset = detail::reference_offsets<Model>();
  static constexpr int NB = layout.size;  ///< the observer bank
  static constexpr int NZ = NB + NZD;     ///< the bank and the integrated zero-dynamics coordinates
  static constexpr int NK = detail::feedback_size<Model>();
  static constexpr int NR = NK + NY;  ///< the references and their derivatives up to r_i

  using Measurement = Eigen::Matrix<Scalar, NM, 1>;
  using State = Eigen::Matrix<Scalar, NX, 1>;
  using Input = Eigen::Matrix<Scalar, NU, 1>;
  using Output = Eigen::Matrix<Scalar, NY, 1>;
  using Disturbance = Eigen::Matrix<Scalar, ND, 1>;
  using ObserverState = Eigen::Matrix<Scalar, NZ, 1>;
  using ObserverGains = Eigen::Matrix<Scalar, NB, 1>;  ///< the bank's L, and g_v, g_y, stacked like z
  using ObserverMatrix = Eigen::Matrix<Scalar, NB, NB>;
  using ZeroState = typename Model::ZeroState;
  using FeedbackGains = Eigen::Matrix<Scalar, NK, 1>;
  /// Per output i, at reference_offset[i]: [y_ref, y_ref', ..., y_ref^(r_i)].
  using ReferenceState = Eigen::Matrix<Scalar, NR, 1>;
  using Evaluation = ControlEvaluation<Model>;
  /// The fault monitor's residual channels: the ND disturbance estimates in original
  /// coordinates (section 4.2), then the NO innovations y_i - y^_i of the observers.
  static constexpr int NRES = ND + NO;
  using Residual = Eigen::Matrix<Scalar, NRES, 1>;
  using Monitor = FaultMonitor<NRES>;
  /// The monitor this controller runs: Monitor, or one per lane for Lanes<W>.
  using Monitors = typename detail::MonitorFor<NRES, Scalar>::type;

  /// `observer_gains`: the observers' L stacked in the layout of the bank; `feedback_gains`: the
  /// K_i stacked, K_i = [K_1, ..., K_{r_i}] acting on [y_i - ref_i, y_i^', ..., y_i^(r_i - 1)].
  IoLinearizingController(const Model& model, const ObserverGains& observer_gains,
                          const FeedbackGains& feedback_gains, const Output& reference)
      : model_(model), gains_(observer_gains), feedback_(feedback_gains) {
    detail::require_finite(observer_gains, "observer_gains");
    detail::require_finite(feedback_gains, "feedback_gains");
    detail::require_finite(reference, "reference");
    set_reference(reference);
    u_min_.setConstant(-std::numeric_limits<double>::infinity());
    u_max_.setConstant(std::numeric_limits<double>::infinity());
    held_u_.setZero();
    phi_.setIdentity();
    gv_.setZero();
    gy_.setZero();
    z_.setZero();
    held_y_.setZero();
    last_ = initial_evaluation();
  }

  /// (Scalar = Lanes<W>) the W controllers `controllers[0 .. W-1]` side by side: lane l of every
  /// gain, matrix, limit, reference and state is controllers[l]'s, the fault monitor of lane l
  /// is a copy of controllers[l]'s. What a lane group must share (checked by the caller, the
  /// batch's grouping): the observer form (current or ZOH), being discretized, the sample time.
  /// Input limits: a lane without limits gets -inf / inf, which clip nothing.
  template <class DoubleController>
  static IoLinearizingController gather(const DoubleController* const* controllers) {
    constexpr int W = lane_width_v<Scalar>;
    typename Model::template Rebind<double> const* plain[static_cast<std::size_t>(W)];
    for (int l = 0; l < W; ++l) plain[l] = &controllers[l]->model_;
    IoLinearizingController g(Model::gather(plain), Gathered{});
    const DoubleController& first = *controllers[0];
    g.current_form_ = first.current_form_;
    g.discretized_ = first.discretized_;
    g.sample_time_ = first.sample_time_;
    g.limited_ = false;
    for (int l = 0; l < W; ++l) {
      const DoubleController& c = *controllers[l];
      set_lane_of(g.gains_, l, c.gains_);
      set_lane_of(g.feedback_, l, c.feedback_);
      set_lane_of(g.reference_, l, c.reference_);
      set_lane_of(g.phi_, l, c.phi_);
      set_lane_of(g.gv_, l, c.gv_);
      set_lane_of(g.gy_, l, c.gy_);
      set_lane_of(g.correction_, l, c.correction_);
      set_lane_of(g.z_, l, c.z_);
      set_lane_of(g.z_corrected_, l, c.z_corrected_);
      set_lane_of(g.last_.u, l, c.last_.u);
      set_lane_of(g.last_.w, l, c.last_.w);
      set_lane_of(g.last_.x_hat, l, c.last_.x_hat);
      set_lane(g.last_.status, l, c.last_.status);
      set_lane_of(g.last_.side, l, c.last_.side);
      set_lane_of(g.u_min_, l, c.u_min_);
      set_lane_of(g.u_max_, l, c.u_max_);
      set_lane_of(g.held_u_, l, c.held_u_);
      set_lane_of(g.held_y_, l, c.held_y_);
      set_lane(g.min_rcond_, l, c.min_rcond_);
      detail::at(g.consecutive_missing_, l) = c.consecutive_missing_;
      detail::at(g.monitor_, l) = c.monitor_;
      g.limited_ = g.limited_ || c.limited_;
    }
    return g;
  }

  const Model& model() const noexcept { return model_; }
  const ObserverGains& observer_gains() const noexcept { return gains_; }
  const FeedbackGains& feedback_gains() const noexcept { return feedback_; }
  /// The current reference values y_ref,i (without derivatives).
  Output reference() const noexcept { return reference_values(reference_); }
  /// The values y_ref,i of a reference state (its derivatives dropped).
  template <class R = ReferenceState>
  static Output reference_values(const R& reference) noexcept {
    Output r;
    for (int i = 0; i < NY; ++i) r(i) = reference(detail::at(reference_offset, i));
    return r;
  }
  /// A constant reference (all derivatives zero).
  void set_reference(const Output& reference) noexcept {
    reference_.setZero();
    for (int i = 0; i < NY; ++i) reference_(detail::at(reference_offset, i)) = reference(i);
  }
  /// A reference trajectory sample: values and derivatives up to r_i, for the feed-forward
  /// v_i = y_ref^(r_i) - K_i e_i - d^_i. Call before each `step` in a tracking loop. Not
  /// checked (a per-sample call, like `set_reference`): a non-finite entry makes u non-finite,
  /// which `step` catches as kNonFiniteInput (the previous input held).
  void set_reference_state(const ReferenceState& reference) noexcept {
    // coefficient by coefficient: Eigen's assignment of the vector stayed a call in the sampled
    // loop (not flattened), 25 instructions a sample for the paper's 8 coefficients (callgrind)
    for (Eigen::Index k = 0; k < NR; ++k) reference_.coeffRef(k) = reference.coeff(k);
  }
  const ReferenceState& reference_state() const noexcept { return reference_; }

  /// Actuator limits: u is clipped to [u_min, u_max]; the observers are then driven by the
  /// input that is really applied (anti-windup: the disturbance states do not integrate the
  /// saturation deficit). Default: unlimited. Each bound may be infinite, not NaN; u_min <= u_max.
  void set_input_limits(const Input& u_min, const Input& u_max) {
    for (int i = 0; i < NU; ++i) {
      if (std::isnan(u_min(i)) || std::isnan(u_max(i)))
        throw std::invalid_argument("u_min and u_max must not be NaN (use -inf / inf for no limit); input " +
                                    std::to_string(i));
      if (u_min(i) > u_max(i))
        throw std::invalid_argument("u_min must be <= u_max; input " + std::to_string(i) + ": " +
                                    std::to_string(u_min(i)) + " > " + std::to_string(u_max(i)));
    }
    u_min_ = u_min;
    u_max_ = u_max;
    limited_ = (u_min_.array() > -std::numeric_limits<double>::infinity()).any() ||
               (u_max_.array() < std::numeric_limits<double>::infinity()).any();
  }
  const Input& input_min() const noexcept { return u_min_; }
  bool input_limited() const noexcept { return limited_; }
  const Input& input_max() const noexcept { return u_max_; }

  /// Guard of the division by Gamma(x^): where the pivot ratio min|U_ii| / max|U_ii| of its LU
  /// factorization with partial pivoting (a cheap estimate of the reciprocal condition number:
  /// NY operations, where Eigen's rcond() was 17 % of the instructions of an RK4 step under
  /// callgrind) falls below this, the previous input is held and kSingularDecoupling is
  /// flagged. A NaN in u (from a NaN in Gamma or alpha) is caught as kNonFiniteInput. Default
  /// 1e-12; finite and >= 0 (above 1 every evaluation counts as singular).
  void set_min_rcond(double r) {
    if (!(r >= 0.0) || !std::isfinite(r))
      throw std::invalid_argument("min_rcond must be finite and >= 0, got " + std::to_string(r));
    min_rcond_ = r;
  }
  const Scalar& min_rcond() const noexcept { return min_rcond_; }

  /// The exact ZOH discretization of the bank for the sampled mode: Phi block diagonal, g_v and
  /// g_y stacked like the bank (pi_robust.design.discretize_observer, one block per observer).
  /// `sample_time`: the Ts [s] it was computed for, if known (NaN: not given); it is kept so
  /// that a loop can check that it calls `step` at that rate (the sampled `simulate` refuses
  /// another one, and `load_controller` sets it from the design file). A model with integrated
  /// zero dynamics (NZD > 0) needs it: they are integrated over Ts at every sample.
  void set_discretization(const ObserverMatrix& phi, const ObserverGains& gv, const ObserverGains& gy,
                          double sample_time = std::numeric_limits<double>::quiet_NaN()) {
    detail::require_discretization(phi, gv, gy, sample_time);
    if (NZD > 0 && !std::isfinite(sample_time))
      throw std::invalid_argument(
          "sample_time must be given (finite, > 0) for a model whose zero dynamics the controller integrates "
          "(NZD > 0)");
    phi_ = phi;
    gv_ = gv;
    gy_ = gy;
    sample_time_ = sample_time;
    discretized_ = true;
  }
  bool discretized() const noexcept { return discretized_; }
  /// The sample time the discretization was computed for [s]; NaN if not given or not discretized.
  double sample_time() const noexcept { return sample_time_; }

  /// The discrete-time *current* observer form (sampled use only): with a correction gain M set,
  /// `step` first corrects the prediction with y_k, z_k|k = z_k|k-1 + M_b (y_k - z_b,0) for
  /// every observer block b, computes u_k from z_k|k, and then predicts z_k+1|k by the
  /// discretization (which for this form is the observer's own chain model without output
  /// injection: Phi = expm(A_e Ts), g_v its ZOH input vector, g_y = 0; see
  /// pi_robust.design.current_observer_gain). M is stacked like the bank. Throws
  /// std::invalid_argument for a non-finite M. Without it (the default) `step` is the exact
  /// ZOH form, unchanged.
  void set_correction(const ObserverGains& m) {
    detail::require_finite(m, "correction");
    correction_ = m;
    current_form_ = true;
  }
  /// Back to the ZOH form (no correction).
  void clear_correction() noexcept {
    correction_.setZero();
    current_form_ = false;
  }
  /// Whether `step` runs the current form (a correction gain is set).
  bool current_form() const noexcept { return current_form_; }
  const ObserverGains& correction() const noexcept { return correction_; }
  /// In the current form, the corrected state z_k|k the last `step` computed u_k from (the
  /// state before the prediction); in the ZOH form not maintained (zero).
  const ObserverState& corrected_state() const noexcept { return z_corrected_; }

  const ObserverMatrix& discretization_matrix() const noexcept { return phi_; }
  const ObserverGains& discretization_gv() const noexcept { return gv_; }
  const ObserverGains& discretization_gy() const noexcept { return gy_; }

  /// The chain estimates of z with the measured y as each chain's first entry (ChainLayout).
  void chain_estimates(const Measurement& y, const ObserverState& z, ChainEstimates<Model>& chains) const noexcept {
    static_for<NO>([&](auto index) {
      constexpr int k = decltype(index)::value, off = layout.offset[k], r = layout.order[k];
      constexpr int c = Chains::offset[k];
      chains(c) = y(coordinate[k]);
      for (int j = 1; j < r; ++j) chains(c + j) = z(off + j);
    });
  }

  /// x^ = Phi^-1(chains, measured states, zero-dynamics coordinates), by the model; `x_hat`
  /// holds the warm start on entry. Returns false where the model cannot reconstruct (x_hat
  /// unusable then).
  Mask reconstruct(const Measurement& y, const ObserverState& z, State& x_hat) const noexcept {
    ChainEstimates<Model> chains;
    chain_estimates(y, z, chains);
    ZeroState zeta;
    if constexpr (NZD > 0) zeta = z.template tail<NZD>();
    return model_.reconstruct(y, chains, zeta, x_hat);
  }

  /// An evaluation to start a sequence of `law` calls from: zero input, x^ at the model's
  /// operating point (the warm start of a Newton reconstruction), if it has one.
  Evaluation initial_evaluation() const noexcept {
    Evaluation ev;
    if constexpr (detail::has_operating_point<Model>::value) model_.operating_point(ev.x_hat);
    return ev;
  }

  /// The law with the controller's own reference (see `set_reference`, `set_reference_state`).
  void law(const Measurement& y, const ObserverState& z, Evaluation& ev) const noexcept {
    law(y, z, reference_, ev);
  }

  /// The law: x^, v_i = y_ref^(r_i) - K_i e_i - d^_i with e_i = [y_i - y_ref, y^_i' - y_ref',
  /// ...] (measured y, estimated derivatives), u = Gamma(x^)^-1 (v - alpha(x^)), and the extra
  /// observers' inputs a_j = [f(x^) + g(x^) u]_j. `ev.x_hat` on entry is the reconstruction's
  /// warm start (the previous evaluation's); where the reconstruction fails it is kept, and the
  /// previous input is held (kReconstructionFailed).
  void law(const Measurement& y, const ObserverState& z, const ReferenceState& ref, Evaluation& ev) const noexcept {
    const State warm = ev.x_hat;
    const Mask reconstructed = reconstruct(y, z, ev.x_hat);
    if (!all_of(reconstructed)) {  // where the reconstruction failed, x^ stays the warm start
      State kept = warm;
      select_into(reconstructed, ev.x_hat, kept);
      ev.x_hat = kept;
    }
    Output v;
    static_for<NY>([&](auto index) {
      constexpr int i = decltype(index)::value, off = layout.offset[i], r = layout.order[i];
      constexpr int koff = feedback_offset[i], roff = reference_offset[i];
      Scalar acc = feedback_(koff) * (y(coordinate[i]) - ref(roff));
      for (int j = 1; j < r; ++j) acc += feedback_(koff + j) * (z(off + j) - ref(roff + j));
      if constexpr (integral) acc += z(off + r);
      v(i) = ref(roff + r) - acc;
    });
    Output alpha;
    typename Model::Decoupling gamma;
    [[maybe_unused]] detail::ExtraObserverTerms<Model> extra;
    if constexpr (NE > 0 && detail::has_joint_linearization<Model>::value) {
      model_.linearization(ev.x_hat, alpha, gamma, extra.drift, extra.input_matrix);
    } else {
      model_.linearization(ev.x_hat, alpha, gamma);
    }
    Status status{kNominal};
    Input u = v - alpha;
    // a singular surface stepped over: a factor of det Gamma with another sign than at the last
    // evaluation that gave an input (the product of the two values is negative)
    [[maybe_unused]] Mask crossed(false);
    [[maybe_unused]] Eigen::Matrix<Scalar, NSF, 1> factors;
    if constexpr (NSF > 0) {
      model_.singular_factors(ev.x_hat, factors);
      for (int k = 0; k < NSF; ++k) crossed |= factors(k) * ev.side(k) < 0.0;
    }
    if constexpr (!is_lanes_v<Scalar>) {
      // solved before the decisions rather than behind `crossed ||`: with the same results, the
      // generated three-mass chain (one singular factor) ran its loop 4-20 % faster so
      // (bench/README.md, 2026-12-25); where u is not used it is replaced below
      const bool invertible = detail::solve_partial_pivot<NY>(gamma, u) >= min_rcond_;
      if (!reconstructed) {
        status |= kReconstructionFailed;
        u = held_u_;
      } else if (crossed || !invertible) {
        status |= kSingularDecoupling;
        u = held_u_;
      } else if (!u.allFinite()) {
        status |= kNonFiniteInput;
        u = held_u_;
      } else if constexpr (NSF > 0) {
        ev.side = factors;
      }
    } else {  // the same decisions per lane
      const Mask invertible = (detail::solve_partial_pivot<NY>(gamma, u) >= min_rcond_) & !crossed;
      const Mask finite = all_finite(u);
      status |= flag(!reconstructed, kReconstructionFailed);
      status |= flag(reconstructed & !invertible, kSingularDecoupling);
      status |= flag(reconstructed & invertible & !finite, kNonFiniteInput);
      const Mask good = reconstructed & invertible & finite;
      if constexpr (NSF > 0) select_into(good, factors, ev.side);
      if (!all_of(good)) {
        Input held = held_u_;
        select_into(good, u, held);
        u = held;
      }
    }
    if (limited_) {
      if constexpr (!is_lanes_v<Scalar>) {
        ev.u = u.cwiseMax(u_min_).cwiseMin(u_max_);
        if ((ev.u.array() != u.array()).any()) status |= kSaturated;
      } else {
        Mask clipped(false);
        for (int j = 0; j < NU; ++j) {
          ev.u(j) = min(max(u(j), u_min_(j)), u_max_(j));
          clipped |= ev.u(j) != u(j);
        }
        status |= flag(clipped, kSaturated);
      }
    } else {
      ev.u = u;
    }
    ev.status = status;
    const Mask nominal = none_of_flags(status, ~0u);
    if (all_of(nominal)) {
      ev.w.template head<NY>() = v;
    } else {  // drive the observers with what really acts on the chains
      ev.w.template head<NY>().noalias() = gamma * ev.u;
      ev.w.template head<NY>() += alpha;
      if constexpr (is_lanes_v<Scalar>) {
        Output w = ev.w.template head<NY>();
        select_into(nominal, v, w);
        ev.w.template head<NY>() = w;
      }
    }
    if constexpr (NE > 0) {
      Eigen::Matrix<Scalar, Model::NQ, 1> a;
      if constexpr (detail::has_joint_linearization<Model>::value) {
        a = extra.drift;
        a.noalias() += extra.input_matrix * ev.u;
      } else {
        model_.nominal_acceleration(ev.x_hat, ev.u, a);
      }
      for (int j = 0; j < NE; ++j) ev.w(NY + j) = a(detail::at(coordinate, NY + j));
    }
  }

  /// Continuous-time observer derivative for the inputs of `ev` (from `law` at the same y, z):
  /// the bank's (eq. 12) and the zero dynamics' at x^ and u.
  void observer_derivative(const Measurement& y, const ObserverState& z, const Evaluation& ev,
                           ObserverState& dz) const noexcept {
    static_for<NO>([&](auto index) {
      constexpr int k = decltype(index)::value, off = layout.offset[k];
      Observers::derivative(layout.order[k], gains_.data() + off, z.data() + off, ev.w(k), y(coordinate[k]),
                            dz.data() + off);
    });
    if constexpr (NZD > 0) {
      ZeroState rate;
      model_.zero_dynamics_rate(ev.x_hat, ev.u, rate);
      dz.template tail<NZD>() = rate;
    }
  }

  /// Discrete observer update: the bank by z_next = Phi z + g_v w + g_y y (exact for w, y held
  /// over Ts), the zero-dynamics coordinates by one RK4 step over Ts of their nominal dynamics
  /// with u held and the chain estimates of sample k.
  void observer_update(const Measurement& y, const ObserverState& z, const Evaluation& ev,
                       ObserverState& z_next) const noexcept {
    static_for<NO>([&](auto index) {
      constexpr int k = decltype(index)::value, off = layout.offset[k];
      Observers::update(layout.dim[k], phi_.data() + off + off * NB, NB, gv_.data() + off, gy_.data() + off,
                        z.data() + off, ev.w(k), y(coordinate[k]), z_next.data() + off);
    });
    if constexpr (NZD > 0) zero_dynamics_update(y, z, ev, z_next);
  }

  /// The observers' lumped-input estimates (zero for Luenberger observers).
  Eigen::Matrix<Scalar, NO, 1> lumped_disturbance(const ObserverState& z) const noexcept {
    Eigen::Matrix<Scalar, NO, 1> eta;
    for (int k = 0; k < NO; ++k)
      eta(k) = integral ? z(detail::at(layout.offset, k) + detail::at(layout.order, k)) : Scalar(0.0);
    return eta;
  }

  /// Disturbances in original coordinates (section 4.2), from z and the reconstructed state.
  void disturbance_estimate(const ObserverState& z, const State& x_hat, Disturbance& d) const noexcept {
    if (integral) {
      model_.disturbance_estimate(x_hat, lumped_disturbance(z), d);
    } else {
      d.setZero();
    }
  }

  /// Observer state at rest at the measurements: y^ = y, all derivatives and d^ zero; the
  /// zero-dynamics coordinates (not measured) at the model's nominal values.
  ObserverState initial_observer_state(const Measurement& y) const noexcept {
    ObserverState z = ObserverState::Zero();
    for (int k = 0; k < NO; ++k) z(detail::at(layout.offset, k)) = y(detail::at(coordinate, k));
    if constexpr (NZD > 0) {
      ZeroState zeta;
      model_.nominal_zero_state(zeta);
      z.template tail<NZD>() = zeta;
    }
    return z;
  }

  /// The fault monitor's residuals of one evaluation: the disturbance estimates from z and x^,
  /// then each observer's innovation y_i - y^_i (fault_monitor.hpp).
  void residual(const Measurement& y, const ObserverState& z, const State& x_hat, Residual& r) const noexcept {
    Disturbance d;
    disturbance_estimate(z, x_hat, d);
    r.template head<ND>() = d;
    for (int k = 0; k < NO; ++k)
      r(ND + k) = y(detail::at(coordinate, k)) - z(detail::at(layout.offset, k));
  }

  /// The fault monitor `step` runs after the law (sampled use; see fault_monitor.hpp): at every
  /// sample it feeds the residuals of that sample's evaluation to the detectors and flags
  /// kFaultAlarm while a channel is above its threshold; the first alarm is latched in
  /// `monitor()`. An innovation whose measurement is missing is not fed (no evidence). Throws
  /// std::invalid_argument for invalid settings. Resets the monitor.
  void set_monitor(const typename Monitor::Settings& settings) { monitor_.configure(settings); }
  void clear_monitor() noexcept { monitor_.disable(); }
  /// The operating condition changed -- a new set-point commanded: the monitor's settling window
  /// starts over at the next `step` (FaultMonitor::restart; what it has seen stays). The
  /// simulation loops call it at each step of a reference signal; a loop of one's own calls it
  /// where it changes the set-point. For Scalar = Lanes<W>: lane `lane`, or every lane (-1).
  void restart_monitor(int lane = -1) noexcept {
    if constexpr (is_lanes_v<Scalar>) {
      for (int l = 0; l < lane_width_v<Scalar>; ++l)
        if (lane < 0 || lane == l) detail::at(monitor_, l).restart();
    } else {
      (void)lane;
      monitor_.restart();
    }
  }
  /// The fault monitor (for Scalar = Lanes<W>, one per lane).
  const Monitors& monitor() const noexcept { return monitor_; }

  // ---- the sampled real-time use: one call per sample ------------------------------------

  void reset(const Measurement& y) noexcept {
    z_ = initial_observer_state(y);
    held_u_.setZero();
    held_y_ = y;
    last_ = initial_evaluation();
    if constexpr (is_lanes_v<Scalar>) {
      for (auto& c : consecutive_missing_) c = 0;
      for (auto& m : monitor_) m.reset();
    } else {
      consecutive_missing_ = 0;
      monitor_.reset();
    }
  }
  const ObserverState& observer_state() const noexcept { return z_; }
  void set_observer_state(const ObserverState& z) {
    detail::require_finite(z, "z");
    z_ = z;
  }

  /// One sample: u_k from the current estimates and y_k; then the observers advance to k + 1.
  /// Returns u_k, to be held until the next sample; never a non-finite value.
  ///
  /// A non-finite entry of y (a missing or corrupt sample, a sensor dropout) is replaced by the
  /// observer's own prediction of that signal where an observer watches it (so the observer
  /// coasts on its model for that sample and the disturbance estimate is held), and by the
  /// last good sample of it otherwise (a measured state); `last_evaluation().status` carries
  /// kMeasurementMissing and `consecutive_missing()` counts the samples in a row.
  const Input& step(const Measurement& y) noexcept {
    Measurement y_used = y;
    Mask missing(false);
    for (int k = 0; k < NO; ++k) {
      const int j = detail::at(coordinate, k);
      const Mask ok = is_finite(y(j));
      if (!all_of(ok)) {
        y_used(j) = select(ok, y(j), z_(detail::at(layout.offset, k)));
        missing |= !ok;
      }
    }
    for (int j = 0; j < NM; ++j) {
      const Mask ok = is_finite(y_used(j));
      if (!all_of(ok)) {
        y_used(j) = select(ok, y_used(j), held_y_(j));
        missing |= !ok;
      }
    }
    held_y_ = y_used;
    if (current_form_ && discretized_) {  // z_k|k = z_k|k-1 + M (y_k - C z_k|k-1), per block
      static_for<NO>([&](auto index) {
        constexpr int k = decltype(index)::value, off = layout.offset[k], n = layout.dim[k];
        const Scalar e = y_used(coordinate[k]) - z_(off);
        for (int i = 0; i < n; ++i) z_(off + i) += correction_(off + i) * e;
      });
      z_corrected_ = z_;
    }
    law(y_used, z_, last_);
    last_.status |= flag(missing, kMeasurementMissing);
    if constexpr (is_lanes_v<Scalar>) {
      for (int l = 0; l < lane_width_v<Scalar>; ++l)
        detail::at(consecutive_missing_, l) =
            detail::next_missing_count(detail::at(consecutive_missing_, l), lane(missing, l));
    } else {
      consecutive_missing_ = detail::next_missing_count(consecutive_missing_, missing);
    }
    monitor_step(y, y_used);
    if (discretized_) {
      ObserverState next;
      observer_update(y_used, z_, last_, next);
      z_ = next;
    } else {
      last_.status |= kNotDiscretized;
    }
    held_u_ = last_.u;
    return last_.u;
  }

  /// Samples in a row with a missing measurement (for Scalar = Lanes<W>, one per lane), at most
  /// detail::kMaxConsecutiveMissing.
  const typename detail::CountFor<Scalar>::type& consecutive_missing() const noexcept { return consecutive_missing_; }

  /// What the last `step` computed (x^, observer inputs, u).
  const Evaluation& last_evaluation() const noexcept { return last_; }

 private:
  template <class, class>
  friend class IoLinearizingController;
  struct Gathered {};
  /// The lane-group constructor of `gather`: the model, everything else set by gather.
  IoLinearizingController(const Model& model, Gathered) : model_(model) {}

  /// The fault monitor's part of `step`: the residuals of this sample's evaluation (an
  /// innovation whose measurement is missing is not fed), the alarm flag. Per lane for lanes.
  void monitor_step(const Measurement& y, const Measurement& y_used) noexcept {
    if constexpr (is_lanes_v<Scalar>) {
      bool any = false;
      for (const auto& m : monitor_) any = any || m.enabled();
      if (!any) return;
      Residual r;
      residual(y_used, z_, last_.x_hat, r);
      for (int l = 0; l < lane_width_v<Scalar>; ++l) {
        Monitor& m = detail::at(monitor_, l);
        if (!m.enabled()) continue;
        Eigen::Matrix<double, NRES, 1> rl = lane_of(r, l);
        for (int k = 0; k < NO; ++k)
          if (!std::isfinite(lane(y(detail::at(coordinate, k)), l))) rl(ND + k) = std::numeric_limits<double>::quiet_NaN();
        if (m.update(rl)) last_.status.set(l, last_.status[l] | kFaultAlarm);
      }
    } else {
      if (!monitor_.enabled()) return;
      Residual r;
      residual(y_used, z_, last_.x_hat, r);
      for (int k = 0; k < NO; ++k)
        if (!std::isfinite(y(detail::at(coordinate, k)))) r(ND + k) = std::numeric_limits<double>::quiet_NaN();
      if (monitor_.update(r)) last_.status |= kFaultAlarm;
    }
  }

  /// RK4 over one sample of zeta' = [f(x^) + g(x^) u]_S, x^ reconstructed at each stage from
  /// the chain estimates of sample k and the stage's zeta.
  void zero_dynamics_update(const Measurement& y, const ObserverState& z, const Evaluation& ev,
                            ObserverState& z_next) const noexcept {
    const double h = sample_time_;
    ChainEstimates<Model> chains;
    chain_estimates(y, z, chains);
    State x_hat = ev.x_hat;
    auto rate = [&](const ZeroState& zeta, ZeroState& dzeta) {
      const Mask ok = model_.reconstruct(y, chains, zeta, x_hat);
      if (!all_of(ok)) {
        State kept = ev.x_hat;
        select_into(ok, x_hat, kept);
        x_hat = kept;
      }
      model_.zero_dynamics_rate(x_hat, ev.u, dzeta);
    };
    const ZeroState zeta0 = z.template tail<NZD>();
    ZeroState k1, k2, k3, k4;
    rate(zeta0, k1);
    rate(zeta0 + 0.5 * h * k1, k2);
    rate(zeta0 + 0.5 * h * k2, k3);
    rate(zeta0 + h * k3, k4);
    z_next.template tail<NZD>() = zeta0 + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4);
  }

  Model model_;
  ObserverGains gains_;
  FeedbackGains feedback_;
  ReferenceState reference_;
  ObserverMatrix phi_;
  ObserverGains gv_, gy_;
  ObserverGains correction_ = ObserverGains::Zero();  ///< M of the current form
  ObserverState z_;
  ObserverState z_corrected_ = ObserverState::Zero();
  bool current_form_ = false;
  Evaluation last_;
  Input u_min_, u_max_;
  Input held_u_;
  Measurement held_y_;  ///< the last sample used (a missing measured state is held at it)
  Scalar min_rcond_ = 1e-12;
  typename detail::CountFor<Scalar>::type consecutive_missing_{};
  Monitors monitor_;
  bool discretized_ = false;
  double sample_time_ = std::numeric_limits<double>::quiet_NaN();
  bool limited_ = false;  ///< some input limit is finite (else the clipping is skipped)
};

}  // namespace pi_robust

// FEASIBILITY BENCHMARK for issue 14 ("runs side by side in SIMD lanes"). NOT the library's
// implementation, and not a model of how the library should be structured: it answers one
// question with numbers -- how much faster per run-step can the paper's continuous-time loop
// get when W runs are stepped together, one run per SIMD lane, on one thread?
//
// The loop is written ONCE below (lanes::stage, lanes::run_group), as templates on the scalar type S:
//   plant eq. 23 (pi_robust/models/three_mass_chain.hpp; the true mass differs per lane),
//   the three PI-observers (eq. 28-30) and the linearizing law with d_hat rejection, with the
//   library's arithmetic operation for operation (IoLinearizingController::law for this model,
//   solve_partial_pivot<2> reduced for the diagonal Gamma, the pivot-ratio guard),
//   continuous-time joint RK4 as simulation.hpp's continuous_loop (law at every stage, signals
//   on the half-step grid), online metrics as batch.hpp's MetricsAccumulator, and divergence
//   detection per lane (a diverged lane is recorded and left to compute garbage in its own lane,
//   which cannot affect the others),
// and instantiated with S = double (one run) and S = Eigen::Array<double, W, 1>, W = 2, 4, 8
// (sin/cos, where a lane needs its own, from Eigen's array functions; Eigen 3.4 has no vectorized
// double sin/cos, so these run lane by lane through std::sin, at the signal grid's anchors only).
//
// Checked before anything is timed, per lane, against the library's own scalar loop: the final
// joint state against pi_robust::simulate (relative per block x and z) and the metrics
// against pi_robust::simulate_metrics (relative; the signed final error relative to |y_ref|), same design (read through design_io.hpp), same plant.
// Timed: pi_robust::simulate_batch (C++, 1 thread: what the Python batch runs) against the
// template with double and with W lanes, interleaved rounds, best of them.
//
//   lanes --design FILE [--runs N] [--t-final S] [--dt S] [--rounds R] [--signals shared|per-lane]
//         [--tolerance T] [--write-reference FILE] [--reference FILE]
//
// --tolerance (default 1e-12): of the check against the library's loop in the same program. The
// portable build (-O3, SSE2, the wheel's flags) is bit-identical to it. With -march=native (FMA)
// it is not and cannot be made so from here: g++ 12 fuses multiply-adds differently in the
// library's scalar code and in the lane code (seen: an SLP-vectorized vfmaddsub in SignalGrid's
// rotation, and u of the law differing in 1-4 % of evaluations, both with -ffp-contract=off too),
// and the observers amplify those roundings: the estimates of x3''' and eta2 move by
// L eps |y| ~ 3e13 * 1e-16 * 0.3 ~ 1e-3 for a last-bit change of y (gains L up to 500^5), i.e.
// up to ~5e-8 of max |z| ~ 2e4. Measured (256 runs): x within 4e-10, z within 6e-10 (shared
// signals) and 2e-8 (per-lane signals) of the library's run; the native build is checked with
// --tolerance 1e-7. --write-reference FILE (in the portable build) and --reference FILE (in the native one)
// show how far the library's own native loop is from its portable one, and each lane from the
// portable library (reported, not checked).
// Prints one JSON object.

#include <pi_robust/batch.hpp>
#include <pi_robust/design_io.hpp>
#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/models/three_mass_chain.hpp>
#include <pi_robust/simulation.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <limits>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

using Ctrl = pi_robust::IoLinearizingController<pi_robust::ThreeMassChain, pi_robust::PiObservers>;
using Clock = std::chrono::steady_clock;

namespace lanes {

// ---- the few lane-wise operations the loop needs, for double and for Eigen arrays ------------
template <class S>
struct Ops;

template <>
struct Ops<double> {
  static constexpr int W = 1;
  static double abs(double a) { return std::abs(a); }
  static double max(double a, double b) { return std::max(a, b); }
  static double min(double a, double b) { return std::min(a, b); }
  static double sin(double a) { return std::sin(a); }
  static double cos(double a) { return std::cos(a); }
  static double lane(double a, int) { return a; }
  static void set_lane(double& a, int, double v) { a = v; }
  /// every lane: xmax <= bound, probe == 0 (all finite), ratio >= rcond
  static bool all_ok(double xmax, double bound, double probe, double ratio, double rcond) {
    return xmax <= bound && probe == 0.0 && ratio >= rcond;
  }
  static bool lane_ok(double xmax, double bound, double probe, double ratio, double rcond, int) {
    return all_ok(xmax, bound, probe, ratio, rcond);
  }
};

template <int N>
struct Ops<Eigen::Array<double, N, 1>> {
  using A = Eigen::Array<double, N, 1>;
  static constexpr int W = N;
  static A abs(const A& a) { return a.abs(); }
  static A max(const A& a, const A& b) { return a.max(b); }
  static A min(const A& a, const A& b) { return a.min(b); }
  static A sin(const A& a) { return a.sin(); }
  static A cos(const A& a) { return a.cos(); }
  static double lane(const A& a, int l) { return a(l); }
  static void set_lane(A& a, int l, double v) { a(l) = v; }
  static bool all_ok(const A& xmax, double bound, const A& probe, const A& ratio, double rcond) {
    return ((xmax <= bound) && (probe == 0.0) && (ratio >= rcond)).all();
  }
  static bool lane_ok(const A& xmax, double bound, const A& probe, const A& ratio, double rcond, int l) {
    return xmax(l) <= bound && probe(l) == 0.0 && ratio(l) >= rcond;
  }
};

/// S with every lane v.
template <class S>
S broadcast(double v) {
  if constexpr (std::is_same_v<S, double>) {
    return v;
  } else {
    return S::Constant(v);
  }
}

// ---- the design (one for all lanes) ---------------------------------------------------------------
struct Design {
  double k_m, kp_m, inv_m;  // the controller's nominal model, as ThreeMassChain stores them
  double K[6];              // feedback gains
  double L[11];             // observer gains
  double ref[8];            // reference state: [y1_ref, y1', y1'' | y2_ref, y2', ..., y2'''']
  double min_rcond;
};

Design design_of(const Ctrl& c) {
  Design d;
  const pi_robust::ThreeMassChain& m = c.model();
  d.k_m = m.k() / m.m();
  d.kp_m = m.kp() / m.m();
  d.inv_m = 1.0 / m.m();
  for (int i = 0; i < 6; ++i) d.K[i] = c.feedback_gains()(i);
  for (int i = 0; i < 11; ++i) d.L[i] = c.observer_gains()(i);
  for (int i = 0; i < 8; ++i) d.ref[i] = c.reference_state()(i);
  d.min_rcond = c.min_rcond();
  return d;
}

/// The true plants of a lane group: ThreeMassChain's k / m, kp / m, 1 / m per lane.
template <class S>
struct Plant {
  S k_m, kp_m, inv_m;
};

template <class S>
struct Joint {
  S x[6];   // plant: x1, x2, x3, x1', x2', x3'
  S z[11];  // observers: [x1^, x1^', eta1^ | x3^, .., x3^''', eta2^ | x2^, x2^', eta3^]
};

/// Nominal drift f(q) at positions q (ThreeMassChain::nominal_drift); P is double (the
/// controller's model) or S (the lanes' true plants).
template <class S, class P>
inline void drift(const S& x1, const S& x2, const S& x3, const P& k_m, const P& kp_m, S& f0, S& f1, S& f2) {
  const S d21 = x2 - x1, d32 = x3 - x2;
  const S c21 = d21 * d21 * d21, c32 = d32 * d32 * d32;
  f0 = k_m * (-2.0 * x1 + x2) + kp_m * (c21 - x1 * x1 * x1);
  f1 = k_m * (x1 - 2.0 * x2 + x3) + kp_m * (c32 - c21);
  f2 = -(k_m * d32 + kp_m * c32);
}

/// One stage: the law at (y = x[0..2], z), the observers' derivative and the plant's, as
/// continuous_loop's `stage` lambda computes them. Returns u; `ratio` is the pivot ratio of
/// Gamma's factorization (the law's guard).
template <class S, class D>
inline void stage(const Design& c, const Plant<S>& p, const Joint<S>& s, const D& d, Joint<S>& ds, S& u0, S& u1,
                  S& ratio) {
  const S& y0 = s.x[0];
  const S& y1 = s.x[1];
  const S& y2 = s.x[2];
  const S* z = s.z;
  // v_i = y_ref^(r_i) - K_i e_i - d^_i (IoLinearizingController::law)
  S acc = c.K[0] * (y0 - c.ref[0]);
  acc += c.K[1] * (z[1] - c.ref[1]);
  acc += z[2];
  const S v0 = c.ref[2] - acc;
  acc = c.K[2] * (y2 - c.ref[3]);
  acc += c.K[3] * (z[4] - c.ref[4]);
  acc += c.K[4] * (z[5] - c.ref[5]);
  acc += c.K[5] * (z[6] - c.ref[6]);
  acc += z[7];
  const S v1 = c.ref[7] - acc;
  // x^ = (y, z1, z9, z4) (mechanical_reconstruct); alpha, Gamma at x^ (linearization_from_drift)
  S f0, f1, f2;
  drift(y0, y1, y2, c.k_m, c.kp_m, f0, f1, f2);
  const S d23 = y1 - y2, w23 = z[9] - z[4];
  const S cc = c.k_m + 3.0 * c.kp_m * d23 * d23;
  const S alpha1 = 6.0 * c.kp_m * d23 * w23 * w23 + cc * (f1 - f2);
  // u = Gamma^-1 (v - alpha): solve_partial_pivot<2> for Gamma = diag(1/m, cc/m) (no swap, l = 0)
  const double inv0 = 1.0 / c.inv_m;
  const S g11 = cc * c.inv_m;
  const S inv1 = 1.0 / g11;
  u0 = inv0 * (v0 - f0);
  u1 = inv1 * (v1 - alpha1);
  const S p1 = Ops<S>::abs(g11);
  const double p0 = std::abs(c.inv_m);
  ratio = Ops<S>::min(broadcast<S>(p0), p1) / Ops<S>::max(broadcast<S>(p0), p1);
  // observer inputs: v1, v2 and the extra observer's a_2 = f_2(x^) + u2 / m
  const S w2 = f1 + c.inv_m * u1;
  // the three PI-observers (chain_observer_derivative)
  {
    const S e = y0 - z[0];
    ds.z[0] = z[1] + c.L[0] * e;
    ds.z[1] = z[2] + c.L[1] * e;
    ds.z[2] = c.L[2] * e;
    ds.z[1] += v0;
  }
  {
    const S e = y2 - z[3];
    ds.z[3] = z[4] + c.L[3] * e;
    ds.z[4] = z[5] + c.L[4] * e;
    ds.z[5] = z[6] + c.L[5] * e;
    ds.z[6] = z[7] + c.L[6] * e;
    ds.z[7] = c.L[7] * e;
    ds.z[6] += v1;
  }
  {
    const S e = y1 - z[8];
    ds.z[8] = z[9] + c.L[8] * e;
    ds.z[9] = z[10] + c.L[9] * e;
    ds.z[10] = c.L[10] * e;
    ds.z[9] += w2;
  }
  // the true plant (ThreeMassChain::dynamics with the lane's own mass)
  S g0, g1, g2;
  drift(y0, y1, y2, p.k_m, p.kp_m, g0, g1, g2);
  ds.x[0] = s.x[3];
  ds.x[1] = s.x[4];
  ds.x[2] = s.x[5];
  ds.x[3] = g0 + p.inv_m * (u0 + d[0]);
  ds.x[4] = g1 + p.inv_m * (u1 + d[1]);
  ds.x[5] = g2 + p.inv_m * d[2];
}

/// Online metrics per lane (batch.hpp MetricsAccumulator) and the outcome.
template <class S>
struct Metrics {
  S max_e[2], sum_e2[2], last_e[2], max_u[2];
  long count = 0;
  std::array<long, 8> failed_at{};  // RK4 step at which lane l stopped (0: did not)
};

/// W runs (one per lane of S) of the continuous loop from s over `steps` RK4 steps of dt.
/// `dist.at(j)` gives the disturbances at half-step grid point j (indexable 0..2).
template <class S, class Dist>
void run_group(const Design& c, const Plant<S>& p, Joint<S>& s, Dist& dist, double dt, long steps,
               double window_start, double max_abs_state, Metrics<S>& m) {
  const double h = dt, half = 0.5 * dt, sixth = dt / 6.0;
  for (int i = 0; i < 2; ++i) {
    m.max_e[i] = m.sum_e2[i] = m.last_e[i] = m.max_u[i] = broadcast<S>(0.0);
  }
  m.failed_at.fill(0);
  int alive = Ops<S>::W;
  Joint<S> k1, k2, k3, k4, ss;
  S u0, u1, r1, r2, r3, r4, v0, v1;
  auto d0 = dist.at(0);
  for (long i = 0;; ++i) {
    const double t = static_cast<double>(i) * h;
    const bool inside = t >= window_start;
    if (i == steps) {  // the final instant: one more evaluation of the law (for max |u|)
      stage(c, p, s, d0, k1, u0, u1, r1);
      const S u[2] = {u0, u1};
      const S e[2] = {s.x[0] - c.ref[0], s.x[2] - c.ref[3]};
      for (int j = 0; j < 2; ++j) {
        m.last_e[j] = e[j];
        if (inside) {
          m.max_e[j] = Ops<S>::max(m.max_e[j], Ops<S>::abs(e[j]));
          m.sum_e2[j] += e[j] * e[j];
        }
        m.max_u[j] = Ops<S>::max(m.max_u[j], Ops<S>::abs(u[j]));
      }
      if (inside) ++m.count;
      break;
    }
    stage(c, p, s, d0, k1, u0, u1, r1);
    {  // the instant's metrics (from the first stage's evaluation, as continuous_loop's sink)
      const S u[2] = {u0, u1};
      const S e[2] = {s.x[0] - c.ref[0], s.x[2] - c.ref[3]};
      for (int j = 0; j < 2; ++j) {
        m.last_e[j] = e[j];
        if (inside) {
          m.max_e[j] = Ops<S>::max(m.max_e[j], Ops<S>::abs(e[j]));
          m.sum_e2[j] += e[j] * e[j];
        }
        m.max_u[j] = Ops<S>::max(m.max_u[j], Ops<S>::abs(u[j]));
      }
      if (inside) ++m.count;
    }
    const auto dm = dist.at(2 * i + 1);
    for (int j = 0; j < 6; ++j) ss.x[j] = s.x[j] + half * k1.x[j];
    for (int j = 0; j < 11; ++j) ss.z[j] = s.z[j] + half * k1.z[j];
    stage(c, p, ss, dm, k2, v0, v1, r2);
    for (int j = 0; j < 6; ++j) ss.x[j] = s.x[j] + half * k2.x[j];
    for (int j = 0; j < 11; ++j) ss.z[j] = s.z[j] + half * k2.z[j];
    stage(c, p, ss, dm, k3, v0, v1, r3);
    const auto d1 = dist.at(2 * i + 2);
    for (int j = 0; j < 6; ++j) ss.x[j] = s.x[j] + h * k3.x[j];
    for (int j = 0; j < 11; ++j) ss.z[j] = s.z[j] + h * k3.z[j];
    stage(c, p, ss, d1, k4, v0, v1, r4);
    for (int j = 0; j < 6; ++j) s.x[j] += sixth * (k1.x[j] + 2.0 * (k2.x[j] + k3.x[j]) + k4.x[j]);
    for (int j = 0; j < 11; ++j) s.z[j] += sixth * (k1.z[j] + 2.0 * (k2.z[j] + k3.z[j]) + k4.z[j]);
    d0 = d1;
    // divergence per lane: |x| above the bound, a non-finite x or z (x * 0 or z * 0 is then NaN),
    // or a guard of the law tripped at some stage. A non-finite u always shows up in x.
    S xmax = Ops<S>::abs(s.x[0]);
    S probe = s.x[0] * 0.0;
    for (int j = 1; j < 6; ++j) {
      xmax = Ops<S>::max(xmax, Ops<S>::abs(s.x[j]));
      probe += s.x[j] * 0.0;
    }
    for (int j = 0; j < 11; ++j) probe += s.z[j] * 0.0;
    const S ratio = Ops<S>::min(Ops<S>::min(r1, r2), Ops<S>::min(r3, r4));
    if (!Ops<S>::all_ok(xmax, max_abs_state, probe, ratio, c.min_rcond)) {  // rare: find the lanes
      for (int l = 0; l < Ops<S>::W; ++l) {
        if (m.failed_at[static_cast<std::size_t>(l)] == 0 &&
            !Ops<S>::lane_ok(xmax, max_abs_state, probe, ratio, c.min_rcond, l)) {
          m.failed_at[static_cast<std::size_t>(l)] = i + 1;
          --alive;
        }
      }
      if (alive == 0) break;
    }
  }
}

// ---- disturbances ----------------------------------------------------------------------------
/// The same signals for every lane: the library's grid (one evaluation per grid point).
struct SharedSignals {
  SharedSignals(const std::vector<pi_robust::Signal>& s, double dt) : grid(s, dt) {}
  std::array<double, 3> at(long j) {
    const auto& v = grid.at(j);
    return {v(0), v(1), v(2)};
  }
  pi_robust::detail::GridSignals<3> grid;
};

/// Per lane d = (c, a2 sin(w2 t), a3 sin(w3 t)) with its own w2, w3: SignalGrid's algorithm in
/// lanes (a rotation by w dt/2 per grid point, sin and cos anew every 32 points).
template <class S>
struct LaneSignals {
  LaneSignals(double c, double a2, const S& w2, double a3, const S& w3, double dt)
      : c(c), a2(a2), a3(a3), w2(w2), w3(w3), dt(dt), half(0.5 * dt) {
    rs2 = Ops<S>::sin(w2 * half);
    rc2 = Ops<S>::cos(w2 * half);
    rs3 = Ops<S>::sin(w3 * half);
    rc3 = Ops<S>::cos(w3 * half);
    anchor(0);
  }
  std::array<S, 3> at(long j) {
    if (j != j_) {
      if (j == j_ + 1 && j % pi_robust::SignalGrid::anchor_every != 0) {
        j_ = j;
        const S s2n = s2 * rc2 + c2 * rs2, c2n = c2 * rc2 - s2 * rs2;
        const S s3n = s3 * rc3 + c3 * rs3, c3n = c3 * rc3 - s3 * rs3;
        s2 = s2n;
        c2 = c2n;
        s3 = s3n;
        c3 = c3n;
      } else {
        anchor(j);
      }
    }
    return {broadcast<S>(c), 0.0 + a2 * s2, 0.0 + a3 * s3};
  }
  void anchor(long j) {
    j_ = j;
    const double t0 = static_cast<double>(j / 2) * dt;
    const double t = (j % 2 == 0) ? t0 : t0 + half;
    const S th2 = w2 * t + 0.0, th3 = w3 * t + 0.0;
    s2 = Ops<S>::sin(th2);
    c2 = Ops<S>::cos(th2);
    s3 = Ops<S>::sin(th3);
    c3 = Ops<S>::cos(th3);
  }
  double c, a2, a3;
  S w2, w3, rs2, rc2, rs3, rc3, s2, c2, s3, c3;
  double dt, half;
  long j_ = -1;
};

}  // namespace lanes

// ---- the benchmark ------------------------------------------------------------------------------
namespace {

struct Scenario {
  std::vector<double> mass;      // true mass per run
  std::vector<double> w2, w3;    // per-lane signals: frequencies per run
  bool per_lane = false;
  double t_final = 2.0, dt = 1e-4, settling = 1.0, max_abs_state = 1e6;
  std::vector<pi_robust::Signal> signals(std::size_t r) const {
    if (!per_lane)
      return {pi_robust::Signal(5.0), pi_robust::Signal(0.0, {pi_robust::Sine{10.0, 5.0, 0.0}}),
              pi_robust::Signal(0.0, {pi_robust::Sine{20.0, 10.0, 0.0}})};
    return {pi_robust::Signal(5.0), pi_robust::Signal(0.0, {pi_robust::Sine{10.0, w2[r], 0.0}}),
            pi_robust::Signal(0.0, {pi_robust::Sine{20.0, w3[r], 0.0}})};
  }
};

struct RunOut {
  Eigen::Matrix<double, 17, 1> final_state;
  double max_e[2], rms_e[2], last_e[2], max_u[2];
  bool diverged = false;
  long failed_at = 0;
};

/// All runs through the template with S (groups of W runs).
template <class S>
std::vector<RunOut> run_all(const Ctrl& ctrl, const Scenario& sc) {
  using O = lanes::Ops<S>;
  constexpr int W = O::W;
  const lanes::Design c = lanes::design_of(ctrl);
  const long steps = std::lround(sc.t_final / sc.dt);
  const double start = pi_robust::detail::checked_window_start(sc.settling, steps, sc.dt);
  const std::size_t n = sc.mass.size();
  std::vector<RunOut> out(n);
  for (std::size_t g = 0; g < n; g += W) {
    lanes::Plant<S> p;
    S w2 = lanes::broadcast<S>(0.0), w3 = w2;
    p.k_m = p.kp_m = p.inv_m = w2;
    for (int l = 0; l < W; ++l) {
      const pi_robust::ThreeMassChain true_plant(sc.mass[g + l]);  // its k / m, kp / m, 1 / m
      O::set_lane(p.k_m, l, true_plant.k() / true_plant.m());
      O::set_lane(p.kp_m, l, true_plant.kp() / true_plant.m());
      O::set_lane(p.inv_m, l, 1.0 / true_plant.m());
      if (sc.per_lane) {
        O::set_lane(w2, l, sc.w2[g + l]);
        O::set_lane(w3, l, sc.w3[g + l]);
      }
    }
    lanes::Joint<S> s;
    for (auto& v : s.x) v = lanes::broadcast<S>(0.0);
    for (auto& v : s.z) v = lanes::broadcast<S>(0.0);
    lanes::Metrics<S> m;
    if (sc.per_lane) {
      lanes::LaneSignals<S> d(5.0, 10.0, w2, 20.0, w3, sc.dt);
      lanes::run_group(c, p, s, d, sc.dt, steps, start, sc.max_abs_state, m);
    } else {
      lanes::SharedSignals d(sc.signals(0), sc.dt);
      lanes::run_group(c, p, s, d, sc.dt, steps, start, sc.max_abs_state, m);
    }
    for (int l = 0; l < W; ++l) {
      RunOut& r = out[g + l];
      for (int j = 0; j < 6; ++j) r.final_state(j) = O::lane(s.x[j], l);
      for (int j = 0; j < 11; ++j) r.final_state(6 + j) = O::lane(s.z[j], l);
      for (int j = 0; j < 2; ++j) {
        r.max_e[j] = O::lane(m.max_e[j], l);
        r.rms_e[j] = std::sqrt(O::lane(m.sum_e2[j], l) / static_cast<double>(m.count));
        r.last_e[j] = O::lane(m.last_e[j], l);
        r.max_u[j] = O::lane(m.max_u[j], l);
      }
      r.failed_at = m.failed_at[static_cast<std::size_t>(l)];
      r.diverged = r.failed_at != 0;
    }
  }
  return out;
}

std::vector<pi_robust::BatchRun<pi_robust::ThreeMassChain, pi_robust::PiObservers>> library_runs(const Ctrl& ctrl,
                                                                                                 const Scenario& sc) {
  std::vector<pi_robust::BatchRun<pi_robust::ThreeMassChain, pi_robust::PiObservers>> runs;
  for (std::size_t r = 0; r < sc.mass.size(); ++r) {
    pi_robust::SimulationOptions opt;
    opt.t_final = sc.t_final;
    opt.dt = sc.dt;
    opt.max_abs_state = sc.max_abs_state;
    const pi_robust::ThreeMassChain::State x0 = pi_robust::ThreeMassChain::State::Zero();
    runs.push_back({pi_robust::ThreeMassChain(sc.mass[r]), ctrl, sc.signals(r), {}, x0,
                    ctrl.initial_observer_state(x0.head<3>()), opt});
  }
  return runs;
}

template <class F>
double seconds(F&& f) {
  const auto t0 = Clock::now();
  f();
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

/// |a - b| relative to |b|, or to `scale` if larger: the final tracking error y(T) - y_ref is
/// the small difference of two numbers of the size of y_ref, so its rounding is relative to that.
double rel(double a, double b, double scale = 0.0) {
  return a == b ? 0.0 : std::abs(a - b) / std::max(std::abs(b), scale);
}

double output_scale[2] = {0.0, 0.0};  // |y_ref| of the two outputs (set in main)

/// How far runs are from reference runs: per block (x, z) max |a - b| / max |b| of the final
/// state, the metrics relative each; diverged runs must diverge at the same step.
struct Check {
  double x = 0.0, z = 0.0, metrics = 0.0, vs_file = -1.0;
  long compared = 0, bit_identical = 0, diverged = 0;
  double worst() const { return std::max({x, z, metrics}); }
};

Check compare_runs(const std::vector<RunOut>& got, const std::vector<RunOut>& ref, double tolerance, const char* what) {
  Check c;
  for (std::size_t r = 0; r < got.size(); ++r) {
    if (ref[r].diverged || got[r].diverged) {
      if (ref[r].diverged != got[r].diverged || ref[r].failed_at != got[r].failed_at) {
        std::cerr << "lanes: " << what << ", run " << r << ": divergence differs (reference " << ref[r].diverged
                  << " at step " << ref[r].failed_at << ", this " << got[r].diverged << " at step "
                  << got[r].failed_at << ")\n";
        std::exit(1);
      }
      ++c.diverged;
      continue;
    }
    const auto& a = got[r].final_state;
    const auto& b = ref[r].final_state;
    const double dx = (a.head<6>() - b.head<6>()).cwiseAbs().maxCoeff() / b.head<6>().cwiseAbs().maxCoeff();
    const double dz = (a.tail<11>() - b.tail<11>()).cwiseAbs().maxCoeff() / b.tail<11>().cwiseAbs().maxCoeff();
    double dm = 0.0;
    for (int j = 0; j < 2; ++j)
      dm = std::max({dm, rel(got[r].max_e[j], ref[r].max_e[j]), rel(got[r].rms_e[j], ref[r].rms_e[j]),
                     rel(got[r].last_e[j], ref[r].last_e[j], output_scale[j]), rel(got[r].max_u[j], ref[r].max_u[j])});
    c.x = std::max(c.x, dx);
    c.z = std::max(c.z, dz);
    c.metrics = std::max(c.metrics, dm);
    c.bit_identical += (a == b) ? 1 : 0;
    ++c.compared;
    if (!(dx <= tolerance && dz <= tolerance && dm <= tolerance)) {
      std::cerr << "lanes: " << what << ", run " << r << ": differs from the reference (final x " << dx << ", z "
                << dz << " relative; metrics " << dm << "; tolerance " << tolerance << ")\n";
      std::exit(1);
    }
  }
  return c;
}

/// The library's runs of the check set as text (%.17g: read back exactly), for a build with
/// other flags to compare against (--write-reference / --reference).
void write_runs(const std::string& path, const std::vector<RunOut>& runs) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) {
    std::cerr << "lanes: cannot write " << path << "\n";
    std::exit(1);
  }
  for (const RunOut& r : runs) {
    std::fprintf(f, "%d %ld", r.diverged ? 1 : 0, r.failed_at);
    for (int j = 0; j < 17; ++j) std::fprintf(f, " %.17g", r.final_state(j));
    for (int j = 0; j < 2; ++j) std::fprintf(f, " %.17g %.17g %.17g %.17g", r.max_e[j], r.rms_e[j], r.last_e[j], r.max_u[j]);
    std::fprintf(f, "\n");
  }
  std::fclose(f);
}

std::vector<RunOut> read_runs(const std::string& path, std::size_t n) {
  std::ifstream in(path);
  std::vector<RunOut> runs(n);
  for (RunOut& r : runs) {
    int d = 0;
    in >> d >> r.failed_at;
    r.diverged = d != 0;
    for (int j = 0; j < 17; ++j) {
      std::string v;  // "nan" for a diverged run
      in >> v;
      r.final_state(j) = std::strtod(v.c_str(), nullptr);
    }
    for (int j = 0; j < 2; ++j) {
      std::string v[4];
      in >> v[0] >> v[1] >> v[2] >> v[3];
      r.max_e[j] = std::strtod(v[0].c_str(), nullptr);
      r.rms_e[j] = std::strtod(v[1].c_str(), nullptr);
      r.last_e[j] = std::strtod(v[2].c_str(), nullptr);
      r.max_u[j] = std::strtod(v[3].c_str(), nullptr);
    }
  }
  if (!in) {
    std::cerr << "lanes: " << path << ": not a reference written by --write-reference with the same --runs\n";
    std::exit(1);
  }
  return runs;
}

}  // namespace

int main(int argc, char** argv) {
  std::string design_path, signals = "shared", write_reference, reference;
  Check library_vs_file;
  library_vs_file.vs_file = -1.0;
  long n_runs = 64;
  int rounds = 5;
  double tolerance = 1e-12;
  Scenario sc;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::cerr << "missing value after " << a << "\n";
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--design") design_path = next();
    else if (a == "--runs") n_runs = std::stol(next());
    else if (a == "--t-final") sc.t_final = std::stod(next());
    else if (a == "--dt") sc.dt = std::stod(next());
    else if (a == "--rounds") rounds = std::stoi(next());
    else if (a == "--signals") signals = next();
    else if (a == "--tolerance") tolerance = std::stod(next());
    else if (a == "--write-reference") write_reference = next();
    else if (a == "--reference") reference = next();
    else {
      std::cerr << "usage: lanes --design FILE [--runs N] [--t-final S] [--dt S] [--rounds R] "
                   "[--signals shared|per-lane] [--tolerance T] [--write-reference FILE] [--reference FILE]\n";
      return 2;
    }
  }
  if (design_path.empty() || n_runs <= 0 || n_runs % 8 != 0 || (signals != "shared" && signals != "per-lane")) {
    std::cerr << "lanes: --design FILE is required (IoLinearizingController.export_design), --runs must be a "
                 "positive multiple of 8, --signals shared or per-lane\n";
    return 2;
  }
  sc.per_lane = signals == "per-lane";
  sc.settling = std::min(1.0, 0.5 * sc.t_final);
  std::optional<Ctrl> loaded;
  try {
    const pi_robust::DesignFile f = pi_robust::read_design(design_path);
    if (f.model != "ThreeMassChain" || f.observer != "pi")
      throw std::runtime_error("written for model '" + f.model + "', observer '" + f.observer +
                               "'; this benchmark needs ThreeMassChain with PI-observers");
    const auto& p = f.get("parameters", 3);
    loaded.emplace(pi_robust::load_controller<pi_robust::ThreeMassChain, pi_robust::PiObservers>(
        f, pi_robust::ThreeMassChain(p[0], p[1], p[2])));
  } catch (const std::exception& e) {
    std::cerr << "lanes: " << design_path << ": " << e.what() << "\n";
    return 1;
  }
  const Ctrl& ctrl = *loaded;
  output_scale[0] = std::abs(ctrl.reference()(0));
  output_scale[1] = std::abs(ctrl.reference()(1));
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> spread(0.9, 1.1);
  for (long r = 0; r < n_runs; ++r) {
    sc.mass.push_back(ctrl.model().m() * spread(rng));
    sc.w2.push_back(5.0 * spread(rng));
    sc.w3.push_back(10.0 * spread(rng));
  }
  const long steps = std::lround(sc.t_final / sc.dt);

  // ---- 1. every lane against the library's own scalar loop ------------------------------------
  // The library's runs of the check set: final state from pi_robust::simulate, metrics from
  // pi_robust::simulate_batch (simulate_metrics); one run made to diverge at once (run 5: lane 5
  // of W = 8, lane 1 of W = 4 and W = 2) to see that the other lanes of its group are untouched
  // and that it stops at the step where the library's run stops.
  Scenario check = sc;
  check.mass[5] = 1e-9;  // a (nearly) massless plant: diverges in its first steps
  std::vector<RunOut> lib(check.mass.size());
  {
    auto runs = library_runs(ctrl, check);
    pi_robust::BatchOptions bo;
    bo.settling_time = check.settling;
    bo.threads = 1;
    const auto sums = pi_robust::simulate_batch(runs, bo);
    for (std::size_t r = 0; r < runs.size(); ++r) {
      RunOut& o = lib[r];
      o.diverged = sums[r].diverged;
      o.failed_at = sums[r].diverged ? sums[r].steps : 0;
      for (int j = 0; j < 2; ++j) {
        o.max_e[j] = sums[r].max_abs_tracking_error(j);
        o.rms_e[j] = sums[r].rms_tracking_error(j);
        o.last_e[j] = sums[r].final_tracking_error(j);
        o.max_u[j] = sums[r].max_abs_input(j);
      }
      o.final_state.setConstant(std::numeric_limits<double>::quiet_NaN());
      if (o.diverged) continue;
      pi_robust::SimulationOptions opt = runs[r].options;
      opt.record_every = steps;
      const pi_robust::SimulationLog log =
          pi_robust::simulate(runs[r].plant, ctrl, runs[r].disturbance, runs[r].x0, runs[r].z0, opt);
      o.final_state << log.x.col(log.x.cols() - 1), log.z.col(log.z.cols() - 1);
    }
  }
  if (!write_reference.empty()) write_runs(write_reference, lib);
  std::vector<RunOut> file_ref;
  if (!reference.empty()) {
    file_ref = read_runs(reference, lib.size());
    // the library's loop of this build against the reference build's (e.g. -march=native vs -O3)
    library_vs_file = compare_runs(lib, file_ref, std::numeric_limits<double>::infinity(), "library vs reference file");
  }
  std::vector<Check> checks;
  auto check_all = [&](const std::vector<RunOut>& got, const char* what) {
    checks.push_back(compare_runs(got, lib, tolerance, what));
    if (!file_ref.empty())
      checks.back().vs_file = compare_runs(got, file_ref, std::numeric_limits<double>::infinity(), what).worst();
  };
  check_all(run_all<double>(ctrl, check), "double");
  check_all(run_all<Eigen::Array<double, 2, 1>>(ctrl, check), "W = 2");
  check_all(run_all<Eigen::Array<double, 4, 1>>(ctrl, check), "W = 4");
  check_all(run_all<Eigen::Array<double, 8, 1>>(ctrl, check), "W = 8");

  // ---- 2. timing: the library's batch (1 thread) against the template, interleaved ----------------
  auto runs = library_runs(ctrl, sc);
  pi_robust::BatchOptions bo;
  bo.settling_time = sc.settling;
  bo.threads = 1;
  const char* names[] = {"library simulate_batch (1 thread)", "template, double", "template, W = 2",
                         "template, W = 4", "template, W = 8"};
  double best[5];
  std::fill(best, best + 5, std::numeric_limits<double>::infinity());
  volatile double sink = 0.0;
  for (int round = 0; round < rounds; ++round) {
    best[0] = std::min(best[0], seconds([&] { sink = sink + pi_robust::simulate_batch(runs, bo)[0].max_abs_input(0); }));
    best[1] = std::min(best[1], seconds([&] { sink = sink + run_all<double>(ctrl, sc)[0].max_u[0]; }));
    best[2] = std::min(best[2], seconds([&] { sink = sink + run_all<Eigen::Array<double, 2, 1>>(ctrl, sc)[0].max_u[0]; }));
    best[3] = std::min(best[3], seconds([&] { sink = sink + run_all<Eigen::Array<double, 4, 1>>(ctrl, sc)[0].max_u[0]; }));
    best[4] = std::min(best[4], seconds([&] { sink = sink + run_all<Eigen::Array<double, 8, 1>>(ctrl, sc)[0].max_u[0]; }));
  }
  const double run_steps = static_cast<double>(n_runs) * static_cast<double>(steps);

  std::printf("{\n  \"what\": \"FEASIBILITY BENCHMARK (bench/cpp/lanes.cpp), not the library implementation\",\n");
#ifdef PI_ROBUST_BENCH_FLAGS
  std::printf("  \"flags\": \"%s\",\n", PI_ROBUST_BENCH_FLAGS);
#endif
#if defined(__clang__)
  std::printf("  \"compiler\": \"clang %s\",\n", __clang_version__);
#elif defined(__GNUC__)
  std::printf("  \"compiler\": \"g++ %s\",\n", __VERSION__);
#endif
  std::printf("  \"eigen_simd\": \"%s\", \"eigen_vectorized_double_sin\": %s,\n", Eigen::SimdInstructionSetsInUse(),
              Eigen::internal::packet_traits<double>::HasSin ? "true" : "false");
  std::printf("  \"design\": \"%s\", \"signals\": \"%s\", \"runs\": %ld, \"steps\": %ld, \"dt\": %.17g, \"rounds\": %d,\n",
              design_path.c_str(), signals.c_str(), n_runs, steps, sc.dt, rounds);
  std::printf("  \"check\": {\"tolerance\": %.3g, \"reference_file\": \"%s\"", tolerance, reference.c_str());
  if (!reference.empty())
    std::printf(", \"library_this_build_vs_reference_file\": {\"max_rel_final_x\": %.3e, \"max_rel_final_z\": %.3e, "
                "\"max_rel_metric\": %.3e, \"bit_identical_runs\": %ld}",
                library_vs_file.x, library_vs_file.z, library_vs_file.metrics, library_vs_file.bit_identical);
  const char* check_names[] = {"double", "W = 2", "W = 4", "W = 8"};
  for (std::size_t k = 0; k < checks.size(); ++k) {
    const Check& c = checks[k];
    std::printf(",\n    \"%s\": {\"runs_compared\": %ld, \"bit_identical\": %ld, \"diverged_matched\": %ld, "
                "\"max_rel_final_x\": %.3e, \"max_rel_final_z\": %.3e, \"max_rel_metric\": %.3e",
                check_names[k], c.compared, c.bit_identical, c.diverged, c.x, c.z, c.metrics);
    if (c.vs_file >= 0.0) std::printf(", \"max_rel_vs_reference_file\": %.3e", c.vs_file);
    std::printf("}");
  }
  std::printf("},\n");
  std::printf("  \"ns_per_run_step\": {");
  for (int k = 0; k < 5; ++k)
    std::printf("%s\"%s\": %.2f", k ? ", " : "", names[k], 1e9 * best[k] / run_steps);
  std::printf("},\n  \"speedup_vs_library\": {");
  for (int k = 1; k < 5; ++k) std::printf("%s\"%s\": %.3f", k > 1 ? ", " : "", names[k], best[0] / best[k]);
  std::printf("}\n}\n");
  return 0;
}

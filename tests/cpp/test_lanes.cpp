// Runs in SIMD lanes (lanes.hpp, lane_loops.hpp): the lane type's arithmetic against double's,
// and simulate_batch with lanes = 2, 4, 8 against the same batch with lanes = 1 (every run
// alone in the scalar loop), which must be bit-identical, run by run, each run stepped at the
// lane width the plan gives it (lane_width), W = 8 skipped where the CPU has no AVX-512 (it would
// be capped to 4 and repeat that case): continuous and sampled,
// with per-run plants, gains, references, noise, dropouts and fault monitors, a lane that
// diverges inside a group, groups of fewer runs than lanes, and runs that cannot share lanes.

#include <pi_robust/batch.hpp>
#include <pi_robust/lanes.hpp>
#include <pi_robust/models/three_mass_chain.hpp>

#include <cmath>
#include <cstring>
#include <limits>
#include <utility>
#include <vector>

#include "paper_loop.hpp"
#include "test_support.hpp"

namespace {

using pi_robust::BatchOptions;
using pi_robust::BatchRun;
using pi_robust::Lanes;
using pi_robust::RunSummary;
using pi_robust::ThreeMassChain;
using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;
using Run = BatchRun<ThreeMassChain, pi_robust::PiObservers>;

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

template <class V>
bool same_bits(const V& a, const V& b) {
  for (Eigen::Index i = 0; i < a.size(); ++i)
    if (!same_bits(a(i), b(i))) return false;
  return true;
}

/// Every field of two summaries, bit for bit.
bool same_summary(const RunSummary<ThreeMassChain>& a, const RunSummary<ThreeMassChain>& b) {
  return a.diverged == b.diverged && same_bits(a.failure_time, b.failure_time) && a.steps == b.steps &&
         a.message == b.message && a.error == b.error && same_bits(a.max_abs_tracking_error, b.max_abs_tracking_error) &&
         same_bits(a.rms_tracking_error, b.rms_tracking_error) &&
         same_bits(a.final_tracking_error, b.final_tracking_error) && same_bits(a.max_abs_input, b.max_abs_input) &&
         same_bits(a.alarm_time, b.alarm_time) && a.alarm_channel == b.alarm_channel &&
         a.alarm_samples == b.alarm_samples && same_bits(a.peak_statistic, b.peak_statistic) &&
         same_bits(a.residual_sum, b.residual_sum) && same_bits(a.residual_sum_squares, b.residual_sum_squares) &&
         same_bits(a.residual_count, b.residual_count);
}

/// The comparisons and the mask logic against double lane by lane, NaN, infinities and signed
/// zeros included, for W = 2, 4 and (only where the CPU has AVX-512, since W = 8 never runs
/// elsewhere) 8, which has its own AVX-512 overloads (lanes.hpp); also all_finite and
/// all_within (a sum and a maximum per lane).
template <int W>
bool masks_exact() {
  using L = Lanes<W>;
  using M = pi_robust::LaneMask<W>;
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const double all_a[8] = {1.0, nan, -0.0, inf, 2.0, -inf, 3.0, 1e-300};
  const double all_b[8] = {1.0, 1.0, 0.0, inf, nan, 0.0, -3.0, 2e-300};
  bool exact = true;
  for (int chunk = 0; chunk < 8 / W; ++chunk) {
    const double* av = all_a + chunk * W;
    const double* bv = all_b + chunk * W;
    L a, b;
    for (int l = 0; l < W; ++l) {
      a.set(l, av[l]);
      b.set(l, bv[l]);
    }
    const M eq = a == b, ne = a != b, lt = a < b, le = a <= b, gt = a > b, ge = a >= b, z = a == 0.0;
    const M both = (a == b) | (b == 0.0), one = (a < b) & !(b == 0.0);
    const L mx = pi_robust::max(a, b), mn = pi_robust::min(a, b), sel = pi_robust::select(both, a, b);
    pi_robust::LaneStatus<W> status;
    status |= pi_robust::flag(lt, 4u);
    const M clean = pi_robust::none_of_flags(status, 4u);
    Eigen::Matrix<L, 2, 1> v;
    v << a, b;
    const M finite = pi_robust::all_finite(v), within = pi_robust::all_within(v, 2.5);
    const M unbounded = pi_robust::all_within(v, inf);
    for (int l = 0; l < W; ++l) {
      const double x = av[l], y = bv[l];
      const Eigen::Vector2d d(x, y);
      exact = exact && eq[l] == (x == y) && ne[l] == (x != y) && lt[l] == (x < y) && le[l] == (x <= y);
      exact = exact && gt[l] == (x > y) && ge[l] == (x >= y) && z[l] == (x == 0.0);
      exact = exact && both[l] == ((x == y) || (y == 0.0)) && one[l] == ((x < y) && !(y == 0.0));
      exact = exact && same_bits(mx[l], std::max(x, y)) && same_bits(mn[l], std::min(x, y));
      exact = exact && same_bits(sel[l], both[l] ? x : y) && clean[l] == !(x < y);
      exact = exact && finite[l] == d.allFinite() && within[l] == (d.array().abs() <= 2.5).all();
      exact = exact && unbounded[l] == (d.array().abs() <= inf).all();
    }
  }
  return exact;
}
// W = 8 compiled for AVX-512, as the batch's W = 8 loop (its overloads are inlined there only)
PI_ROBUST_LANE_TARGET_8 PI_ROBUST_FLATTEN bool masks_exact_8() { return masks_exact<8>(); }

void check_masks() {
  PR_CHECK(masks_exact<2>());
  PR_CHECK(masks_exact<4>());
  if (pi_robust::max_lane_width() >= 8) PR_CHECK(masks_exact_8());
}

void check_lane_arithmetic() {
  using L = Lanes<4>;
  L a, b;
  const double av[4] = {1.5, -2.25, 1e-300, 3.0}, bv[4] = {0.1, 7.0, -1e300, 0.0};
  for (int l = 0; l < 4; ++l) {
    a.set(l, av[l]);
    b.set(l, bv[l]);
  }
  const L c = (a * b + 2.0 * a) / (b - 0.5) - a;
  const L s = pi_robust::sin(a), p = pi_robust::pow(a, 3.0);
  const pi_robust::LaneMask<4> lt = a < b;
  bool exact = true;
  for (int l = 0; l < 4; ++l) {
    exact = exact && same_bits(c[l], (av[l] * bv[l] + 2.0 * av[l]) / (bv[l] - 0.5) - av[l]);
    exact = exact && same_bits(s[l], std::sin(av[l])) && same_bits(p[l], std::pow(av[l], 3.0));
    exact = exact && lt[l] == (av[l] < bv[l]);
  }
  PR_CHECK(exact);
  const L q = 1.0 / b;  // lane 3: 1/0 = inf
  PR_CHECK(!pi_robust::all_of(pi_robust::is_finite(q)));
  PR_CHECK(pi_robust::is_finite(q)[0] && !pi_robust::is_finite(q)[3]);
  const L sel = pi_robust::select(lt, a, b);
  PR_CHECK(same_bits(sel[0], bv[0]) && same_bits(sel[1], av[1]));

  // the 2 x 2 solve with per-lane pivoting equals the double one lane by lane (also a swap in
  // one lane only and a singular lane)
  Eigen::Matrix<L, 2, 2> m;
  Eigen::Matrix<L, 2, 1> r;
  const double mats[4][4] = {{2.0, 1.0, 0.5, 3.0}, {0.1, 1.0, 4.0, 2.0}, {1.0, 2.0, 2.0, 4.0}, {3.0, 0.0, 0.0, 0.5}};
  for (int l = 0; l < 4; ++l) {
    m(0, 0).set(l, mats[l][0]);
    m(0, 1).set(l, mats[l][1]);
    m(1, 0).set(l, mats[l][2]);
    m(1, 1).set(l, mats[l][3]);
    r(0).set(l, 1.0 + l);
    r(1).set(l, -2.0);
  }
  const L ratio = pi_robust::detail::solve_partial_pivot<2, 4>(m, r);
  bool same = true;
  for (int l = 0; l < 4; ++l) {
    Eigen::Matrix2d md;
    md << mats[l][0], mats[l][1], mats[l][2], mats[l][3];
    Eigen::Vector2d rd(1.0 + l, -2.0);
    const double rd_ratio = pi_robust::detail::solve_partial_pivot<2>(md, rd);
    same = same && same_bits(ratio[l], rd_ratio);
    if (rd_ratio > 0.0) same = same && same_bits(r(0)[l], rd(0)) && same_bits(r(1)[l], rd(1));
  }
  PR_CHECK(same);
  PR_CHECK(ratio[2] == 0.0);  // the singular lane
  check_masks();
}

/// The runs of the check: the paper's loop with the true mass spread, per-run observer radius
/// (other gains), references and initial states; sampled runs with per-run noise, seeds,
/// dropouts and monitors.
std::vector<Run> runs(int n, double ts, bool with_divergence) {
  std::vector<Run> out;
  const Ctrl base = pi_robust_test::paper_controller(ts);
  for (int i = 0; i < n; ++i) {
    Ctrl c = base;
    if (i % 3 == 1) {  // a different reference and a lower input limit for some runs
      c.set_reference(Ctrl::Output(0.2, 0.25));
      c.set_input_limits(Ctrl::Input(-40.0, -40.0), Ctrl::Input(40.0, 40.0));
    }
    const double m = 0.5 * (0.9 + 0.2 * i / std::max(1, n - 1));
    ThreeMassChain plant(m, 217.0 * (1.0 + 0.01 * (i % 5)), 63.5);
    ThreeMassChain::State x0 = ThreeMassChain::State::Zero();
    x0(0) = 0.001 * (i % 4);
    ThreeMassChain::Measurement y0;
    plant.measure(x0, y0);
    pi_robust::SimulationOptions opt;
    opt.t_final = 0.15;
    opt.dt = ts > 0 ? 0.5 * ts : 1e-4;
    if (ts > 0) {
      opt.sample_every = std::lround(ts / opt.dt);
      opt.noise_std = {1e-6 * (i % 2), 1e-6, 2e-6};
      opt.noise_seed = static_cast<std::uint64_t>(100 + i);
      if (i % 4 == 2) opt.dropouts.push_back({0.05, 0.06, 2});
      if (i % 2 == 0) {
        Ctrl::Monitor::Settings s;
        s.kind = pi_robust::DetectorKind::kCusum;
        s.scale = Ctrl::Residual::Constant(1.0);
        s.threshold = Ctrl::Residual::Constant(50.0);
        s.start_sample = 50;
        c.set_monitor(s);
      }
    }
    if (with_divergence && i == 2) opt.max_abs_state = 0.05;  // this run cannot share a group
    Run r{plant, c, pi_robust_test::paper_disturbance(), {}, x0, c.initial_observer_state(y0), opt, {}};
    if (with_divergence && i == 5) r.x0(0) = 2e6;  // above max_abs_state: diverges at once, in a group
    out.push_back(r);
  }
  return out;
}

/// The lane width each run of `rs` must run at for lanes = w: the runs that can share lanes
/// (all but `alone`, here of one key: same steps, dt, sampling and limits) fill groups of
/// min(w, max_lane_width()) in order, a short last group padded; a group of one runs alone (1).
std::vector<int> expected_widths(std::size_t n, int w, std::size_t alone) {
  const int width = std::min(w, pi_robust::max_lane_width());
  std::vector<std::size_t> shared;
  for (std::size_t i = 0; i < n; ++i)
    if (i != alone) shared.push_back(i);
  std::vector<int> out(n, 1);
  const std::size_t W = static_cast<std::size_t>(width);
  for (std::size_t g = 0; g < shared.size(); g += W) {
    const std::size_t size = std::min(W, shared.size() - g);
    for (std::size_t j = g; j < g + size; ++j) out[shared[j]] = size > 1 ? width : 1;
  }
  return out;
}

void check_against_scalar(const std::vector<Run>& rs, const char* what, std::size_t alone) {
  BatchOptions scalar;
  scalar.settling_time = 0.05;
  scalar.threads = 1;
  scalar.lanes = 1;
  const std::vector<RunSummary<ThreeMassChain>> ref = pi_robust::simulate_batch(rs, scalar);
  for (const RunSummary<ThreeMassChain>& r : ref) PR_CHECK(r.lane_width == 1);
  for (const auto& [w, threads] : {std::pair<int, unsigned>{2, 1}, {4, 1}, {4, 2}, {8, 1}}) {
    if (w > pi_robust::max_lane_width()) {  // capped to the widest: it would repeat that case
      std::printf("%s: W = %d skipped: this CPU's widest lane group is %d\n", what, w, pi_robust::max_lane_width());
      continue;
    }
    BatchOptions lanes = scalar;
    lanes.lanes = w;
    lanes.threads = threads;
    const std::vector<RunSummary<ThreeMassChain>> got = pi_robust::simulate_batch(rs, lanes);
    const std::vector<int> widths = expected_widths(rs.size(), w, alone);
    bool same = got.size() == ref.size();
    for (std::size_t i = 0; same && i < ref.size(); ++i) {
      // the run really was stepped in lanes of this width (a silent fallback to the scalar
      // loop would agree bit for bit as well)
      if (!same_summary(got[i], ref[i]) || got[i].lane_width != widths[i]) {
        std::fprintf(stderr, "%s: W = %d, threads %u: run %zu differs (%s / %s) or ran %d wide, not %d\n", what, w,
                     threads, i, got[i].message.c_str(), ref[i].message.c_str(), got[i].lane_width, widths[i]);
        same = false;
      }
    }
    PR_CHECK(same);
  }
}

/// The unit step response of (s + 50)^4 / (s + 50)^4 closed around the x3 chain, minus 1
/// (the tracking error per unit step): -exp(-50 t) (1 + 50 t + (50 t)^2 / 2 + (50 t)^3 / 6).
double chain4_error(double t) {
  const double s = 50.0 * t;
  return -std::exp(-s) * (1.0 + s + s * s / 2.0 + s * s * s / 6.0);
}

void check_batches() {
  // continuous time, 11 runs (groups of 8 + 2 and the like; run 2 alone), one diverging in a group
  const std::vector<Run> cont = runs(11, 0.0, true);
  check_against_scalar(cont, "continuous", 2);
  BatchOptions one;
  one.settling_time = 0.05;
  one.lanes = 4;
  const std::vector<RunSummary<ThreeMassChain>> out = pi_robust::simulate_batch(cont, one);
  PR_CHECK(out[5].diverged && out[5].steps == 1 && out[5].message.find("plant state") != std::string::npos);
  PR_CHECK(!out[4].diverged && !out[6].diverged && std::isfinite(out[6].rms_tracking_error(1)));
  // The loop tracks as designed (not a vacuous agreement): run 0 (true m = 0.45, the PI-observers
  // rejecting the mismatch and the disturbances) follows the 0.3 step of x3 through the closed
  // chain (s + 50)^4 over the window [0.05, 0.15] s. Analytic: max |e| = 0.22727 (at t = 0.05),
  // RMS 0.11391 (the samples of dt = 1e-4), e(0.15) = -0.017744; measured 0.22775, 0.11428,
  // -0.017817: 4.8e-4, 3.7e-4 and 7.3e-5 off; held to about 5x that.
  double rms = 0.0, n = 0.0;
  for (long k = 500; k <= 1500; ++k, n += 1.0) rms += std::pow(0.3 * chain4_error(1e-4 * static_cast<double>(k)), 2);
  rms = std::sqrt(rms / n);
  PR_CHECK_NEAR(out[0].max_abs_tracking_error(1), 0.3 * std::abs(chain4_error(0.05)), 2.5e-3);
  PR_CHECK_NEAR(out[0].rms_tracking_error(1), rms, 2e-3);
  PR_CHECK_NEAR(out[0].final_tracking_error(1), 0.3 * chain4_error(0.15), 4e-4);

  // sampled (Ts = 1e-4, two RK4 steps a sample): noise, seeds, dropouts, monitors per run
  const std::vector<Run> samp = runs(9, 1e-4, false);
  check_against_scalar(samp, "sampled", samp.size());  // all share (the last alone where 9 = W k + 1)
  const std::vector<RunSummary<ThreeMassChain>> s = pi_robust::simulate_batch(samp, one);
  PR_CHECK(s[0].residual_count(0) > 0.0 && s[1].residual_count(0) == 0.0);  // monitored runs only

  PR_CHECK(pi_robust_test::throws_invalid(
      [&] {
        BatchOptions bad;
        bad.lanes = 3;
        pi_robust::simulate_batch(cont, bad);
      },
      "lanes must be 0"));
}

}  // namespace

int main() {
  check_lane_arithmetic();
  check_batches();
  return pi_robust_test::finish("test_lanes");
}

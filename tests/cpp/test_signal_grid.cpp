// SignalGrid (signals on the RK4 half-step grid of a fixed-step loop, sines advanced by rotation)
// against direct evaluation of the same Signal, values and derivatives.

#include <pi_robust/signals.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "test_support.hpp"

namespace {

void check_signal_grid() {
  using pi_robust::Signal;
  using pi_robust::Sine;
  using pi_robust::Step;
  using pi_robust::Table;
  const std::vector<Signal> signals{
      Signal(5.0),
      Signal(0.0, {Sine{10.0, 5.0, 0.0}}),
      Signal(0.5, {Sine{20.0, 10.0, 0.3}, Sine{-1.5, 347.0, 1.0}}),
      Signal(0.1, {Sine{2.0, 3.0, 0.0}}, {Table({0.0, 0.01, 0.02}, {0.0, 1.0, -1.0})}, {Step{0.005, 2.0, 300.0, 3}}),
  };
  const double dt = 1e-4;
  pi_robust::SignalGrid grid(signals, dt);
  PR_CHECK(grid.size() == signals.size());
  // What two correct evaluations may differ by: the rounding of the argument w t + p (a few
  // ulps of its size) and of 32 rotations, times the amplitude; derivative k scales by w^k.
  const double eps = std::numeric_limits<double>::epsilon(), t_max = 3.0;
  std::vector<double> bound(signals.size(), 0.0), omega_max(signals.size(), 1.0);
  for (std::size_t c = 0; c < signals.size(); ++c)
    for (const Sine& s : signals[c].sines()) {
      bound[c] += std::abs(s.amplitude) * (64 * eps + 4 * eps * (std::abs(s.omega) * t_max + std::abs(s.phase)));
      omega_max[c] = std::max(omega_max[c], std::abs(s.omega));
    }
  double worst = 0.0, worst_derivative = 0.0;  // error / bound
  const int order = 4;
  for (long j = 0; j <= 2 * 30000; ++j) {  // 3 s: 1875 anchorings, rotations in between
    grid.seek(j);
    const double t = (j % 2 == 0) ? static_cast<double>(j / 2) * dt : static_cast<double>(j / 2) * dt + 0.5 * dt;
    PR_CHECK(grid.time() == t);
    for (std::size_t c = 0; c < signals.size(); ++c) {
      // A shaped step's decay is an exact std::exp at its anchor times a rounded power of
      // e^-omega dt/2: a few ulps of it (the bound allows 64, what a chain of 32 products would
      // need), times the step's own k-th derivative (computed alone, as direct evaluation does).
      double a[order + 1], b[order + 1], steps[order + 1] = {0.0};
      Signal(0.0, {}, {}, signals[c].steps()).derivatives(t, order, steps);
      const double tol = bound[c] + 4 * eps * std::abs(signals[c](t));
      worst = std::max(worst, std::abs(grid.value(c) - signals[c](t)) / (tol + 64 * eps * std::abs(steps[0])));
      grid.derivatives(c, order, a);
      signals[c].derivatives(t, order, b);
      for (int k = 0; k <= order; ++k)
        worst_derivative = std::max(
            worst_derivative, std::abs(a[k] - b[k]) / (std::pow(omega_max[c], k) * tol + 4 * eps * std::abs(b[k]) +
                                                       64 * eps * std::abs(steps[k])));
    }
  }
  PR_CHECK(worst <= 1.0);
  PR_CHECK(worst_derivative <= 1.0);
  PR_CHECK(bound[2] < 1e-11);  // the bound is tight enough to mean something
  // the decay is the anchor's times a power, not recomputed: within the bound but not exactly
  // std::exp's value at every point
  {
    pi_robust::SignalGrid g(signals, dt);
    bool differs = false;
    for (long j = 1; j < 64; ++j) {  // the step (t = 0.005) is on from j = 100
      g.seek(100 + j);
      double x[order + 1], y[order + 1];
      g.derivatives(3, order, x);
      signals[3].derivatives(g.time(), order, y);
      differs = differs || x[order] != y[order];
    }
    PR_CHECK(differs);
  }
  // a point's values do not depend on the reads before it: jumps forward and backward, strides,
  // and blocks (seek_block) give what reading every point in order gives, to the bit
  {
    const long points = 600;
    std::vector<std::vector<double>> in_order(static_cast<std::size_t>(points));
    pi_robust::SignalGrid walk(signals, dt);
    const auto values = [&](const pi_robust::SignalGrid& g) {
      std::vector<double> out;
      for (std::size_t c = 0; c < signals.size(); ++c) {
        double d[order + 1];
        g.derivatives(c, order, d);
        out.insert(out.end(), d, d + order + 1);
        out.push_back(g.value(c));
      }
      return out;
    };
    for (long j = 0; j < points; ++j) {
      walk.seek(j);
      in_order[static_cast<std::size_t>(j)] = values(walk);
    }
    pi_robust::SignalGrid jumps(signals, dt);
    int same = 0, reads = 0;
    for (long j : {45L, 7L, 99L, 100L, 101L, 131L, 128L, 300L, 163L, 599L, 0L, 64L, 95L, 96L, 97L}) {
      jumps.seek(j);
      same += values(jumps) == in_order[static_cast<std::size_t>(j)];
      ++reads;
    }
    for (long stride : {2L, 3L, 7L, 20L, 33L, 64L}) {
      pi_robust::SignalGrid strided(signals, dt);
      for (long j = 1; j < points; j += stride) {
        strided.seek(j);
        same += values(strided) == in_order[static_cast<std::size_t>(j)];
        ++reads;
      }
    }
    PR_CHECK(same == reads);
    // a block's decays are those seek leaves (channel 3's step begins at point 100, mid-block)
    const std::size_t q = grid.first_decay(3);
    for (long stride : {1L, 2L, 5L}) {
      pi_robust::SignalGrid block(signals, dt), one(signals, dt);
      const long n = 40;
      std::vector<double> times(static_cast<std::size_t>(n)), decays(static_cast<std::size_t>(n) * grid.decay_count());
      block.seek_block(70, n, stride, times.data(), decays.data());
      bool equal = true;
      for (long p = 0; p < n; ++p) {
        one.seek(70 + p * stride);
        equal = equal && times[static_cast<std::size_t>(p)] == one.time() &&
                (one.time() < signals[3].steps()[0].time ||
                 decays[q * static_cast<std::size_t>(n) + static_cast<std::size_t>(p)] == one.decays(3)[0]);
      }
      PR_CHECK(equal);
      PR_CHECK(block.time() == one.time() && values(block) == values(one));
    }
  }
}

/// A grid of constants and raw steps says exactly where it changes: between grid points a < b
/// iff some step time s has t_a < s <= t_b (a step is on for t >= s); any other grid, or a move
/// backwards, always may change.
void check_changes_between() {
  using pi_robust::Signal;
  using pi_robust::Step;
  const double dt = 1e-3;  // grid points every 0.5 ms: t_j = j * 0.5e-3
  const std::vector<Signal> raw{Signal(1.0, {}, {}, {Step{0.002, 1.0, 0.0, 0}}),
                                Signal(0.0, {}, {}, {Step{0.0045, -2.0, 0.0, 0}})};
  pi_robust::SignalGrid grid(raw, dt);
  auto t_of = [&](long j) { return static_cast<double>(j / 2) * dt + (j % 2 ? 0.5 * dt : 0.0); };
  for (long a = 0; a < 14; ++a)
    for (long b = a; b < 14; ++b) {
      const bool expected = (t_of(a) < 0.002 && 0.002 <= t_of(b)) || (t_of(a) < 0.0045 && 0.0045 <= t_of(b));
      PR_CHECK(grid.changes_between(a, b) == expected);
    }
  PR_CHECK(grid.changes_between(5, 3));   // backwards
  PR_CHECK(grid.changes_between(-1, 0));  // nothing read yet
  // where it says nothing changes, the values are indeed the same
  for (long j = 1; j < 14; ++j)
    if (!grid.changes_between(j - 1, j)) {
      grid.seek(j - 1);
      const double before = grid.value(0) + grid.value(1);
      grid.seek(j);
      PR_CHECK(grid.value(0) + grid.value(1) == before);
    }
  const std::vector<Signal> shaped{Signal(0.0, {}, {}, {Step{0.002, 1.0, 50.0, 2}})};
  const std::vector<Signal> sine{Signal(0.0, {pi_robust::Sine{1.0, 1.0, 0.0}})};
  PR_CHECK(pi_robust::SignalGrid(shaped, dt).changes_between(0, 1));
  PR_CHECK(pi_robust::SignalGrid(sine, dt).changes_between(0, 1));
}

}  // namespace

int main() {
  check_signal_grid();
  check_changes_between();
  return pi_robust_test::finish("test_signal_grid");
}

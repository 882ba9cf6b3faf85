#pragma once
// The magnetic levitation of pi_robust.systems.magnetic_levitation written by hand for the
// model concept (pi_robust/model.hpp), as a user would: the yardstick of bench/general.py for the
// generated model of the same system (same parameters, same closed-form reconstruction).
//
//   y' = v,  m v' = m g - k i^2 / y^2 + d,  L i' = -R i + u;  output y, r = n = 3.

#include <pi_robust/model.hpp>

#include <Eigen/Core>

#include <array>
#include <cmath>

namespace bench {

class HandMagLev {
 public:
  static constexpr int NX = 3, NU = 1, NY = 1, ND = 1, NM = 1, NE = 0, NZD = 0;
  static constexpr std::array<int, NY> relative_degree{{3}};
  static constexpr std::array<int, NY> output_coordinate{{0}};
  using State = Eigen::Matrix<double, 3, 1>;
  using Input = Eigen::Matrix<double, 1, 1>;
  using Output = Eigen::Matrix<double, 1, 1>;
  using Decoupling = Eigen::Matrix<double, 1, 1>;
  using Disturbance = Eigen::Matrix<double, 1, 1>;
  using Measurement = Eigen::Matrix<double, 1, 1>;
  using Estimates = Eigen::Matrix<double, 1, 1>;
  using ZeroState = Eigen::Matrix<double, 0, 1>;
  using Chains = Eigen::Matrix<double, 3, 1>;

  HandMagLev(double m = 0.05, double g = 9.81, double k = 4.905e-5, double R = 5.0, double L = 0.1, double gap = 0.01)
      : g_(g), km_(k / m), rl_(R / L), il_(1.0 / L), inv_m_(1.0 / m), gap_(gap), i0_(gap * std::sqrt(m * g / k)) {}

  void operating_point(State& x) const noexcept { x << gap_, 0.0, i0_; }
  void measure(const State& x, Measurement& y) const noexcept { y(0) = x(0); }
  void output(const State& x, Output& y) const noexcept { y(0) = x(0); }

  void dynamics(const State& x, const Input& u, const Disturbance& d, State& dx) const noexcept {
    const double iy = x(2) / x(0);
    dx(0) = x(1);
    dx(1) = g_ - km_ * iy * iy + inv_m_ * d(0);
    dx(2) = -rl_ * x(2) + il_ * u(0);
  }

  // y''' = 2 (k/m) i^2 v / y^3 + 2 (k/m) (R/L) i^2 / y^2 - 2 (k/m) i / (L y^2) u
  void linearization(const State& x, Output& alpha, Decoupling& gamma) const noexcept {
    const double iy = x(2) / x(0), c = 2.0 * km_ * iy / x(0);
    alpha(0) = c * iy * x(1) + 2.0 * km_ * rl_ * iy * iy;
    gamma(0, 0) = -c * il_;
  }

  // (y, y', y'') = (y, v, g - (k/m) i^2 / y^2), inverted on the branch i > 0
  bool reconstruct(const Measurement&, const Chains& chains, const ZeroState&, State& x) const noexcept {
    x(0) = chains(0);
    x(1) = chains(1);
    x(2) = x(0) * std::sqrt((g_ - chains(2)) / km_);
    return x.allFinite();
  }

  // d enters y'' only; the chain's lumped input (y''') sees d'/m, not d: nothing to recover
  void disturbance_estimate(const State&, const Estimates&, Disturbance& d) const noexcept { d.setZero(); }

 private:
  double g_, km_, rl_, il_, inv_m_, gap_, i0_;
};

}  // namespace bench

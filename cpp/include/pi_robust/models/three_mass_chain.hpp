#pragma once
// The paper's example (section 5, eq. 23-27): three masses in a chain joined by springs with a
// linear and a cubic part, forces u1 on mass 1 and u2 on mass 2, outputs y1 = x1 and y2 = x3.
//
//   m x1'' = k(-2 x1 + x2)     + kp[-x1^3 + (x2 - x1)^3]        + u1 + d1
//   m x2'' = k(x1 - 2 x2 + x3) + kp[(x3 - x2)^3 - (x2 - x1)^3]  + u2 + d2
//   m x3'' = k(x2 - x3)        + kp (x2 - x3)^3                 + d3

#include <Eigen/Core>

#include <array>
#include <stdexcept>
#include <string>

#include "../model.hpp"

namespace pi_robust {

/// A model of the mechanical class of eq. 19-22 for the controller and the simulation, written
/// by hand: fixed sizes, immutable parameters, dynamics written into output arguments. What a
/// model must provide is stated (and checked at compile time) in model.hpp; this one measures
/// the displacements (NM = NQ), gives x2' by an extra observer (NE = 1, eq. 30), has no zero
/// dynamics (r = n) and offers the joint linearization the law uses.
class ThreeMassChain {
 public:
  static constexpr int NQ = 3;
  static constexpr int NX = 2 * NQ;
  static constexpr int NU = 2;
  static constexpr int NY = 2;
  static constexpr int ND = 3;
  static constexpr int NE = 1;
  static constexpr int NM = NQ;   ///< the sensors: the displacements x1, x2, x3
  static constexpr int NZD = 0;   ///< r = n: no zero dynamics
  static constexpr std::array<int, NY> relative_degree{{2, 4}};
  static constexpr std::array<int, NY> output_coordinate{{0, 2}};
  static constexpr std::array<int, NE> extra_coordinate{{1}};

  using State = Eigen::Matrix<double, NX, 1>;
  using Position = Eigen::Matrix<double, NQ, 1>;
  using Input = Eigen::Matrix<double, NU, 1>;
  using Output = Eigen::Matrix<double, NY, 1>;
  using Decoupling = Eigen::Matrix<double, NY, NU>;
  using Disturbance = Eigen::Matrix<double, ND, 1>;
  using Estimates = Eigen::Matrix<double, NY + NE, 1>;
  using InputMatrix = Eigen::Matrix<double, NQ, NU>;
  using Measurement = Position;
  using ZeroState = Eigen::Matrix<double, 0, 1>;
  using Chains = Eigen::Matrix<double, 8, 1>;  ///< ChainEstimates<ThreeMassChain>: orders 2, 4, 2

  explicit ThreeMassChain(double m = 0.5, double k = 217.0, double kp = 63.5)
      : m_(m), k_(k), kp_(kp), inv_m_(1.0 / m), k_m_(k / m), kp_m_(kp / m) {
    if (!(m > 0.0) || !(m < 1e300)) throw std::invalid_argument("m must be finite and > 0, got " + std::to_string(m));
    if (!(k > 0.0) || !(k < 1e300))
      throw std::invalid_argument("k must be finite and > 0 (the decoupling matrix is singular for k = 0), got " +
                                  std::to_string(k));
    if (!(kp >= 0.0) || !(kp < 1e300)) throw std::invalid_argument("kp must be finite and >= 0, got " + std::to_string(kp));
  }

  double m() const noexcept { return m_; }
  double k() const noexcept { return k_; }
  double kp() const noexcept { return kp_; }

  /// The sensors: the displacements.
  void measure(const State& x, Measurement& y) const noexcept { y = x.template head<NQ>(); }

  /// The controlled outputs y1 = x1, y2 = x3.
  void output(const State& x, Output& y) const noexcept {
    y(0) = x(0);
    y(1) = x(2);
  }

  /// x^: the measured displacements and the observers' velocity estimates (eq. 28-30).
  bool reconstruct(const Measurement& y, const Chains& chains, const ZeroState&, State& x_hat) const noexcept {
    return mechanical_reconstruct<ThreeMassChain>(y, chains, x_hat);
  }

  /// Nominal accelerations f(q) (the right-hand sides with u = d = 0, divided by m).
  void nominal_drift(const State& x, Position& f) const noexcept {
    const double x1 = x(0), x2 = x(1), x3 = x(2);
    const double d21 = x2 - x1, d32 = x3 - x2;
    const double c21 = d21 * d21 * d21, c32 = d32 * d32 * d32;
    f(0) = k_m_ * (-2.0 * x1 + x2) + kp_m_ * (c21 - x1 * x1 * x1);
    f(1) = k_m_ * (x1 - 2.0 * x2 + x3) + kp_m_ * (c32 - c21);
    f(2) = -(k_m_ * d32 + kp_m_ * c32);
  }

  /// a = f(q) + g u: the nominal accelerations for the input u.
  void nominal_acceleration(const State& x, const Input& u, Position& a) const noexcept {
    nominal_drift(x, a);
    a(0) += inv_m_ * u(0);
    a(1) += inv_m_ * u(1);
  }

  /// True dynamics x' with disturbance forces d (eq. 23).
  void dynamics(const State& x, const Input& u, const Disturbance& d, State& dx) const noexcept {
    Position f;
    nominal_drift(x, f);
    dx.template head<NQ>() = x.template tail<NQ>();
    dx(3) = f(0) + inv_m_ * (u(0) + d(0));
    dx(4) = f(1) + inv_m_ * (u(1) + d(1));
    dx(5) = f(2) + inv_m_ * d(2);
  }

  /// y1'' = alpha_1 + Gamma_11 u1 and y2'''' = alpha_2 + Gamma_22 u2 (eq. 24-27, docs/paper_notes.rst).
  void linearization(const State& x, Output& alpha, Decoupling& gamma) const noexcept {
    Position f;
    nominal_drift(x, f);
    linearization_from_drift(x, f, alpha, gamma);
  }

  /// The same, and the drift f and the input matrix G (a = f + G u) the law needs for the extra
  /// velocity observer, from one evaluation of f.
  void linearization(const State& x, Output& alpha, Decoupling& gamma, Position& f, InputMatrix& g) const noexcept {
    nominal_drift(x, f);
    linearization_from_drift(x, f, alpha, gamma);
    g.setZero();
    g(0, 0) = inv_m_;
    g(1, 1) = inv_m_;
  }

  /// Disturbance forces from the observers' lumped inputs (section 4.2, Fig. 4):
  /// d1 = m eta1, d2 = m eta3 (observer c on x2), d3 = d2 - eta2 / Gamma_22.
  /// The last relation inverts eq. 25, which neglects the d3''/m term of eta2: for a sine of
  /// frequency w the estimate of d3 is biased by the factor 1 + w^2 / (m Gamma_22).
  void disturbance_estimate(const State& x, const Estimates& eta, Disturbance& d) const noexcept {
    const double d23 = x(1) - x(2);
    const double b = inv_m_ * inv_m_ * (k_ + 3.0 * kp_ * d23 * d23);
    d(0) = m_ * eta(0);
    d(1) = m_ * eta(2);
    d(2) = d(1) - eta(1) / b;
  }

 private:
  double m_, k_, kp_, inv_m_, k_m_, kp_m_;  // k_m_ = k / m, kp_m_ = kp / m

  void linearization_from_drift(const State& x, const Position& f, Output& alpha, Decoupling& gamma) const noexcept {
    const double d23 = x(1) - x(2), w23 = x(4) - x(5);
    const double c = k_m_ + 3.0 * kp_m_ * d23 * d23;  // d f3 / d x2
    alpha(0) = f(0);
    alpha(1) = 6.0 * kp_m_ * d23 * w23 * w23 + c * (f(1) - f(2));
    gamma(0, 0) = inv_m_;
    gamma(0, 1) = 0.0;
    gamma(1, 0) = 0.0;
    gamma(1, 1) = c * inv_m_;
  }
};

static_assert(ChainLayout<ThreeMassChain>::NC == ThreeMassChain::Chains::RowsAtCompileTime,
              "ThreeMassChain::Chains must be ChainEstimates<ThreeMassChain>");

}  // namespace pi_robust

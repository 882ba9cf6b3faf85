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
///
/// Written once for any scalar type S (lanes.hpp): ThreeMassChain is ThreeMassChainTpl<double>;
/// ThreeMassChainTpl<Lanes<W>> holds W parameter sets, one per lane, and steps W runs at once.
template <class S>
class ThreeMassChainTpl {
  template <class>
  friend class ThreeMassChainTpl;

 public:
  using Scalar = S;
  static constexpr const char* model_name = "ThreeMassChain";  // a design file's 'model' line (design_io.hpp)
  template <class T>
  using Rebind = ThreeMassChainTpl<T>;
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

  using State = Eigen::Matrix<S, NX, 1>;
  using Position = Eigen::Matrix<S, NQ, 1>;
  using Input = Eigen::Matrix<S, NU, 1>;
  using Output = Eigen::Matrix<S, NY, 1>;
  using Decoupling = Eigen::Matrix<S, NY, NU>;
  using Disturbance = Eigen::Matrix<S, ND, 1>;
  using Estimates = Eigen::Matrix<S, NY + NE, 1>;
  using InputMatrix = Eigen::Matrix<S, NQ, NU>;
  using Measurement = Position;
  using ZeroState = Eigen::Matrix<S, 0, 1>;
  using Chains = Eigen::Matrix<S, 8, 1>;  ///< ChainEstimates<ThreeMassChain>: orders 2, 4, 2

  explicit ThreeMassChainTpl(double m = 0.5, double k = 217.0, double kp = 63.5)
      : m_(m), k_(k), kp_(kp), inv_m_(1.0 / m), k_m_(k / m), kp_m_(kp / m) {
    if (!(m > 0.0) || !(m < 1e300)) throw std::invalid_argument("m must be finite and > 0, got " + std::to_string(m));
    if (!(k > 0.0) || !(k < 1e300))
      throw std::invalid_argument("k must be finite and > 0 (the decoupling matrix is singular for k = 0), got " +
                                  std::to_string(k));
    if (!(kp >= 0.0) || !(kp < 1e300)) throw std::invalid_argument("kp must be finite and >= 0, got " + std::to_string(kp));
  }

  const S& m() const noexcept { return m_; }
  const S& k() const noexcept { return k_; }
  const S& kp() const noexcept { return kp_; }

  /// (S = Lanes<W>) the model whose lane l holds the parameters of models[l].
  static ThreeMassChainTpl gather(const ThreeMassChainTpl<double>* const* models) noexcept {
    ThreeMassChainTpl g{Uninitialized{}};
    for (int l = 0; l < lane_width_v<S>; ++l) {
      const ThreeMassChainTpl<double>& a = *models[l];
      set_lane(g.m_, l, a.m_);
      set_lane(g.k_, l, a.k_);
      set_lane(g.kp_, l, a.kp_);
      set_lane(g.inv_m_, l, a.inv_m_);
      set_lane(g.k_m_, l, a.k_m_);
      set_lane(g.kp_m_, l, a.kp_m_);
    }
    return g;
  }
  /// (S = Lanes<W>) lane l's model.
  ThreeMassChainTpl<double> lane(int l) const noexcept {
    ThreeMassChainTpl<double> a{typename ThreeMassChainTpl<double>::Uninitialized{}};
    a.m_ = pi_robust::lane(m_, l);
    a.k_ = pi_robust::lane(k_, l);
    a.kp_ = pi_robust::lane(kp_, l);
    a.inv_m_ = pi_robust::lane(inv_m_, l);
    a.k_m_ = pi_robust::lane(k_m_, l);
    a.kp_m_ = pi_robust::lane(kp_m_, l);
    return a;
  }

  /// The sensors: the displacements.
  void measure(const State& x, Measurement& y) const noexcept { y = x.template head<NQ>(); }

  /// The controlled outputs y1 = x1, y2 = x3.
  void output(const State& x, Output& y) const noexcept {
    y(0) = x(0);
    y(1) = x(2);
  }

  /// x^: the measured displacements and the observers' velocity estimates (eq. 28-30).
  MaskOf<S> reconstruct(const Measurement& y, const Chains& chains, const ZeroState&, State& x_hat) const noexcept {
    return mechanical_reconstruct<ThreeMassChainTpl>(y, chains, x_hat);
  }

  /// Nominal accelerations f(q) (the right-hand sides with u = d = 0, divided by m).
  void nominal_drift(const State& x, Position& f) const noexcept {
    const S x1 = x(0), x2 = x(1), x3 = x(2);
    const S d21 = x2 - x1, d32 = x3 - x2;
    const S c21 = d21 * d21 * d21, c32 = d32 * d32 * d32;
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
    const S d23 = x(1) - x(2);
    const S b = inv_m_ * inv_m_ * (k_ + 3.0 * kp_ * d23 * d23);
    d(0) = m_ * eta(0);
    d(1) = m_ * eta(2);
    d(2) = d(1) - eta(1) / b;
  }

 private:
  S m_, k_, kp_, inv_m_, k_m_, kp_m_;  // k_m_ = k / m, kp_m_ = kp / m

  struct Uninitialized {};
  explicit ThreeMassChainTpl(Uninitialized) noexcept {}

  void linearization_from_drift(const State& x, const Position& f, Output& alpha, Decoupling& gamma) const noexcept {
    const S d23 = x(1) - x(2), w23 = x(4) - x(5);
    const S c = k_m_ + 3.0 * kp_m_ * d23 * d23;  // d f3 / d x2
    alpha(0) = f(0);
    alpha(1) = 6.0 * kp_m_ * d23 * w23 * w23 + c * (f(1) - f(2));
    gamma(0, 0) = inv_m_;
    gamma(0, 1) = 0.0;
    gamma(1, 0) = 0.0;
    gamma(1, 1) = c * inv_m_;
  }
};

/// The paper's model with double scalars: what the controller, `simulate` and Python use.
using ThreeMassChain = ThreeMassChainTpl<double>;

static_assert(ChainLayout<ThreeMassChain>::NC == ThreeMassChain::Chains::RowsAtCompileTime,
              "ThreeMassChain::Chains must be ChainEstimates<ThreeMassChain>");

}  // namespace pi_robust

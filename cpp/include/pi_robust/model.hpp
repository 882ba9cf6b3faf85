#pragma once
// What a model is: the one place that states what the controller, the simulation and the batch
// need of a model type, checked at compile time with a message that names what is missing.
//
// A model M of the class of eq. 1, x' = f(x) + g(x) u + E d, y = h(x), square (NU == NY), with
// well-defined relative degrees r_i >= 1, provides:
//
//   sizes     NX, NU, NY (= NU), ND             states, inputs, controlled outputs, disturbances
//             NM                                measured signals (the sensor vector the controller reads)
//             NE                                extra chain observers (the velocities of eq. 30; 0 outside
//                                               the mechanical class)
//             NZD                               zero-dynamics coordinates the controller integrates (r < n,
//                                               not measured; 0 otherwise)
//   layout    relative_degree[NY]               r_i
//             output_coordinate[NY]             the entry of the sensor vector that measures y_i
//             extra_coordinate[NE]              (NE > 0) the entry each extra observer watches, and the
//                                               row of the accelerations that drives it
//   types     State, Input, Output, Decoupling (NY x NU), Disturbance, Measurement (NM),
//             Estimates (NY + NE), ZeroState (NZD)
//   sensors   measure(x, y)                     y = the sensor vector of state x (noise-free)
//             output(x, yc)                     yc = h(x), the controlled outputs
//   plant     dynamics(x, u, d, dx)             the true system, disturbances included
//   law       linearization(x, alpha, gamma)    alpha = [L_f^{r_i} h_i], Gamma (eq. 3, 4)
//   state     reconstruct(y, chains, zeta, x)   x^ = Phi^-1(chains, measured states, zeta) (see
//                                               ChainLayout for `chains`); x holds the previous x^ on
//                                               entry (a warm start); returns false when it cannot
//                                               (a Newton solve that did not converge, a singular
//                                               Jacobian): the controller then holds its input
//             (NZD > 0) zero_dynamics_rate(x, u, dzeta), nominal_zero_state(zeta)
//   estimate  disturbance_estimate(x, eta, d)   eta (one per observer) -> d in original coordinates
//   extras    (NE > 0) nominal_acceleration(x, u, a), or the joint
//             linearization(x, alpha, gamma, a, G) (a + G u: the accelerations; used if present)
//   optional  operating_point(x)                the state the reconstruction is warm-started from
//             NSF, singular_factors(x, s)       s = the NSF factors of det Gamma(x) that can vanish
//                                               (Eigen::Matrix<Scalar, NSF, 1>): the law flags a sign
//                                               change of any of them between evaluations
//                                               (kSingularDecoupling), as discrete evaluations can step
//                                               over a singular surface (the quadrotor's T = 0, where
//                                               det Gamma ~ T^2 keeps its sign); NSF = 0 if absent
//             model_name                        static constexpr const char*: the name design files
//                                               record (design_io.hpp refuses a file for another)
//
// Models are immutable after construction (parameters, constants); everything per run lives in
// the controller and the loop.
//
// Scalar type. A model may be a class template on its scalar type (ThreeMassChainTpl<S>, the
// generated models): `Scalar` names it (double if absent; every type above is then a matrix of
// Scalar, and `reconstruct` returns MaskOf<Scalar>, bool for double), and
//   template <class S> using Rebind = ...<S>;   the same model for another scalar, and
//   static Model gather(const Rebind<double>* const* models)   (for Scalar = Lanes<W>) the model
//                                                whose lane l holds models[l]'s parameters,
//   Rebind<double> lane(int l) const             (for Scalar = Lanes<W>) lane l's model,
// make it lane-capable: the batch steps W runs of it together (lanes.hpp, batch.hpp).

#include <Eigen/Core>

#include <array>
#include <type_traits>
#include <utility>

#include "chain.hpp"
#include "lanes.hpp"

namespace pi_robust {

namespace detail {
template <class M, class = void>
struct scalar_of {
  using type = double;
};
template <class M>
struct scalar_of<M, std::void_t<typename M::Scalar>> {
  using type = typename M::Scalar;
};
}  // namespace detail

/// The scalar type of a model: M::Scalar, or double for a model that does not name one.
template <class M>
using ScalarOf = typename detail::scalar_of<M>::type;

namespace detail {
template <class Model>
constexpr std::array<int, static_cast<std::size_t>(Model::NY + Model::NE)> chain_orders() {
  std::array<int, static_cast<std::size_t>(Model::NY + Model::NE)> o{};
  for (int i = 0; i < Model::NY; ++i) at(o, i) = at(Model::relative_degree, i);
  for (int j = 0; j < Model::NE; ++j) at(o, Model::NY + j) = 2;  // q_j'' = a_j + eta_j
  return o;
}
template <class Model>
constexpr std::array<int, static_cast<std::size_t>(Model::NY + Model::NE)> chain_offsets() {
  std::array<int, static_cast<std::size_t>(Model::NY + Model::NE)> o{};
  const auto orders = chain_orders<Model>();
  int s = 0;
  for (int k = 0; k < Model::NY + Model::NE; ++k) {
    at(o, k) = s;
    s += at(orders, k);
  }
  return o;
}
template <class Model>
constexpr int chain_size() {
  const auto orders = chain_orders<Model>();
  int s = 0;
  for (int k = 0; k < Model::NY + Model::NE; ++k) s += at(orders, k);
  return s;
}
}  // namespace detail

/// Where each chain estimate sits in the `chains` vector a model's `reconstruct` receives: for
/// observer k (output chains in output order, then the extra observers, each of order 2) the
/// entries offset[k] .. offset[k] + order[k] - 1 hold [y_k measured, y_k^', ..., y_k^(order - 1)]
/// estimated (the observers' estimates of the derivatives). Independent of the observer kind.
template <class Model>
struct ChainLayout {
  static constexpr int NO = Model::NY + Model::NE;
  static constexpr std::array<int, static_cast<std::size_t>(NO)> order = detail::chain_orders<Model>();
  static constexpr std::array<int, static_cast<std::size_t>(NO)> offset = detail::chain_offsets<Model>();
  static constexpr int NC = detail::chain_size<Model>();
  /// Index in `chains` of derivative j of observer k.
  static constexpr int index(int k, int j) { return detail::at(offset, k) + j; }
};

/// The chain estimates a model's `reconstruct` receives.
template <class Model>
using ChainEstimates = Eigen::Matrix<ScalarOf<Model>, ChainLayout<Model>::NC, 1>;

/// The sensor-vector index observer k watches: output chains (output_coordinate), then the
/// extra observers (extra_coordinate, also their row of the accelerations).
template <class Model>
constexpr int observer_coordinate(int k) {
  if constexpr (Model::NE > 0) {
    if (k >= Model::NY) return detail::at(Model::extra_coordinate, k - Model::NY);
  }
  return detail::at(Model::output_coordinate, k);
}

/// The reconstruction of the mechanical class (eq. 19-22): the measured displacements and, for
/// every observer, its first derivative estimate as the velocity of its coordinate. Used by the
/// built-in ThreeMassChain and the generated mechanical models.
template <class Model>
inline MaskOf<ScalarOf<Model>> mechanical_reconstruct(const typename Model::Measurement& y,
                                                      const ChainEstimates<Model>& chains,
                                                      typename Model::State& x_hat) noexcept {
  constexpr int NQ = Model::NQ;
  x_hat.template head<NQ>() = y;
  static_for<Model::NY + Model::NE>([&](auto index) {
    constexpr int k = decltype(index)::value;
    x_hat(NQ + observer_coordinate<Model>(k)) = chains(ChainLayout<Model>::index(k, 1));
  });
  return MaskOf<ScalarOf<Model>>(true);
}

namespace detail {
/// What a lane model of the generated kind keeps of its lanes: their own double models (for the
/// steps that run lane by lane); nothing for the double model itself.
struct NoLaneModels {};
template <class M, class S>
struct LaneModels {
  using type = NoLaneModels;
};
template <class M, int W>
struct LaneModels<M, Lanes<W>> {
  struct type {
    std::array<M, static_cast<std::size_t>(W)> models;
  };
};
}  // namespace detail

/// A lane model's reconstruction lane by lane, each through its lane's own double model
/// (`lane(l)`): for reconstructions that cannot be masked (a Newton solve that stops when it
/// converges).
template <class LM>
MaskOf<ScalarOf<LM>> reconstruct_lanewise(const LM& m, const typename LM::Measurement& y,
                                          const ChainEstimates<LM>& chains, const typename LM::ZeroState& zeta,
                                          typename LM::State& x_hat) noexcept {
  MaskOf<ScalarOf<LM>> ok;
  for (int l = 0; l < lane_width_v<ScalarOf<LM>>; ++l) {
    auto xl = lane_of(x_hat, l);
    set_lane(ok, l, static_cast<bool>(m.lane(l).reconstruct(lane_of(y, l), lane_of(chains, l), lane_of(zeta, l), xl)));
    set_lane_of(x_hat, l, xl);
  }
  return ok;
}

/// A lane model's disturbance estimate lane by lane (a least-squares solve per lane).
template <class LM>
void disturbance_estimate_lanewise(const LM& m, const typename LM::State& x, const typename LM::Estimates& eta,
                                   typename LM::Disturbance& d) noexcept {
  for (int l = 0; l < lane_width_v<ScalarOf<LM>>; ++l) {
    Eigen::Matrix<double, LM::ND, 1> dl;
    m.lane(l).disturbance_estimate(lane_of(x, l), lane_of(eta, l), dl);
    set_lane_of(d, l, dl);
  }
}

namespace detail {

#define PI_ROBUST_MODEL_TRAIT(trait, expr)                                                 \
  template <class M, class = void>                                                         \
  struct trait : std::false_type {};                                                       \
  template <class M>                                                                       \
  struct trait<M, std::void_t<decltype(expr)>> : std::true_type {};

PI_ROBUST_MODEL_TRAIT(has_sizes, (M::NX + M::NU + M::NY + M::ND + M::NM + M::NE + M::NZD))
PI_ROBUST_MODEL_TRAIT(has_layout, (M::relative_degree, M::output_coordinate))
PI_ROBUST_MODEL_TRAIT(has_types,
                      (std::declval<typename M::State>(), std::declval<typename M::Input>(),
                       std::declval<typename M::Output>(), std::declval<typename M::Decoupling>(),
                       std::declval<typename M::Disturbance>(), std::declval<typename M::Measurement>(),
                       std::declval<typename M::Estimates>(), std::declval<typename M::ZeroState>()))
PI_ROBUST_MODEL_TRAIT(has_measure, std::declval<const M&>().measure(std::declval<const typename M::State&>(),
                                                                     std::declval<typename M::Measurement&>()))
PI_ROBUST_MODEL_TRAIT(has_output, std::declval<const M&>().output(std::declval<const typename M::State&>(),
                                                                   std::declval<typename M::Output&>()))
PI_ROBUST_MODEL_TRAIT(has_dynamics,
                      std::declval<const M&>().dynamics(std::declval<const typename M::State&>(),
                                                        std::declval<const typename M::Input&>(),
                                                        std::declval<const typename M::Disturbance&>(),
                                                        std::declval<typename M::State&>()))
PI_ROBUST_MODEL_TRAIT(has_linearization,
                      std::declval<const M&>().linearization(std::declval<const typename M::State&>(),
                                                             std::declval<typename M::Output&>(),
                                                             std::declval<typename M::Decoupling&>()))
PI_ROBUST_MODEL_TRAIT(has_reconstruct,
                      MaskOf<ScalarOf<M>>(std::declval<const M&>().reconstruct(
                          std::declval<const typename M::Measurement&>(), std::declval<const ChainEstimates<M>&>(),
                          std::declval<const typename M::ZeroState&>(), std::declval<typename M::State&>())))
PI_ROBUST_MODEL_TRAIT(has_disturbance_estimate,
                      std::declval<const M&>().disturbance_estimate(std::declval<const typename M::State&>(),
                                                                    std::declval<const typename M::Estimates&>(),
                                                                    std::declval<typename M::Disturbance&>()))
PI_ROBUST_MODEL_TRAIT(has_zero_dynamics,
                      (std::declval<const M&>().zero_dynamics_rate(std::declval<const typename M::State&>(),
                                                                   std::declval<const typename M::Input&>(),
                                                                   std::declval<typename M::ZeroState&>()),
                       std::declval<const M&>().nominal_zero_state(std::declval<typename M::ZeroState&>())))
PI_ROBUST_MODEL_TRAIT(has_nominal_acceleration,
                      (M::extra_coordinate, std::declval<const M&>().nominal_acceleration(
                                                std::declval<const typename M::State&>(),
                                                std::declval<const typename M::Input&>(),
                                                std::declval<Eigen::Matrix<ScalarOf<M>, M::NQ, 1>&>())))
PI_ROBUST_MODEL_TRAIT(has_operating_point,
                      std::declval<const M&>().operating_point(std::declval<typename M::State&>()))
PI_ROBUST_MODEL_TRAIT(has_singular_count, M::NSF)
PI_ROBUST_MODEL_TRAIT(has_singular_factors,
                      std::declval<const M&>().singular_factors(
                          std::declval<const typename M::State&>(),
                          std::declval<Eigen::Matrix<ScalarOf<M>, M::NSF, 1>&>()))

/// Whether the model offers the optional joint evaluation `linearization(x, alpha, gamma, a, G)`:
/// alpha and Gamma together with the drift a(x) and input matrix G(x) of the accelerations,
/// sharing their common subexpressions.
PI_ROBUST_MODEL_TRAIT(has_joint_linearization,
                      std::declval<const M&>().linearization(
                          std::declval<const typename M::State&>(), std::declval<typename M::Output&>(),
                          std::declval<typename M::Decoupling&>(), std::declval<Eigen::Matrix<ScalarOf<M>, M::NQ, 1>&>(),
                          std::declval<Eigen::Matrix<ScalarOf<M>, M::NQ, M::NU>&>()))

/// A lane-capable model (see "Scalar type" above): Rebind, gather and lane. (Never without the
/// compiler's vector extensions, lanes.hpp.)
template <class M, class = void>
struct has_lanes : std::false_type {};
#if defined(PI_ROBUST_HAS_LANES)
template <class M>
struct has_lanes<M, std::void_t<decltype(M::template Rebind<Lanes<2>>::gather(
                                    std::declval<const typename M::template Rebind<double>* const*>())),
                                decltype(std::declval<const typename M::template Rebind<Lanes<2>>&>().lane(0))>>
    : std::is_same<typename M::template Rebind<double>, M> {};
#endif

#undef PI_ROBUST_MODEL_TRAIT

/// How many factors of det Gamma the law watches: M::NSF, or 0 for a model that does not name it.
template <class M>
constexpr int singular_factor_count() {
  if constexpr (has_singular_count<M>::value) {
    return M::NSF;
  } else {
    return 0;
  }
}

template <class M>
constexpr bool degrees_valid() {
  for (int i = 0; i < M::NY; ++i)
    if (at(M::relative_degree, i) < 1) return false;
  return true;
}
template <class M>
constexpr bool coordinates_valid() {
  for (int i = 0; i < M::NY; ++i)
    if (at(M::output_coordinate, i) < 0 || at(M::output_coordinate, i) >= M::NM) return false;
  return true;
}

}  // namespace detail

/// Compile-time check of the model concept: each missing piece fails with its own message.
/// `static_assert(check_model<M>())` is what the controller does first.
template <class M>
constexpr bool check_model() {
  static_assert(detail::has_sizes<M>::value,
                "pi_robust model: missing a size constant (needs static constexpr int NX, NU, NY, ND, NM, NE, NZD)");
  if constexpr (detail::has_sizes<M>::value) {
    static_assert(M::NU == M::NY, "pi_robust model: the method needs as many inputs as controlled outputs (NU == NY)");
    static_assert(M::NY >= 1 && M::NX >= 1, "pi_robust model: at least one state and one output");
    static_assert(M::NE >= 0 && M::NZD >= 0 && M::NM >= M::NY, "pi_robust model: NE, NZD >= 0 and NM >= NY");
    static_assert(detail::has_layout<M>::value,
                  "pi_robust model: missing relative_degree[NY] or output_coordinate[NY] (static constexpr arrays)");
    static_assert(detail::has_types<M>::value,
                  "pi_robust model: missing a type (State, Input, Output, Decoupling, Disturbance, Measurement, "
                  "Estimates, ZeroState)");
    if constexpr (detail::has_layout<M>::value && detail::has_types<M>::value) {
      static_assert(detail::degrees_valid<M>(), "pi_robust model: every relative degree must be >= 1");
      static_assert(detail::coordinates_valid<M>(), "pi_robust model: output_coordinate must index the sensor vector");
      static_assert(detail::has_measure<M>::value, "pi_robust model: missing measure(const State&, Measurement&) const");
      static_assert(detail::has_output<M>::value, "pi_robust model: missing output(const State&, Output&) const");
      static_assert(detail::has_dynamics<M>::value,
                    "pi_robust model: missing dynamics(const State&, const Input&, const Disturbance&, State&) const");
      static_assert(detail::has_linearization<M>::value,
                    "pi_robust model: missing linearization(const State&, Output& alpha, Decoupling& gamma) const");
      static_assert(detail::has_reconstruct<M>::value,
                    "pi_robust model: missing bool reconstruct(const Measurement&, const ChainEstimates<M>&, const "
                    "ZeroState&, State&) const");
      static_assert(detail::has_disturbance_estimate<M>::value,
                    "pi_robust model: missing disturbance_estimate(const State&, const Estimates&, Disturbance&) const");
      static_assert(M::NZD == 0 || detail::has_zero_dynamics<M>::value,
                    "pi_robust model: NZD > 0 needs zero_dynamics_rate(const State&, const Input&, ZeroState&) const "
                    "and nominal_zero_state(ZeroState&) const");
      static_assert(M::NE == 0 || detail::has_nominal_acceleration<M>::value ||
                        detail::has_joint_linearization<M>::value,
                    "pi_robust model: NE > 0 needs extra_coordinate[NE] and nominal_acceleration(const State&, const "
                    "Input&, Matrix<NQ,1>&) const (or the joint linearization)");
      static_assert(detail::singular_factor_count<M>() >= 0, "pi_robust model: NSF must be >= 0");
      if constexpr (detail::singular_factor_count<M>() > 0) {
        static_assert(detail::has_singular_factors<M>::value,
                      "pi_robust model: NSF > 0 needs singular_factors(const State&, Matrix<Scalar, NSF, 1>&) const");
      }
    }
  }
  return true;
}

}  // namespace pi_robust

#pragma once
// The paper's loop as the C++ tests build it (section 5): the disturbances d = (5, 10 sin 5t,
// 20 sin 10t) and the controller with Butterworth observers of radius 500 rad/s, the feedback
// gains of eq. 31-32 and references (0.25, 0.3); with ts > 0 also the exact ZOH discretization
// (test_support.hpp's reference matrix exponential, not the code under test).

#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/models/three_mass_chain.hpp>
#include <pi_robust/pi_observer.hpp>
#include <pi_robust/signals.hpp>

#include <sstream>
#include <string>
#include <vector>

#include "test_support.hpp"

namespace pi_robust_test {

using pi_robust::ThreeMassChain;

inline std::vector<pi_robust::Signal> paper_disturbance() {
  return {pi_robust::Signal(5.0), pi_robust::Signal(0.0, {pi_robust::Sine{10.0, 5.0, 0.0}}),
          pi_robust::Signal(0.0, {pi_robust::Sine{20.0, 10.0, 0.0}})};
}

template <bool Integral = true>
inline pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::ObserverKindFor<Integral>> paper_controller(double ts) {
  using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::ObserverKindFor<Integral>>;
  typename Ctrl::FeedbackGains K;
  K << 100, 20, 6250000, 500000, 15000, 200;
  typename Ctrl::ObserverState L;
  const int na = Ctrl::layout.dim[0], nb = Ctrl::layout.dim[1];
  L << butterworth_gains(na, 500), butterworth_gains(nb, 500), butterworth_gains(na, 500);
  Ctrl ctrl(ThreeMassChain(), L, K, typename Ctrl::Output(0.25, 0.3));
  if (ts > 0) {
    typename Ctrl::ObserverMatrix phi = Ctrl::ObserverMatrix::Zero();
    typename Ctrl::ObserverState gv, gy;
    for (std::size_t k = 0; k < Ctrl::layout.dim.size(); ++k) {
      const int off = Ctrl::layout.offset[k], n = Ctrl::layout.dim[k];
      const Discretization d = discretize_chain(Ctrl::layout.order[k], Integral, L.segment(off, n), ts);
      phi.block(off, off, n, n) = d.phi;
      gv.segment(off, n) = d.gv;
      gy.segment(off, n) = d.gy;
    }
    ctrl.set_discretization(phi, gv, gy, ts);
  }
  return ctrl;
}

/// The paper's PI design sampled at 1e-4 s as a design file of format `version` (design_io.hpp):
/// the header, gains, references and the discretization, every value printed exactly.
inline std::string paper_design_file(int version) {
  using Ctrl = pi_robust::IoLinearizingController<ThreeMassChain, pi_robust::PiObservers>;
  const Ctrl base = paper_controller(1e-4);
  std::ostringstream os;
  os.precision(17);
  os << "pi_robust-design " << version << "\nmodel ThreeMassChain\nobserver pi\nobserver_form zoh\nsample_time 0.0001\n";
  auto line = [&](const char* key, const Eigen::VectorXd& v) {
    os << key << ' ' << v.size();
    for (Eigen::Index i = 0; i < v.size(); ++i) os << ' ' << v(i);
    os << '\n';
  };
  line("observer_gains", base.observer_gains());
  line("feedback_gains", base.feedback_gains());
  line("reference", base.reference());
  Eigen::VectorXd phi(Ctrl::NB * Ctrl::NB);
  for (int i = 0; i < Ctrl::NB; ++i)
    for (int j = 0; j < Ctrl::NB; ++j) phi(i * Ctrl::NB + j) = base.discretization_matrix()(i, j);
  line("phi", phi);
  line("gv", base.discretization_gv());
  line("gy", base.discretization_gy());
  return os.str();
}

}  // namespace pi_robust_test

#pragma once
// A dynamic extension's integrators on the controller's side (a quadrotor's thrust T and its
// rate T', a unicycle's speed): the states xi of the integrators a dynamic extension put in front
// of plant inputs (pi_robust.ControlAffineSystem.dynamic_extension) are the controller's own,
// known exactly. Per sample, with the extended input v held over it:
//
//   y_ext = the plant's measurements with xi inserted where the extended model measures them
//   v_k   = the extended design's step(y_ext)
//   u_k   = C xi_k + D v_k          (what the plant holds over the sample)
//   xi_k+1 = A xi_k + B v_k          (exact for v held)
//
// A, B, C, D come from pi_robust.design.input_integrators (scipy's expm; a design file carries
// them): for a delayed input u_k is its integrator's mean over the sample, an undelayed input is
// v_k itself. InputIntegrators is that arithmetic, sized at run time within fixed capacities (no
// heap: it runs inside a real-time step); SampledStep puts it around an IoLinearizingController,
// from the plant's measurements to the plant's inputs. Construction checks and throws
// std::invalid_argument naming what is wrong; the per-sample calls do not allocate or throw.

#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace pi_robust {

/// The integrators' arithmetic (see the header comment).
class InputIntegrators {
 public:
  /// Capacities: integrator states, plant inputs.
  static constexpr int kMaxStates = 16, kMaxInputs = 16;
  using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxInputs, kMaxInputs>;
  using Vector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxInputs, 1>;
  static_assert(kMaxStates == kMaxInputs, "Matrix and Vector serve both sizes");

  /// No integrators, `inputs` plant inputs: u_k = v_k and the measurements pass unchanged.
  explicit InputIntegrators(int inputs = 0) {
    if (inputs < 0 || inputs > kMaxInputs)
      throw std::invalid_argument("InputIntegrators: inputs must be in [0, " + std::to_string(kMaxInputs) + "], got " +
                                  std::to_string(inputs));
    nu_ = inputs;
    a_.resize(0, 0);
    b_.resize(0, inputs);
    c_.resize(inputs, 0);
    d_ = Matrix::Identity(inputs, inputs);
    initial_.resize(0);
    xi_.resize(0);
  }

  /// `positions`[i]: where xi_i is in the extended model's measurement vector (distinct, >= 0);
  /// `initial`: xi at reset (the operating point's values, e.g. the hover thrust). A is n x n,
  /// B n x m, C m x n, D m x m for n integrators and m plant inputs; all finite.
  template <class Positions>
  InputIntegrators(const Eigen::Ref<const Eigen::MatrixXd>& a, const Eigen::Ref<const Eigen::MatrixXd>& b,
                   const Eigen::Ref<const Eigen::MatrixXd>& c, const Eigen::Ref<const Eigen::MatrixXd>& d,
                   const Positions& positions, const Eigen::Ref<const Eigen::VectorXd>& initial) {
    const Eigen::Index n = a.rows(), m = d.rows();
    if (n > kMaxStates || m > kMaxInputs)
      throw std::invalid_argument("InputIntegrators: at most " + std::to_string(kMaxStates) + " integrators and " +
                                  std::to_string(kMaxInputs) + " inputs, got " + std::to_string(n) + " and " +
                                  std::to_string(m));
    const auto shape = [](const char* name, const Eigen::Ref<const Eigen::MatrixXd>& x, Eigen::Index r,
                          Eigen::Index cols) {
      if (x.rows() != r || x.cols() != cols)
        throw std::invalid_argument(std::string("InputIntegrators: ") + name + " must be " + std::to_string(r) + " x " +
                                    std::to_string(cols) + ", got " + std::to_string(x.rows()) + " x " +
                                    std::to_string(x.cols()));
      if (!x.allFinite()) throw std::invalid_argument(std::string("InputIntegrators: ") + name + " must be finite");
    };
    shape("A", a, n, n);
    shape("B", b, n, m);
    shape("C", c, m, n);
    shape("D", d, m, m);
    shape("initial", initial, n, 1);
    if (static_cast<Eigen::Index>(positions.size()) != n)
      throw std::invalid_argument("InputIntegrators: positions must have one entry per integrator (" +
                                  std::to_string(n) + "), got " + std::to_string(positions.size()));
    for (Eigen::Index i = 0; i < n; ++i) {
      const long p = static_cast<long>(positions[static_cast<std::size_t>(i)]);
      if (p < 0) throw std::invalid_argument("InputIntegrators: positions must be >= 0, got " + std::to_string(p));
      for (Eigen::Index j = 0; j < i; ++j)
        if (static_cast<long>(positions[static_cast<std::size_t>(j)]) == p)
          throw std::invalid_argument("InputIntegrators: position " + std::to_string(p) + " is given twice");
      positions_[static_cast<std::size_t>(i)] = static_cast<int>(p);
    }
    nu_ = static_cast<int>(m);
    a_ = a;
    b_ = b;
    c_ = c;
    d_ = d;
    initial_ = initial;
    xi_ = initial;
  }

  int states() const noexcept { return static_cast<int>(xi_.size()); }
  int inputs() const noexcept { return nu_; }
  /// Where xi_i is in the extended measurement vector.
  int position(int i) const noexcept { return positions_[static_cast<std::size_t>(i)]; }
  const Vector& state() const noexcept { return xi_; }
  const Vector& initial() const noexcept { return initial_; }
  const Matrix& a() const noexcept { return a_; }
  const Matrix& b() const noexcept { return b_; }
  const Matrix& c() const noexcept { return c_; }
  const Matrix& d() const noexcept { return d_; }

  /// The integrators back at `initial`.
  void reset() noexcept { xi_ = initial_; }
  /// The integrators at `xi` (states() entries; std::invalid_argument otherwise, or non-finite).
  void reset(const Eigen::Ref<const Eigen::VectorXd>& xi) {
    if (xi.size() != xi_.size() || !xi.allFinite())
      throw std::invalid_argument("InputIntegrators: the integrators' state must have " + std::to_string(xi_.size()) +
                                  " finite entries, got " + std::to_string(xi.size()));
    xi_ = xi;
  }

  /// The extended measurement: `plant` (y_ext.size() - states() entries) in order, xi at the
  /// positions. Sizes are the caller's (SampledStep checks them once).
  template <class Plant, class Extended>
  void extend(const Plant& plant, Extended& y_ext) const noexcept {
    const int n = states();
    Eigen::Index k = 0;
    for (Eigen::Index row = 0; row < y_ext.size(); ++row) {
      int hit = -1;
      for (int i = 0; i < n; ++i)
        if (positions_[static_cast<std::size_t>(i)] == row) hit = i;
      y_ext(row) = hit >= 0 ? xi_(hit) : plant(k++);
    }
  }

  /// u = C xi + D v, then xi <- A xi + B v (one sample, v held).
  template <class V, class U>
  void advance(const V& v, U& u) noexcept {
    u.noalias() = d_ * v;
    if (states() == 0) return;
    u.noalias() += c_ * xi_;
    Vector next(xi_.size());
    next.noalias() = a_ * xi_;
    next.noalias() += b_ * v;
    xi_ = next;
  }

 private:
  Matrix a_, b_, c_, d_;
  Vector initial_, xi_;
  std::array<int, kMaxStates> positions_{};
  int nu_ = 0;
};

/// The sampled controller from the plant's measurements to the plant's inputs: the extended
/// design's `Controller` (an IoLinearizingController of the extended model) with the extension's
/// integrators around it (see the header comment). Without integrators it is the controller's
/// step itself.
template <class Controller>
class SampledStep {
 public:
  using Input = typename Controller::Input;
  using Measurement = typename Controller::Measurement;
  /// The plant's measurements: the extended model's without the integrators.
  using PlantMeasurement = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, Controller::NM, 1>;
  static_assert(Controller::NU <= InputIntegrators::kMaxInputs, "more plant inputs than InputIntegrators holds");

  /// Throws std::invalid_argument if the integrators do not fit the controller (their inputs
  /// are not the model's, a position is outside its measurement vector).
  SampledStep(Controller controller, InputIntegrators integrators)
      : controller_(std::move(controller)), integrators_(std::move(integrators)) {
    const int nm = Controller::NM, nu = Controller::NU;
    if (integrators_.inputs() != nu)
      throw std::invalid_argument("SampledStep: the integrators act on " + std::to_string(integrators_.inputs()) +
                                  " plant inputs, the model has " + std::to_string(nu));
    if (integrators_.states() >= nm)
      throw std::invalid_argument("SampledStep: " + std::to_string(integrators_.states()) +
                                  " integrators leave no plant measurement of the model's " + std::to_string(nm));
    for (int i = 0; i < integrators_.states(); ++i)
      if (integrators_.position(i) >= nm)
        throw std::invalid_argument("SampledStep: integrator " + std::to_string(i) + " at measurement position " +
                                    std::to_string(integrators_.position(i)) + ", the model measures " +
                                    std::to_string(nm) + " signals");
  }

  /// The number of plant measurements step() takes.
  int plant_measurements() const noexcept {
    return Controller::NM - integrators_.states();
  }

  /// Observers at rest at the plant's measurements `y0`, the integrators at their initial values
  /// (or at `xi`). std::invalid_argument for a wrong size.
  template <class Y>
  void reset(const Eigen::MatrixBase<Y>& y0) {
    integrators_.reset();
    controller_.reset(extended(y0, "reset"));
  }
  template <class Y>
  void reset(const Eigen::MatrixBase<Y>& y0, const Eigen::Ref<const Eigen::VectorXd>& xi) {
    integrators_.reset(xi);
    controller_.reset(extended(y0, "reset"));
  }

  /// u_k from the plant's measurements y_k (plant_measurements() entries; a non-finite entry is
  /// a missing sample, as in the controller's step). The size is checked (std::invalid_argument):
  /// a wrong one is a programming error, not a run-time condition.
  template <class Y>
  const Input& step(const Eigen::MatrixBase<Y>& y) {
    const Input& v = controller_.step(extended(y, "step"));
    integrators_.advance(v, u_);
    return u_;
  }

  Controller& controller() noexcept { return controller_; }
  const Controller& controller() const noexcept { return controller_; }
  InputIntegrators& integrators() noexcept { return integrators_; }
  const InputIntegrators& integrators() const noexcept { return integrators_; }

 private:
  template <class Y>
  const Measurement& extended(const Eigen::MatrixBase<Y>& y, const char* where) {
    if (y.size() != plant_measurements())
      throw std::invalid_argument(std::string("SampledStep::") + where + ": the plant's measurements must have " +
                                  std::to_string(plant_measurements()) + " entries, got " + std::to_string(y.size()));
    integrators_.extend(y.derived(), y_ext_);
    return y_ext_;
  }

  Controller controller_;
  InputIntegrators integrators_;
  Measurement y_ext_ = Measurement::Zero();
  Input u_ = Input::Zero();
};

}  // namespace pi_robust

#pragma once
// A model type and its two controllers behind one run-time interface (no pybind11 here), so that
// the Python glue is compiled once, in _core, for every model: the built-in ThreeMassChain and
// each generated model. A generated model's libraries (pi_robust.codegen) are plain C++ -- the
// model, IoLinearizingController of one observer kind, its closed loops and the open loop,
// instantiated from the same templates as everywhere else; one library per observer kind, the
// PI-observers' built first and the Luenberger one when first needed -- each exporting one C
// function, `pi_robust_model_library`, that _core's bindings call through (erased_binding.cpp).
// The PI-observers' is staged: its first library holds what a simulate needs (the model, the
// controller, both closed loops), and gets the rest (Deferred: step(), the fault monitor, the open
// loop, design files) from a second one, `pi_robust_deferred_library`, the first time it needs it.
//
// Why: a generated model's build was nearly all pybind11's bindings (measured on a 3-state
// model: the model with its Python methods alone 15-18 s of a 38 s translation unit); here a
// build instantiates only the controller and the loops.
//
// The interface passes Eigen's dynamic vectors and matrices, std::vector, std::string and the
// loop's own option, signal and log types by reference between the library and _core. Both are
// built by the same compiler family from the same headers with the same Eigen (alignment and
// layout: the default SSE2 baseline, no -march), and kAbiVersion is bumped whenever a type that
// crosses changes; the library says its version and _core refuses another.
//
// Every method checks its arguments' sizes and throws std::invalid_argument naming the argument
// (pybind11 turns it into ValueError).

#include <pi_robust/design_io.hpp>
#include <pi_robust/io_linearizing_controller.hpp>
#include <pi_robust/simulation.hpp>

#include <atomic>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <tuple>
#include <type_traits>
#include <typeinfo>
#include <utility>
#include <vector>

namespace pi_robust::erased {

/// The version of this interface: a library built against another is refused by _core.
inline constexpr int kAbiVersion = 6;

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;

/// The sizes and layout of a model type (model.hpp).
struct ModelShape {
  int nx = 0, nu = 0, ny = 0, nd = 0, nm = 0, ne = 0, nzd = 0, nc = 0;
  int nq = -1;  ///< positions of the mechanical class; -1 for a model without them
  std::vector<int> relative_degree, output_coordinate, extra_coordinate;
  bool lane_capable = false;
};

/// The sizes and layout of a controller type.
struct ControllerShape {
  std::string kind;
  bool integral = false;
  int nz = 0, nb = 0, nzd = 0, nk = 0, nres = 0;
  std::vector<int> observer_orders, observer_offsets, observer_dims, observer_coordinates, reference_offsets;
};

/// One evaluation of the law (ControlEvaluation, without the singular factors' reference).
struct Evaluation {
  Vector u, w, x_hat;
  unsigned status = 0;
};

/// The fault monitor's configuration and state (fault_monitor.hpp).
struct MonitorView {
  bool enabled = false;
  int kind = 0;
  Vector statistic, peak_statistic, threshold;
  Matrix notch;
  double notch_quality = 1.0;
  long baseline_samples = 0;
  double baseline_memory = 0.0;
  long samples = 0, alarm_sample = -1, alarm_samples = 0, watch_from = 0;
  int alarm_channel = -1;
};

/// A loop's log and the controlled outputs of its recorded states.
struct LoopResult {
  SimulationLog log;
  Matrix output;
};

[[noreturn]] inline void size_error(const char* name, long want, long got) {
  std::ostringstream os;
  os << name << " must have " << want << " entries, got " << got;
  throw std::invalid_argument(os.str());
}

/// A fixed-size vector from a dynamic one, its length checked and named.
template <class V>
V sized(const Vector& in, const char* name) {
  if (in.size() != V::RowsAtCompileTime) size_error(name, V::RowsAtCompileTime, static_cast<long>(in.size()));
  return V(in);
}
template <class M>
M sized_matrix(const Matrix& in, const char* name) {
  if (in.rows() != M::RowsAtCompileTime || in.cols() != M::ColsAtCompileTime) {
    std::ostringstream os;
    os << name << " must have shape (" << M::RowsAtCompileTime << ", " << M::ColsAtCompileTime << "), got ("
       << in.rows() << ", " << in.cols() << ")";
    throw std::invalid_argument(os.str());
  }
  return M(in);
}

class AnyModel;
class AnyController;

/// A plant change of a run (simulation.hpp's PlantChange) with an erased plant.
struct PlantChangeSpec {
  double time = 0.0;
  const AnyModel* plant = nullptr;
};

/// A model (double scalar) behind the interface.
class AnyModel {
 public:
  virtual ~AnyModel() = default;
  virtual const ModelShape& shape() const noexcept = 0;
  /// The C++ type's identity (typeid name: unique per generated build, as its types are).
  virtual const char* type_key() const noexcept = 0;
  /// The typed model: cast only after comparing type_key (typed_model below).
  virtual const void* typed() const noexcept = 0;
  virtual std::unique_ptr<AnyModel> clone() const = 0;
  /// The parameter values a generated model was made from (empty for a built-in model).
  virtual std::vector<double> parameters() const = 0;
  virtual Vector measure(const Vector& x) const = 0;
  virtual Vector output(const Vector& x) const = 0;
  virtual std::pair<Vector, bool> reconstruct(const Vector& y, const Vector& chains, const Vector& zeta,
                                              const Vector& x_start) const = 0;
  virtual Vector dynamics(const Vector& x, const Vector& u, const Vector& d) const = 0;
  virtual std::pair<Vector, Matrix> linearization(const Vector& x) const = 0;
  virtual Vector disturbance_estimate(const Vector& x, const Vector& eta) const = 0;
  /// The mechanical class's nominal accelerations; throws std::logic_error for other models.
  virtual Vector nominal_acceleration(const Vector& x, const Vector& u) const = 0;
  virtual LoopResult simulate_open_loop(const std::vector<Signal>& input, const std::vector<Signal>& disturbance,
                                        const Vector& x0, const SimulationOptions& options) const = 0;
};

/// A controller behind the interface (IoLinearizingController's methods).
class AnyController {
 public:
  virtual ~AnyController() = default;
  virtual const ControllerShape& shape() const noexcept = 0;
  virtual const char* type_key() const noexcept = 0;
  virtual const void* typed() const noexcept = 0;
  virtual std::unique_ptr<AnyController> clone() const = 0;
  virtual std::unique_ptr<AnyModel> model() const = 0;
  virtual Vector observer_gains() const = 0;
  virtual Vector feedback_gains() const = 0;
  virtual Vector reference() const = 0;
  virtual void set_reference(const Vector& r) = 0;
  virtual void set_input_limits(const Vector& lo, const Vector& hi) = 0;
  virtual std::pair<Vector, Vector> input_limits() const = 0;
  virtual double min_rcond() const = 0;
  virtual void set_min_rcond(double r) = 0;
  virtual long consecutive_missing() const = 0;
  virtual Vector reference_state() const = 0;
  virtual void set_reference_state(const Vector& r) = 0;
  virtual void set_discretization(const Matrix& phi, const Vector& gv, const Vector& gy, double sample_time) = 0;
  virtual bool discretized() const = 0;
  virtual double sample_time() const = 0;
  virtual Evaluation law(const Vector& y, const Vector& z) const = 0;
  virtual Vector observer_derivative(const Vector& y, const Vector& z) const = 0;
  virtual Vector disturbance_estimate(const Vector& z, const Vector& x_hat) const = 0;
  virtual Vector initial_observer_state(const Vector& y) const = 0;
  virtual void reset(const Vector& y0) = 0;
  virtual Vector observer_state() const = 0;
  virtual void set_observer_state(const Vector& z) = 0;
  virtual Vector step(const Vector& y) = 0;
  virtual Evaluation last_evaluation() const = 0;
  virtual void set_correction(const Vector& m) = 0;
  virtual void clear_correction() = 0;
  virtual bool current_form() const = 0;
  virtual Vector correction() const = 0;
  virtual Vector corrected_state() const = 0;
  virtual void set_monitor(int kind, const Vector& mean, const Vector& scale, const Vector& threshold, double drift,
                           int window, long start_sample, const Matrix& notch, double notch_quality,
                           long baseline_samples, double baseline_memory) = 0;
  virtual void clear_monitor() = 0;
  virtual void restart_monitor() = 0;
  virtual MonitorView monitor() const = 0;
  virtual Vector residual(const Vector& y, const Vector& z, const Vector& x_hat) const = 0;
  virtual std::tuple<Matrix, Vector, Vector> discretization() const = 0;
  /// Loads the operations a staged library leaves to its second library (Deferred: step(), the
  /// fault monitor, ...), building it when needed: so that a loop's first step() does not wait
  /// for a compiler. Nothing for a library that holds everything.
  virtual void load_deferred() const = 0;
  /// The closed loop of `plant` (a model of this controller's type) under this controller.
  virtual LoopResult simulate(const AnyModel& plant, const std::vector<Signal>& disturbance,
                              const std::vector<Signal>& reference, const Vector& x0, const std::optional<Vector>& z0,
                              const SimulationOptions& options, const std::vector<PlantChangeSpec>& changes) const = 0;
};

struct DeferredLibrary;

/// What a model library offers: its models and, per observer kind ("pi", "luenberger"), its
/// controllers. Its functions throw std::invalid_argument for bad arguments.
struct Library {
  int abi_version = kAbiVersion;
  const char* name = "";   ///< the model type's name
  const char* kinds = "";  ///< the observer kinds whose controllers it makes, quoted: "'pi'"
  int n_parameters = 0;
  std::unique_ptr<AnyModel> (*make_model)(const std::vector<double>& parameters) = nullptr;
  const ControllerShape& (*controller_shape)(const std::string& kind) = nullptr;
  std::unique_ptr<AnyController> (*make_controller)(const std::string& kind, const AnyModel& model,
                                                    const Vector& observer_gains, const Vector& feedback_gains,
                                                    const Vector& reference) = nullptr;
  std::unique_ptr<AnyController> (*load_design)(const std::string& kind, const std::string& path,
                                                const AnyModel& model) = nullptr;
  /// A staged library's (PI_ROBUST_ERASED_DEFERRED_LOADED): how it gets its deferred part, when
  /// first needed; nullptr for a library that holds everything.
  void (*set_deferred_provider)(const DeferredLibrary* (*provider)(void* context), void* context) = nullptr;
};

/// The deferred part of a staged library (its second library): the operations of one model type
/// and observer kind that a `simulate` without a fault monitor does not need (Deferred below), as
/// tables of typed functions. `key` is the controller type's key_of, which the first library checks.
struct DeferredLibrary {
  int abi_version = kAbiVersion;
  const char* key = "";
  const void* controller = nullptr;  ///< a DeferredTable<M, Obs>
  const void* model = nullptr;       ///< a ModelDeferredTable<M>
};

template <class M>
const char* key_of() noexcept {
  return typeid(M).name();
}

/// The typed model behind `a`, or std::invalid_argument naming `what` if it is of another type.
template <class M>
const M& typed_model(const AnyModel& a, const char* what) {
  if (std::strcmp(a.type_key(), key_of<M>()) != 0)
    throw std::invalid_argument(std::string(what) + " must be a model of the controller's type, got another model");
  return *static_cast<const M*>(a.typed());
}
template <class C>
const C& typed_controller(const AnyController& a, const char* what) {
  if (std::strcmp(a.type_key(), key_of<C>()) != 0)
    throw std::invalid_argument(std::string(what) + " must be a controller of the model's type and observer kind");
  return *static_cast<const C*>(a.typed());
}

namespace detail {
template <class M, class = void>
struct has_parameters : std::false_type {};
template <class M>
struct has_parameters<M, std::void_t<decltype(std::declval<const M&>().parameters())>> : std::true_type {};
template <class M, class = void>
struct has_positions : std::false_type {};
template <class M>
struct has_positions<M, std::void_t<decltype(M::NQ)>> : std::true_type {};

template <int N>
std::vector<int> to_vector(const std::array<int, static_cast<std::size_t>(N)>& a) {
  return std::vector<int>(a.begin(), a.end());
}
}  // namespace detail

template <class M>
ModelShape model_shape() {
  ModelShape s;
  s.nx = M::NX, s.nu = M::NU, s.ny = M::NY, s.nd = M::ND, s.nm = M::NM, s.ne = M::NE, s.nzd = M::NZD;
  s.nc = ChainLayout<M>::NC;
  if constexpr (detail::has_positions<M>::value) s.nq = M::NQ;
  s.relative_degree.assign(M::relative_degree.begin(), M::relative_degree.end());
  s.output_coordinate.assign(M::output_coordinate.begin(), M::output_coordinate.end());
  for (int j = 0; j < M::NE; ++j) s.extra_coordinate.push_back(observer_coordinate<M>(M::NY + j));
  s.lane_capable = pi_robust::detail::has_lanes<M>::value;
  return s;
}

/// The controlled outputs of every column of `x`.
template <class M>
Matrix outputs_of(const M& plant, const Matrix& x) {
  Matrix out(M::NY, x.cols());
  for (Eigen::Index j = 0; j < x.cols(); ++j) {
    typename M::Output y;
    plant.output(x.col(j), y);
    out.col(j) = y;
  }
  return out;
}

/// What a model library may leave to a second library, built when first needed (a staged build:
/// cpp/bindings/erased.hpp's PI_ROBUST_ERASED_DEFERRED_LOADED, pi_robust.codegen's "loops_deferred"
/// part): step(), the fault monitor's setting, view and residuals, the open loop and the design
/// files, none of which a `simulate` without a fault monitor needs (without them, the 3-state
/// chain's first unit took 3.1-3.5 s to compile against 4.1-4.5 s, and its loops' unit 3.5-3.8 s:
/// bench/README.md). One implementation: a library that holds everything calls the same
/// functions through a table of its own (PI_ROBUST_ERASED_DEFERRED_HERE).
template <class M, class Obs>
struct Deferred {
  using C = IoLinearizingController<M, Obs>;
  static Vector step(C& c, const Vector& y_in) {
    const auto y = sized<typename C::Measurement>(y_in, "y");
    if (!c.discretized())
      throw std::invalid_argument(
          "step() needs the observers' discretization: build the controller with "
          "IoLinearizingController.to_core(sample_time=...) or call set_discretization first");
    return c.step(y);
  }
  static void set_monitor(C& c, int kind, const Vector& mean, const Vector& scale, const Vector& threshold, double drift,
                          int window, long start_sample, const Matrix& notch, double notch_quality,
                          long baseline_samples, double baseline_memory) {
    if (kind < 0 || kind > 2) throw std::invalid_argument("kind must be 0 (threshold), 1 (cusum) or 2 (glr)");
    typename C::Monitor::Settings st;
    st.kind = static_cast<DetectorKind>(kind);
    st.mean = sized<typename C::Residual>(mean, "mean");
    st.scale = sized<typename C::Residual>(scale, "scale");
    st.threshold = sized<typename C::Residual>(threshold, "threshold");
    st.drift = drift;
    st.window = window;
    st.start_sample = start_sample;
    if (notch.size() != 0) {
      if (notch.rows() != C::NRES || notch.cols() > kMaxNotches)
        throw std::invalid_argument("notch must have " + std::to_string(C::NRES) +
                                    " rows (residual channels) and at most " + std::to_string(kMaxNotches) +
                                    " columns, got " + std::to_string(notch.rows()) + " x " +
                                    std::to_string(notch.cols()));
      st.notch.leftCols(notch.cols()) = notch;
    }
    st.notch_quality = notch_quality;
    st.baseline_samples = baseline_samples;
    st.baseline_memory = baseline_memory;
    c.set_monitor(st);
  }
  static MonitorView monitor(const C& c) {
    const auto& mon = c.monitor();
    MonitorView v;
    v.enabled = mon.enabled();
    v.kind = static_cast<int>(mon.settings().kind);
    v.statistic = mon.statistic();
    v.peak_statistic = mon.peak_statistic();
    v.threshold = mon.settings().threshold;
    v.notch = mon.settings().notch;
    v.notch_quality = mon.settings().notch_quality;
    v.baseline_samples = mon.settings().baseline_samples;
    v.baseline_memory = mon.settings().baseline_memory;
    v.samples = mon.samples();
    v.alarm_sample = mon.alarm_sample();
    v.alarm_channel = mon.alarm_channel();
    v.alarm_samples = mon.alarm_samples();
    v.watch_from = mon.watch_from();
    return v;
  }
  static Vector residual(const C& c, const Vector& y, const Vector& z, const Vector& x_hat) {
    typename C::Residual r;
    c.residual(sized<typename C::Measurement>(y, "y"), sized<typename C::ObserverState>(z, "z"),
               sized<typename M::State>(x_hat, "x_hat"), r);
    return r;
  }
  static C load_design(const std::string& path, const M& model) { return load_controller<M, Obs>(path, model); }
};

template <class M, class Obs>
struct DeferredTable;
/// The fault monitor's setting, view and residuals and the design files of `table`: what the
/// second translation unit of a two-unit second library instantiates
/// (PI_ROBUST_ERASED_DEFERRED_UNIT; its first unit, the library's entry with step() and the open
/// loop, declares this extern: PI_ROBUST_ERASED_EXTERN_DEFERRED). Split so because the 3-state
/// chain's second library took 4.7-5.5 s as one unit, its halves 3.4-4.2 s, each alone (bench/README.md).
template <class M, class Obs>
void fill_deferred_monitor_and_design(DeferredTable<M, Obs>& table);

/// Deferred<M, Obs>'s functions, where the library that calls them finds them.
template <class M, class Obs>
struct DeferredTable {
  decltype(&Deferred<M, Obs>::step) step = nullptr;
  decltype(&Deferred<M, Obs>::set_monitor) set_monitor = nullptr;
  decltype(&Deferred<M, Obs>::monitor) monitor = nullptr;
  decltype(&Deferred<M, Obs>::residual) residual = nullptr;
  decltype(&Deferred<M, Obs>::load_design) load_design = nullptr;
  static DeferredTable here() {
    DeferredTable t;
    t.step = &Deferred<M, Obs>::step;
    fill_deferred_monitor_and_design(t);
    return t;
  }
};

template <class M, class Obs>
void fill_deferred_monitor_and_design(DeferredTable<M, Obs>& table) {
  using D = Deferred<M, Obs>;
  table.set_monitor = &D::set_monitor;
  table.monitor = &D::monitor;
  table.residual = &D::residual;
  table.load_design = &D::load_design;
}

/// The model's deferred operation: the open loop.
template <class M>
struct ModelDeferredTable {
  LoopResult (*open_loop)(const M&, const std::vector<Signal>&, const std::vector<Signal>&, const Vector&,
                          const SimulationOptions&) = nullptr;
  static LoopResult open_loop_here(const M& m, const std::vector<Signal>& input, const std::vector<Signal>& disturbance,
                                   const Vector& x0, const SimulationOptions& options) {
    LoopResult r;
    r.log = pi_robust::simulate_open_loop(m, input, disturbance, sized<typename M::State>(x0, "x0"), options);
    r.output = outputs_of(m, r.log.x);
    return r;
  }
  static ModelDeferredTable here() { return ModelDeferredTable{&open_loop_here}; }
};

/// The tables a library calls (its own, or its second library's): defined per library by
/// PI_ROBUST_ERASED_DEFERRED_HERE or PI_ROBUST_ERASED_DEFERRED_LOADED before LibraryOf is used.
template <class M, class Obs>
const DeferredTable<M, Obs>& deferred();
template <class M>
const ModelDeferredTable<M>& model_deferred();

/// A staged library's way to its second library (per shared library: hidden, as everything here).
struct DeferredProvider {
  const DeferredLibrary* (*get)(void* context) = nullptr;
  void* context = nullptr;
};
inline DeferredProvider& deferred_provider() noexcept {
  static DeferredProvider p;
  return p;
}
inline void set_deferred_provider(const DeferredLibrary* (*get)(void*), void* context) {
  deferred_provider() = DeferredProvider{get, context};
}
/// The second library's table (`member`) for the controller type of key `key`, fetched from the
/// provider the first time (a failure is thrown, and the next call tries again).
template <class T>
const T& loaded_table(const char* key, const void* DeferredLibrary::*member) {
  static std::atomic<const T*> table{nullptr};  // no guard: the provider may take the GIL
  const T* t = table.load(std::memory_order_acquire);
  if (t == nullptr) {
    const DeferredProvider p = deferred_provider();
    if (p.get == nullptr)
      throw std::logic_error(
          "this model library leaves step(), the fault monitor, the open loop and design files to its "
          "second library, and nothing loads it (pi_robust.codegen does)");
    const DeferredLibrary* lib = p.get(p.context);
    if (lib == nullptr || lib->abi_version != kAbiVersion || std::strcmp(lib->key, key) != 0)
      throw std::runtime_error("the model's second library does not belong to its first: clear the model cache");
    t = static_cast<const T*>(lib->*member);
    table.store(t, std::memory_order_release);
  }
  return *t;
}

template <class M>
class ModelImpl : public AnyModel {
 public:
  explicit ModelImpl(const M& m) : m_(m) {}
  const M& get() const noexcept { return m_; }

  const ModelShape& shape() const noexcept override {
    static const ModelShape s = model_shape<M>();
    return s;
  }
  const char* type_key() const noexcept override { return key_of<M>(); }
  const void* typed() const noexcept override { return &m_; }
  std::unique_ptr<AnyModel> clone() const override { return std::make_unique<ModelImpl>(m_); }
  std::vector<double> parameters() const override {
    if constexpr (detail::has_parameters<M>::value) {
      const auto& p = m_.parameters();
      return std::vector<double>(p.begin(), p.end());
    } else {
      return {};
    }
  }
  Vector measure(const Vector& x) const override {
    typename M::Measurement y;
    m_.measure(sized<typename M::State>(x, "x"), y);
    return y;
  }
  Vector output(const Vector& x) const override {
    typename M::Output y;
    m_.output(sized<typename M::State>(x, "x"), y);
    return y;
  }
  std::pair<Vector, bool> reconstruct(const Vector& y, const Vector& chains, const Vector& zeta,
                                      const Vector& x_start) const override {
    typename M::State x = sized<typename M::State>(x_start, "x_start");
    const bool ok = static_cast<bool>(m_.reconstruct(sized<typename M::Measurement>(y, "y"),
                                                     sized<ChainEstimates<M>>(chains, "chains"),
                                                     sized<typename M::ZeroState>(zeta, "zeta"), x));
    return {Vector(x), ok};
  }
  Vector dynamics(const Vector& x, const Vector& u, const Vector& d) const override {
    typename M::State dx;
    m_.dynamics(sized<typename M::State>(x, "x"), sized<typename M::Input>(u, "u"),
                sized<typename M::Disturbance>(d, "d"), dx);
    return dx;
  }
  std::pair<Vector, Matrix> linearization(const Vector& x) const override {
    typename M::Output alpha;
    typename M::Decoupling gamma;
    m_.linearization(sized<typename M::State>(x, "x"), alpha, gamma);
    return {Vector(alpha), Matrix(gamma)};
  }
  Vector disturbance_estimate(const Vector& x, const Vector& eta) const override {
    typename M::Disturbance d;
    m_.disturbance_estimate(sized<typename M::State>(x, "x"), sized<typename M::Estimates>(eta, "eta"), d);
    return d;
  }
  Vector nominal_acceleration(const Vector& x, const Vector& u) const override {
    if constexpr (detail::has_positions<M>::value) {
      Eigen::Matrix<double, M::NQ, 1> a;
      m_.nominal_acceleration(sized<typename M::State>(x, "x"), sized<typename M::Input>(u, "u"), a);
      return a;
    } else {
      throw std::logic_error("nominal_acceleration is defined for models of the mechanical class only");
    }
  }
  LoopResult simulate_open_loop(const std::vector<Signal>& input, const std::vector<Signal>& disturbance,
                                const Vector& x0, const SimulationOptions& options) const override {
    return model_deferred<M>().open_loop(m_, input, disturbance, x0, options);
  }

 private:
  M m_;
};

template <class M, class Observers>
ControllerShape controller_shape() {
  using C = IoLinearizingController<M, Observers>;
  ControllerShape s;
  s.kind = Observers::name;
  s.integral = C::integral;
  s.nz = C::NZ, s.nb = C::NB, s.nzd = C::NZD, s.nk = C::NK, s.nres = C::NRES;
  s.observer_orders.assign(C::layout.order.begin(), C::layout.order.end());
  s.observer_offsets.assign(C::layout.offset.begin(), C::layout.offset.end());
  s.observer_dims.assign(C::layout.dim.begin(), C::layout.dim.end());
  s.observer_coordinates.assign(C::coordinate.begin(), C::coordinate.end());
  s.reference_offsets.assign(C::reference_offset.begin(), C::reference_offset.end());
  return s;
}

template <class M, class Observers>
class ControllerImpl : public AnyController {
 public:
  using C = IoLinearizingController<M, Observers>;
  explicit ControllerImpl(const C& c) : c_(c) {}
  ControllerImpl(const AnyModel& model, const Vector& observer_gains, const Vector& feedback_gains,
                 const Vector& reference)
      : c_(typed_model<M>(model, "model"), sized<typename C::ObserverGains>(observer_gains, "observer_gains"),
           sized<typename C::FeedbackGains>(feedback_gains, "feedback_gains"),
           sized<typename C::Output>(reference, "reference")) {}

  const ControllerShape& shape() const noexcept override {
    static const ControllerShape s = controller_shape<M, Observers>();
    return s;
  }
  const char* type_key() const noexcept override { return key_of<C>(); }
  const void* typed() const noexcept override { return &c_; }
  std::unique_ptr<AnyController> clone() const override { return std::make_unique<ControllerImpl>(c_); }
  std::unique_ptr<AnyModel> model() const override { return std::make_unique<ModelImpl<M>>(c_.model()); }
  Vector observer_gains() const override { return c_.observer_gains(); }
  Vector feedback_gains() const override { return c_.feedback_gains(); }
  Vector reference() const override { return c_.reference(); }
  void set_reference(const Vector& r) override { c_.set_reference(sized<typename C::Output>(r, "reference")); }
  void set_input_limits(const Vector& lo, const Vector& hi) override {
    c_.set_input_limits(sized<typename C::Input>(lo, "u_min"), sized<typename C::Input>(hi, "u_max"));
  }
  std::pair<Vector, Vector> input_limits() const override { return {Vector(c_.input_min()), Vector(c_.input_max())}; }
  double min_rcond() const override { return c_.min_rcond(); }
  void set_min_rcond(double r) override { c_.set_min_rcond(r); }
  long consecutive_missing() const override { return c_.consecutive_missing(); }
  Vector reference_state() const override { return c_.reference_state(); }
  void set_reference_state(const Vector& r) override {
    c_.set_reference_state(sized<typename C::ReferenceState>(r, "reference_state"));
  }
  void set_discretization(const Matrix& phi, const Vector& gv, const Vector& gy, double sample_time) override {
    c_.set_discretization(sized_matrix<typename C::ObserverMatrix>(phi, "phi"),
                          sized<typename C::ObserverGains>(gv, "gv"), sized<typename C::ObserverGains>(gy, "gy"),
                          sample_time);
  }
  bool discretized() const override { return c_.discretized(); }
  double sample_time() const override { return c_.sample_time(); }
  Evaluation law(const Vector& y, const Vector& z) const override {
    typename C::Evaluation ev = c_.initial_evaluation();
    c_.law(sized<typename C::Measurement>(y, "y"), sized<typename C::ObserverState>(z, "z"), ev);
    return evaluation(ev);
  }
  Vector observer_derivative(const Vector& y_in, const Vector& z_in) const override {
    const auto y = sized<typename C::Measurement>(y_in, "y");
    const auto z = sized<typename C::ObserverState>(z_in, "z");
    typename C::Evaluation ev = c_.initial_evaluation();
    c_.law(y, z, ev);
    typename C::ObserverState dz;
    c_.observer_derivative(y, z, ev, dz);
    return dz;
  }
  Vector disturbance_estimate(const Vector& z, const Vector& x_hat) const override {
    typename M::Disturbance d;
    c_.disturbance_estimate(sized<typename C::ObserverState>(z, "z"), sized<typename M::State>(x_hat, "x_hat"), d);
    return d;
  }
  Vector initial_observer_state(const Vector& y) const override {
    return c_.initial_observer_state(sized<typename C::Measurement>(y, "y"));
  }
  void reset(const Vector& y) override {
    const auto y0 = sized<typename C::Measurement>(y, "y0");
    pi_robust::detail::require_finite(y0, "y0");
    c_.reset(y0);
  }
  Vector observer_state() const override { return c_.observer_state(); }
  void set_observer_state(const Vector& z) override { c_.set_observer_state(sized<typename C::ObserverState>(z, "z")); }
  Vector step(const Vector& y_in) override {
    return deferred<M, Observers>().step(c_, y_in);
  }
  Evaluation last_evaluation() const override { return evaluation(c_.last_evaluation()); }
  void set_correction(const Vector& m) override { c_.set_correction(sized<typename C::ObserverGains>(m, "correction")); }
  void clear_correction() override { c_.clear_correction(); }
  bool current_form() const override { return c_.current_form(); }
  Vector correction() const override { return c_.correction(); }
  Vector corrected_state() const override { return c_.corrected_state(); }
  void set_monitor(int kind, const Vector& mean, const Vector& scale, const Vector& threshold, double drift, int window,
                   long start_sample, const Matrix& notch, double notch_quality, long baseline_samples,
                   double baseline_memory) override {
    deferred<M, Observers>().set_monitor(c_, kind, mean, scale, threshold, drift, window, start_sample, notch,
                                         notch_quality, baseline_samples, baseline_memory);
  }
  void clear_monitor() override { c_.clear_monitor(); }
  void restart_monitor() override { c_.restart_monitor(); }
  MonitorView monitor() const override {
    return deferred<M, Observers>().monitor(c_);
  }
  Vector residual(const Vector& y, const Vector& z, const Vector& x_hat) const override {
    return deferred<M, Observers>().residual(c_, y, z, x_hat);
  }
  void load_deferred() const override { deferred<M, Observers>(); }
  std::tuple<Matrix, Vector, Vector> discretization() const override {
    return {Matrix(c_.discretization_matrix()), Vector(c_.discretization_gv()), Vector(c_.discretization_gy())};
  }
  LoopResult simulate(const AnyModel& plant_any, const std::vector<Signal>& disturbance,
                      const std::vector<Signal>& reference, const Vector& x0_in, const std::optional<Vector>& z0_in,
                      const SimulationOptions& options, const std::vector<PlantChangeSpec>& changes) const override {
    const M& plant = typed_model<M>(plant_any, "plant");
    const auto x0 = sized<typename M::State>(x0_in, "x0");
    typename M::Measurement y0;
    plant.measure(x0, y0);
    // z0 = None: the observers at rest at the measured initial positions
    const auto z0 = z0_in ? sized<typename C::ObserverState>(*z0_in, "z0") : c_.initial_observer_state(y0);
    std::vector<PlantChange<M>> typed_changes;
    typed_changes.reserve(changes.size());
    for (const auto& ch : changes) typed_changes.push_back(PlantChange<M>{ch.time, typed_model<M>(*ch.plant, "plant_changes")});
    LoopResult r;
    r.log = pi_robust::simulate(plant, c_, disturbance, reference, x0, z0, options, typed_changes);
    r.output = outputs_of(plant, r.log.x);
    return r;
  }

 private:
  static Evaluation evaluation(const typename C::Evaluation& ev) {
    Evaluation e;
    e.u = ev.u;
    e.w = ev.w;
    e.x_hat = ev.x_hat;
    e.status = ev.status;
    return e;
  }
  C c_;
};

/// The library functions of one observer kind.
template <class M, class Observers>
std::unique_ptr<AnyController> make_controller(const AnyModel& model, const Vector& observer_gains,
                                               const Vector& feedback_gains, const Vector& reference) {
  return std::make_unique<ControllerImpl<M, Observers>>(model, observer_gains, feedback_gains, reference);
}
template <class M, class Observers>
std::unique_ptr<AnyController> load_design(const std::string& path, const AnyModel& model) {
  return std::make_unique<ControllerImpl<M, Observers>>(deferred<M, Observers>().load_design(path, typed_model<M>(model, "model")));
}
template <class M, class Observers>
const ControllerShape& controller_shape_of() {
  static const ControllerShape s = controller_shape<M, Observers>();
  return s;
}

[[noreturn]] inline void unknown_kind(const std::string& kind, const char* kinds) {
  throw std::invalid_argument("this library makes controllers of the observer kind(s) " + std::string(kinds) +
                              ", got '" + kind + "'");
}

/// The library of model type M with the controllers of the observer kinds `Kinds`: `make`
/// builds it around `make_model`, which makes a model from its parameter values.
template <class M, class... Kinds>
struct LibraryOf {
  static_assert(sizeof...(Kinds) >= 1, "a library makes the controllers of one observer kind at least");
  static const char* kinds() {
    static const std::string names = [] {
      std::string s;
      ((s += (s.empty() ? "'" : ", '") + std::string(Kinds::name) + "'"), ...);
      return s;
    }();
    return names.c_str();
  }
  static const ControllerShape& shape(const std::string& kind) {
    const ControllerShape* s = nullptr;
    ((s == nullptr && kind == Kinds::name ? (s = &controller_shape_of<M, Kinds>(), 0) : 0), ...);
    if (s == nullptr) unknown_kind(kind, kinds());
    return *s;
  }
  static std::unique_ptr<AnyController> controller(const std::string& kind, const AnyModel& model, const Vector& og,
                                                   const Vector& fg, const Vector& ref) {
    std::unique_ptr<AnyController> c;
    ((!c && kind == Kinds::name ? (c = make_controller<M, Kinds>(model, og, fg, ref), 0) : 0), ...);
    if (!c) unknown_kind(kind, kinds());
    return c;
  }
  static std::unique_ptr<AnyController> design(const std::string& kind, const std::string& path, const AnyModel& model) {
    std::unique_ptr<AnyController> c;
    ((!c && kind == Kinds::name ? (c = load_design<M, Kinds>(path, model), 0) : 0), ...);
    if (!c) unknown_kind(kind, kinds());
    return c;
  }
  static Library make(const char* name, int n_parameters, std::unique_ptr<AnyModel> (*make_model)(const std::vector<double>&),
                       decltype(Library::set_deferred_provider) set_provider = nullptr) {
    Library lib;
    lib.name = name;
    lib.kinds = kinds();
    lib.n_parameters = n_parameters;
    lib.make_model = make_model;
    lib.controller_shape = &shape;
    lib.make_controller = &controller;
    lib.load_design = &design;
    lib.set_deferred_provider = set_provider;
    return lib;
  }
};

}  // namespace pi_robust::erased

/// The two loops of `simulate` for model M and observer kind Obs (simulation.hpp's
/// detail::continuous_loop and detail::sampled_loop with simulate's log sink), more than half of
/// a controller's build: a library compiles them in a translation unit of their own, declared
/// extern in the unit that holds the rest (PI_ROBUST_ERASED_EXTERN_LOOPS) and instantiated in the
/// other (PI_ROBUST_ERASED_LOOPS_UNIT), so that two compilers build the library at once.
#define PI_ROBUST_ERASED_LOOP_ARGUMENTS(M, Obs)                                                             \
  const M&, const pi_robust::IoLinearizingController<M, Obs>&, pi_robust::detail::GridSignals<M::ND>&,      \
      pi_robust::detail::GridReference<pi_robust::IoLinearizingController<M, Obs>, M>&, const M::State&,    \
      const pi_robust::IoLinearizingController<M, Obs>::ObserverState&, const pi_robust::SimulationOptions&, \
      long, pi_robust::detail::LogSink<M, Obs>&, const pi_robust::detail::FaultedPlant<M>&
#define PI_ROBUST_ERASED_CONTINUOUS_SIGNATURE(M, Obs)                                                       \
  pi_robust::LoopOutcome pi_robust::detail::continuous_loop<M, Obs, pi_robust::detail::LogSink<M, Obs>>(    \
      PI_ROBUST_ERASED_LOOP_ARGUMENTS(M, Obs))
#define PI_ROBUST_ERASED_SAMPLED_SIGNATURE(M, Obs)                                                          \
  pi_robust::LoopOutcome pi_robust::detail::sampled_loop<M, Obs, pi_robust::detail::LogSink<M, Obs>>(       \
      PI_ROBUST_ERASED_LOOP_ARGUMENTS(M, Obs), pi_robust::IoLinearizingController<M, Obs>::Monitor*)
#define PI_ROBUST_ERASED_EXTERN_LOOPS(M, Obs)                 \
  extern template PI_ROBUST_ERASED_CONTINUOUS_SIGNATURE(M, Obs); \
  extern template PI_ROBUST_ERASED_SAMPLED_SIGNATURE(M, Obs);
#define PI_ROBUST_ERASED_LOOPS_UNIT(M, Obs)                   \
  template PI_ROBUST_ERASED_CONTINUOUS_SIGNATURE(M, Obs);     \
  template PI_ROBUST_ERASED_SAMPLED_SIGNATURE(M, Obs);

/// A second library as two translation units: the first (its entry, step(), the open loop)
/// declares what the second instantiates (the monitor's setting, view and residuals, the design
/// files).
#define PI_ROBUST_ERASED_DEFERRED_MONITOR_SIGNATURE(M, Obs) \
  void pi_robust::erased::fill_deferred_monitor_and_design<M, Obs>(pi_robust::erased::DeferredTable<M, Obs>&)
#define PI_ROBUST_ERASED_EXTERN_DEFERRED(M, Obs) extern template PI_ROBUST_ERASED_DEFERRED_MONITOR_SIGNATURE(M, Obs);
#define PI_ROBUST_ERASED_DEFERRED_UNIT(M, Obs) template PI_ROBUST_ERASED_DEFERRED_MONITOR_SIGNATURE(M, Obs);

/// Where a library finds the deferred operations (Deferred) of model M and observer kind Obs,
/// before LibraryOf<M, ...> is used: in itself (HERE; MODEL_HERE for the model's, once per
/// model type), or in its second library, fetched when first needed (LOADED: the model's too).
#define PI_ROBUST_ERASED_DEFERRED_HERE(M, Obs)                                          \
  namespace pi_robust::erased {                                                         \
  template <>                                                                           \
  const DeferredTable<M, Obs>& deferred<M, Obs>() {                                     \
    static const DeferredTable<M, Obs> table = DeferredTable<M, Obs>::here();           \
    return table;                                                                       \
  }                                                                                     \
  }
#define PI_ROBUST_ERASED_DEFERRED_MODEL_HERE(M)                                         \
  namespace pi_robust::erased {                                                         \
  template <>                                                                           \
  const ModelDeferredTable<M>& model_deferred<M>() {                                    \
    static const ModelDeferredTable<M> table = ModelDeferredTable<M>::here();           \
    return table;                                                                       \
  }                                                                                     \
  }
#define PI_ROBUST_ERASED_DEFERRED_LOADED(M, Obs)                                                              \
  namespace pi_robust::erased {                                                                               \
  template <>                                                                                                 \
  const DeferredTable<M, Obs>& deferred<M, Obs>() {                                                           \
    return loaded_table<DeferredTable<M, Obs>>(key_of<IoLinearizingController<M, Obs>>(), &DeferredLibrary::controller); \
  }                                                                                                           \
  template <>                                                                                                 \
  const ModelDeferredTable<M>& model_deferred<M>() {                                                          \
    return loaded_table<ModelDeferredTable<M>>(key_of<IoLinearizingController<M, Obs>>(), &DeferredLibrary::model);     \
  }                                                                                                           \
  }

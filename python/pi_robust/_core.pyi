"""
pi_robust._core: the C++ core (raw bindings; use the pi_robust package instead)
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['BatchLibrary', 'Controller', 'ControllerType', 'InputIntegrators', 'MAX_GLR_WINDOW', 'MAX_NOTCHES', 'Model', 'ModelLibrary', 'Signal', 'Table', 'ThreeMassChain', 'ThreeMassChainLuenbergerController', 'ThreeMassChainPIController', 'chain_observer_derivative', 'chain_observer_update', 'default_lane_width', 'lane_isa', 'max_lane_width', 'monitor_filter', 'monitor_statistics', 'monitor_watched', 'notch_section', 'simulate', 'simulate_batch_with', 'simulate_open_loop']
class Table:
    def __call__(self, t: typing.SupportsFloat | typing.SupportsIndex) -> float:
        ...
    def __init__(self, t: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], values: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]) -> None:
        ...
    @property
    def t(self) -> list[float]:
        ...
    @property
    def values(self) -> list[float]:
        ...
class Signal:
    def __call__(self, t: typing.SupportsFloat | typing.SupportsIndex) -> float:
        ...
    def __init__(self, constant: typing.SupportsFloat | typing.SupportsIndex = 0.0, sines: collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]] = [], tables: collections.abc.Sequence[Table] = [], steps: collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]] = []) -> None:
        ...
    def derivatives(self, t: typing.SupportsFloat | typing.SupportsIndex, order: typing.SupportsInt | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def evaluate(self, t: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def constant(self) -> float:
        ...
class Model:
    """
    A model of the class of eq. 1 (built-in or generated).
    """
    def copy(self) -> Model:
        ...
    def disturbance_estimate(self, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], eta: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def dynamics(self, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], u: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], d: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def linearization(self, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]]:
        ...
    def measure(self, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def nominal_acceleration(self, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], u: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def output(self, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def reconstruct(self, y: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], chains: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], zeta: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], x_start: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], bool]:
        """
        x^ from the measurements, the chain estimates (ChainLayout) and the zero-dynamics coordinates; returns (x, converged).
        """
    @property
    def NC(self) -> int:
        ...
    @property
    def ND(self) -> int:
        ...
    @property
    def NE(self) -> int:
        ...
    @property
    def NM(self) -> int:
        ...
    @property
    def NQ(self) -> int:
        ...
    @property
    def NU(self) -> int:
        ...
    @property
    def NX(self) -> int:
        ...
    @property
    def NZD(self) -> int:
        ...
    @property
    def extra_coordinate(self) -> list[int]:
        ...
    @property
    def lane_capable(self) -> bool:
        """
        Whether simulate_batch steps several runs of this model at once in SIMD lanes.
        """
    @property
    def output_coordinate(self) -> list[int]:
        ...
    @property
    def parameters(self) -> list[float]:
        ...
    @property
    def relative_degree(self) -> list[int]:
        ...
class Controller:
    """
    IoLinearizingController of one model type and observer kind (C++).
    """
    observer_state: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]
    reference: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]
    reference_state: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]
    def clear_correction(self) -> None:
        """
        Back to the ZOH form.
        """
    def clear_monitor(self) -> None:
        ...
    def copy(self) -> Controller:
        """
        An independent copy (state, settings, monitor).
        """
    def disturbance_estimate(self, z: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], x_hat: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def initial_observer_state(self, y: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def last_evaluation(self) -> dict:
        ...
    def law(self, y: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], z: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> dict:
        ...
    def observer_derivative(self, y: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], z: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def reset(self, y0: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> None:
        """
        Observers at rest at the measurements y0 (finite), held input zero.
        """
    def residual(self, y: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], z: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], x_hat: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        The fault monitor's residuals: disturbance estimates, then the observers' innovations.
        """
    def restart_monitor(self) -> None:
        """
        A new set-point: the monitor's settling window starts over at the next step (what it has seen stays).
        """
    def set_correction(self, correction: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> None:
        """
        The discrete-time current form: step() corrects the prediction with y_k by this gain M (stacked like the bank) before u_k is computed.
        """
    def set_discretization(self, phi: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.f_contiguous"], gv: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], gy: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], sample_time: typing.SupportsFloat | typing.SupportsIndex | None = None) -> None:
        ...
    def set_input_limits(self, u_min: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], u_max: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> None:
        ...
    def set_monitor(self, kind: typing.SupportsInt | typing.SupportsIndex, mean: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], scale: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], threshold: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], drift: typing.SupportsFloat | typing.SupportsIndex, window: typing.SupportsInt | typing.SupportsIndex, start_sample: typing.SupportsInt | typing.SupportsIndex, notch: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] = ..., notch_quality: typing.SupportsFloat | typing.SupportsIndex = 1.0, baseline_samples: typing.SupportsInt | typing.SupportsIndex = 0, baseline_memory: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> None:
        """
        The fault monitor step() runs (fault_monitor.hpp); resets it. notch: per residual channel (row) the notch stage's frequencies in radians per sample (0: none).
        """
    def step(self, y: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    def load_deferred(self) -> None:
        """
        Loads what a generated model's library leaves to its second library (step(), the fault monitor, the open loop, design files), building it when the cache does not hold it: so that the first step() does not wait for a compiler. Nothing for a library that holds everything.
        """
    @property
    def NB(self) -> int:
        ...
    @property
    def NK(self) -> int:
        ...
    @property
    def NRES(self) -> int:
        ...
    @property
    def NZ(self) -> int:
        ...
    @property
    def NZD(self) -> int:
        ...
    @property
    def consecutive_missing(self) -> int:
        ...
    @property
    def corrected_state(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def correction(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def current_form(self) -> bool:
        ...
    @property
    def discretization(self) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]]:
        ...
    @property
    def feedback_gains(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def input_limits(self) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]]:
        ...
    @property
    def integral(self) -> bool:
        ...
    @property
    def kind(self) -> str:
        ...
    @property
    def min_rcond(self) -> float:
        ...
    @min_rcond.setter
    def min_rcond(self, arg1: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def model(self) -> Model:
        ...
    @property
    def monitor(self) -> dict:
        ...
    @property
    def observer_coordinates(self) -> list[int]:
        ...
    @property
    def observer_dims(self) -> list[int]:
        ...
    @property
    def observer_gains(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def observer_offsets(self) -> list[int]:
        ...
    @property
    def observer_orders(self) -> list[int]:
        ...
    @property
    def reference_offsets(self) -> list[int]:
        ...
    @property
    def sample_time(self) -> float | None:
        ...
class ControllerType:
    """
    The controllers of one model type and observer kind: call it with (model, observer_gains, feedback_gains, reference) to make one.
    """
    def __call__(self, model: Model, observer_gains: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], feedback_gains: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], reference: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> Controller:
        ...
    def __repr__(self) -> str:
        ...
    def load_design(self, path: str, model: Model) -> Controller:
        """
        The controller of a design file (pi_robust/design_io.hpp).
        """
    @property
    def NB(self) -> int:
        ...
    @property
    def NK(self) -> int:
        ...
    @property
    def NRES(self) -> int:
        ...
    @property
    def NZ(self) -> int:
        ...
    @property
    def NZD(self) -> int:
        ...
    @property
    def integral(self) -> bool:
        ...
    @property
    def kind(self) -> str:
        ...
    @property
    def observer_coordinates(self) -> list[int]:
        ...
    @property
    def observer_dims(self) -> list[int]:
        ...
    @property
    def observer_offsets(self) -> list[int]:
        ...
    @property
    def observer_orders(self) -> list[int]:
        ...
    @property
    def reference_offsets(self) -> list[int]:
        ...
class ModelLibrary:
    """
    A generated model's library (pi_robust.codegen loads it).
    """
    def __init__(self, address: typing.SupportsInt | typing.SupportsIndex, keep: typing.Any = None, deferred: typing.Any = None) -> None:
        """
        `deferred`: for a staged library, a callable that builds (when needed) and loads its second library and returns the address of its pi_robust_deferred_library; called, with the GIL, the first time the library needs it.
        """
    def controller_type(self, kind: str) -> ControllerType:
        ...
    def model(self, parameters: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]) -> Model:
        ...
    @property
    def kinds(self) -> str:
        """
        The observer kinds whose controllers it makes, quoted.
        """
    @property
    def n_parameters(self) -> int:
        ...
    @property
    def name(self) -> str:
        ...
class BatchLibrary:
    """
    A generated model's batch library (pi_robust.codegen loads it).
    """
    def __init__(self, address: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
class ThreeMassChain(Model):
    def __getstate__(self) -> tuple[float, float, float]:
        ...
    def __init__(self, m: typing.SupportsFloat | typing.SupportsIndex = 0.5, k: typing.SupportsFloat | typing.SupportsIndex = 217.0, kp: typing.SupportsFloat | typing.SupportsIndex = 63.5) -> None:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, arg0: tuple) -> None:
        ...
    @property
    def k(self) -> float:
        ...
    @property
    def kp(self) -> float:
        ...
    @property
    def m(self) -> float:
        ...
class InputIntegrators:
    """
    A dynamic extension's integrators on the controller's side (input_integrators.hpp): u = C xi + D v, xi <- A xi + B v per sample; the plant's measurements extended by xi.
    """
    @typing.overload
    def __init__(self, inputs: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @typing.overload
    def __init__(self, a: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.f_contiguous"], b: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.f_contiguous"], c: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.f_contiguous"], d: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.f_contiguous"], positions: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], initial: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> None:
        ...
    def advance(self, v: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        u = C xi + D v (the plant's inputs over the sample), then xi <- A xi + B v.
        """
    def extend(self, y: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        The extended model's measurements: y in order, the integrators at their positions.
        """
    @typing.overload
    def reset(self) -> None:
        """
        The integrators back at their initial values.
        """
    @typing.overload
    def reset(self, xi: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> None:
        """
        The integrators at xi.
        """
    @property
    def a(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def b(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def c(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def d(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        ...
    @property
    def initial(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def inputs(self) -> int:
        ...
    @property
    def positions(self) -> list[int]:
        ...
    @property
    def state(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        ...
    @property
    def states(self) -> int:
        ...
def chain_observer_derivative(gains: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], integral: bool, z: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], v: typing.SupportsFloat | typing.SupportsIndex, y: typing.SupportsFloat | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
    ...
def chain_observer_update(phi: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.f_contiguous"], gv: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], gy: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], z: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], v: typing.SupportsFloat | typing.SupportsIndex, y: typing.SupportsFloat | typing.SupportsIndex) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
    ...
def default_lane_width() -> int:
    """
    The lane group simulate_batch uses by default on this CPU: max_lane_width().
    """
def lane_isa(width: typing.SupportsInt | typing.SupportsIndex) -> str:
    """
    The instruction set the lane loops of this width are compiled for.
    """
def max_lane_width() -> int:
    """
    The widest lane group simulate_batch can use on this CPU: 8 with AVX-512, 4 with AVX2, 2 otherwise.
    """
def monitor_filter(residuals: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], notch: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], notch_quality: typing.SupportsFloat | typing.SupportsIndex, start_sample: typing.SupportsInt | typing.SupportsIndex, restarts: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex] = []) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
    """
    The residuals after the monitor's notch stage (rows: channels; per channel the frequencies in radians per sample, 0: none) from start_sample on, the monitor restarted before the samples in restarts, as the online monitor filters them (the columns it does not watch as they are).
    """
def monitor_statistics(residuals: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], mean: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], scale: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], kind: typing.SupportsInt | typing.SupportsIndex, drift: typing.SupportsFloat | typing.SupportsIndex, window: typing.SupportsInt | typing.SupportsIndex, start_sample: typing.SupportsInt | typing.SupportsIndex, notch: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"] = ..., notch_quality: typing.SupportsFloat | typing.SupportsIndex = 1.0, baseline_samples: typing.SupportsInt | typing.SupportsIndex = 0, baseline_memory: typing.SupportsFloat | typing.SupportsIndex = 0.0, restarts: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex] = []) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
    """
    Detector statistics of a residual sequence (rows: channels, columns: samples), as the online monitor computes them: the notch stage (per channel the frequencies in radians per sample, 0: none) and the detector from start_sample; with baseline_samples > 0 the baseline learned in the run over that many samples, those frequencies its sinusoids, instead of the notch stage and mean/scale (baseline_memory > 0: an adapting baseline of that memory in samples, baseline_samples its warm-up); the monitor restarted before the samples in restarts (increasing: the reference changes).
    """
def monitor_watched(samples: typing.SupportsInt | typing.SupportsIndex, start_sample: typing.SupportsInt | typing.SupportsIndex, restarts: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex] = []) -> typing.Annotated[numpy.typing.NDArray[numpy.bool_], "[m, 1]"]:
    """
    Which of `samples` samples the monitor watches (a bool per sample), by its own rule: from start_sample on, and after a restart before sample k (restarts, increasing) from k + start_sample on.
    """
def notch_section(theta: typing.SupportsFloat | typing.SupportsIndex, quality: typing.SupportsFloat | typing.SupportsIndex) -> tuple[list[float], list[float]]:
    """
    The coefficients (b, a) of the monitor's notch section at theta = omega T radians per sample with quality Q, as H(z) = (b0 + b1 z^-1 + b2 z^-2) / (a0 + a1 z^-1 + a2 z^-2).
    """
def simulate(plant: Model, controller: Controller, disturbance: collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]], collections.abc.Sequence[tuple[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]]], collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]]]], x0: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], z0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None, t_final: typing.SupportsFloat | typing.SupportsIndex, dt: typing.SupportsFloat | typing.SupportsIndex, sample_every: typing.SupportsInt | typing.SupportsIndex = 0, record_every: typing.SupportsInt | typing.SupportsIndex = 1, max_abs_state: typing.SupportsFloat | typing.SupportsIndex = 1000000.0, reference: collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]], collections.abc.Sequence[tuple[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]]], collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]]]] = [], noise_std: collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex] = [], noise_seed: typing.SupportsInt | typing.SupportsIndex = 0, dropouts: collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]] = [], delay_steps: typing.SupportsInt | typing.SupportsIndex = 0, faults: collections.abc.Sequence[tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]] = [], plant_changes: collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, Model]] = [], integrators: tuple[InputIntegrators, collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex]] | None = None) -> dict:
    """
    The closed loop of `plant` under `controller` (a controller of the plant's model type); `integrators`: a dynamic extension's (InputIntegrators, their states in x, the plant input each holds or -1), run in the sampled controller.
    """
def simulate_batch_with(library: BatchLibrary, plants: collections.abc.Sequence[Model], controllers: collections.abc.Sequence[Controller], disturbances: collections.abc.Sequence[collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]], collections.abc.Sequence[tuple[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]]], collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]]]]], references: collections.abc.Sequence[collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]], collections.abc.Sequence[tuple[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]]], collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]]]]], x0: collections.abc.Sequence[typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]], z0: collections.abc.Sequence[typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"]], sample_every: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], t_final: typing.SupportsFloat | typing.SupportsIndex, dt: typing.SupportsFloat | typing.SupportsIndex, settling_time: typing.SupportsFloat | typing.SupportsIndex, record_every: typing.SupportsInt | typing.SupportsIndex = 0, max_abs_state: typing.SupportsFloat | typing.SupportsIndex = 1000000.0, threads: typing.SupportsInt | typing.SupportsIndex = 0, delay_steps: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex] = [], faults: collections.abc.Sequence[collections.abc.Sequence[tuple[typing.SupportsInt | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]]] = [], plant_changes: collections.abc.Sequence[collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, Model]]] = [], noise_std: collections.abc.Sequence[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]] = [], noise_seed: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex] = [], dropouts: collections.abc.Sequence[collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]]] = [], lanes: typing.SupportsInt | typing.SupportsIndex = 0, integrators: collections.abc.Sequence[tuple[InputIntegrators, collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex], collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex]] | None] = []) -> dict:
    """
    Runs many closed loops of one model and observer type, through `library` (a model's batch library), on `threads` C++ threads (0 = all cores) with the GIL released, runs of a lane-capable model `lanes` at a time in SIMD lanes (0 = the default width, 1 = one at a time; the results are the same). Returns per-run metrics (rows = runs), per-run error messages (non-empty where the run raised) and, with record_every > 0, each run's log.
    """
def simulate_open_loop(plant: Model, input: collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]], collections.abc.Sequence[tuple[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]]], collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]]]], disturbance: collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex]], collections.abc.Sequence[tuple[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex], collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]]], collections.abc.Sequence[tuple[typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsFloat | typing.SupportsIndex, typing.SupportsInt | typing.SupportsIndex]]]], x0: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], t_final: typing.SupportsFloat | typing.SupportsIndex, dt: typing.SupportsFloat | typing.SupportsIndex, record_every: typing.SupportsInt | typing.SupportsIndex = 1, max_abs_state: typing.SupportsFloat | typing.SupportsIndex = 1000000.0) -> dict:
    ...
MAX_GLR_WINDOW: int = 128
MAX_NOTCHES: int = 8
ThreeMassChainLuenbergerController: ControllerType
ThreeMassChainPIController: ControllerType
__version__: str = '0.1.0'

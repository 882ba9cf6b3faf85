"""The IO-linearizing controller with PI-observers (or Luenberger observers), as designed in Python
and executed in C++."""

from __future__ import annotations

import numbers
import zlib
from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Tuple

import numpy as np
from scipy.linalg import block_diag

from . import _core, design, monitoring
from ._validation import path_like, real, real_array, vector
from .signals import Constant, Signal, Step, Sum, as_signals

__all__ = ["DESIGN_FORMAT_VERSION", "IoLinearizingController", "OBSERVERS", "OBSERVER_FORMS", "OBSERVER_KINDS",
           "ObserverKind", "SampledStep",
           "load_design"]

@dataclass(frozen=True)
class ObserverKind:
    """One observer kind: what Python needs of it, next to its C++ policy type
    (``pi_robust::PiObservers`` etc. in ``pi_observer.hpp``).

    Attributes
    ----------
    name : str
        The ``observer=`` value; also the C++ policy's ``name`` (checked by ``load_design``).
    integral : bool
        It estimates the lumped input (a disturbance state per observer, eq. 12).
    gains : callable
        ``gains(order, bandwidth=w)``: the default gain design for a chain of that order.
    """

    name: str
    integral: bool
    gains: Callable


#: The observer kinds, by name: a new kind is one entry here and one policy type in C++.
OBSERVERS = {
    "pi": ObserverKind("pi", True, design.pi_observer_gains),
    "luenberger": ObserverKind("luenberger", False, design.luenberger_gains),
}
OBSERVER_KINDS = tuple(OBSERVERS)
#: How the observers run in the sampled loop: exact ZOH of the continuous observer, or the
#: discrete-time current form (corrected with y_k before u_k is computed).
OBSERVER_FORMS = ("zoh", "current")

#: Version of the design files written by :meth:`IoLinearizingController.export_design`.
# 2: observer_form and the current form's correction gain; 3: the fault monitor; 4: its notch stage
# (written only for a monitor with declared disturbance frequencies, so that an older reader
# refuses the file rather than run the monitor without the filter its thresholds assume); 5: a
# dynamic extension's integrators (written only for such a design, which load_step runs); 6: the
# monitor's baseline learned in the run (written only when it is on). The `checksum` entry after
# the header (any version) needs no new one: a reader without the check takes it for a vector it
# does not use, so older readers still load the file.
DESIGN_FORMAT_VERSION = 6

#: Default observer bandwidth as a multiple of the fastest feedback pole's magnitude.
DEFAULT_BANDWIDTH_RATIO = 10.0


class IoLinearizingController:
    """Exact IO linearization + one observer per output chain + state feedback (sections 3, 5).

    For output i with relative degree r_i the law is (eq. 15, 31, 32)::

        v_i = -K_i [y_i - ref_i, y_i^', ..., y_i^(r_i - 1)] - d_i^        (d_i^ = 0 for Luenberger)
        u   = Gamma(x^)^-1 (v - alpha(x^))                                  (eq. 3)

    with the measured y_i in the first term and observer estimates for the derivatives. x^ holds
    the measured displacements and the velocities estimated by the observers: the output-chain
    observers (eq. 28, 29) and one extra observer for every velocity no chain gives (eq. 30).

    Parameters
    ----------
    plant : model (e.g. :class:`pi_robust.ThreeMassChain`)
        The nominal model the law is built on.
    feedback_poles : sequence of sequences
        One tuple of r_i closed-loop poles per output chain, e.g. the paper's
        ``[(-10, -10), (-50,) * 4]``; :func:`pi_robust.chain_feedback_gains` turns each into K_i.
    observer : {"pi", "luenberger"}, default "pi"
        PI-observers (states and lumped disturbance, eq. 12) or plain Luenberger observers (the
        classical comparison of Fig. 3).
    observer_form : {"zoh", "current"}, default "zoh"
        How the observers run in the sampled loop (the continuous loop is unaffected).
        ``"zoh"``: the exact zero-order-hold discretization of the continuous observer (eq. 12).
        ``"current"``: the discrete-time current form designed in discrete time: at sample k
        the prediction is corrected with y_k before u_k is computed, then the chain model
        predicts the next sample; its error poles are those of the continuous design mapped by
        z = exp(s Ts) (:func:`pi_robust.design.current_observer`).
    observer_bandwidth : float or sequence of float, optional
        Bandwidth [rad/s] of every observer (one value) or of each (output chains in output
        order, then the extra velocity observers): all poles of an observer on a circle of that
        radius (:func:`pi_robust.pi_observer_gains`). Default when neither this nor
        `observer_gains` is given: 10 times the largest feedback pole magnitude (500 rad/s for the
        paper's poles).
    observer_gains : sequence of array_like, optional
        The explicit gains L of every observer, in the same order; each of length r + 1 (PI) or r
        (Luenberger). Lets any design be injected. Exclusive with `observer_bandwidth`.
    reference : array_like or sequence of Signal, optional
        The reference of each controlled output: constants (default zeros) or signals
        (:mod:`pi_robust.signals`). With signals the law tracks y_ref(t) with feed-forward of its
        derivatives up to r_i: v_i = y_ref^(r_i) - K_i e_i - d^_i (sines are differentiated
        exactly, tables once).
    reference_shaper : float, optional
        Bandwidth [rad/s] of a set-point shaper: every constant or :class:`~pi_robust.Step` of
        the reference becomes a transition through omega^(r_i+1) / (s + omega)^(r_i+1) starting
        from the initial output, so y_ref and all fed-forward derivatives are continuous and a
        set-point change does not kick the high-gain observers. Only for piecewise-constant
        references.
    input_limits : sequence of (low, high), optional
        Actuator limits per input. u is clipped to them and the observers are driven by the input
        really applied (v = Gamma u_sat + alpha): anti-windup, so the disturbance estimates do
        not integrate the saturation deficit. Default unlimited.
    min_rcond : float in [0, 1], default 1e-12
        The law divides by Gamma(x^); where the pivot ratio min|U_ii| / max|U_ii| of its LU
        factorization (a cheap estimate of the reciprocal condition number) falls below this the
        controller holds its previous input and flags it, and :func:`pi_robust.simulate` stops
        with :class:`~pi_robust.SimulationDiverged` saying so.
    measured_states : sequence of str, optional
        States the sensors give besides the outputs (a coil current, a tank level), for a
        compiled model of the general class: they are used directly in the state reconstruction
        and the law. A plant compiled with other measured states is rebuilt with these
        (:meth:`pi_robust.codegen.CompiledModel.with_measured_states`); ``simulate`` then runs
        the true plant with this sensor vector. Default: the plant's own.

    Raises
    ------
    ValueError
        Wrong number or length of pole tuples, poles not in the open left half plane, gains of the
        wrong length, non-finite or destabilizing gains, both `observer_bandwidth` and
        `observer_gains` given, unknown `observer`.

    Examples
    --------
    >>> import pi_robust as pr
    >>> ctrl = pr.IoLinearizingController(pr.ThreeMassChain(), [(-10, -10), (-50,) * 4],
    ...                                   observer_bandwidth=300.0, reference=(0.25, 0.3))
    >>> ctrl.feedback_gains[1].tolist()
    [6250000.0, 500000.0, 15000.0, 200.0]
    """

    def __init__(
        self,
        plant,
        feedback_poles,
        *,
        observer: str = "pi",
        observer_form: str = "zoh",
        observer_bandwidth=None,
        observer_gains=None,
        reference=None,
        reference_shaper=None,
        input_limits=None,
        min_rcond: float = 1e-12,
        measured_states=None,
    ) -> None:
        require_model(plant)
        if measured_states is not None:
            if isinstance(measured_states, (str, bytes)):  # as compile() and reconstruction() say
                raise TypeError(f"measured_states must be a sequence of state names, got the str "
                                f"{measured_states!r} (one state: [{measured_states!r}])")
            try:
                wanted = tuple(str(m) for m in measured_states)
            except TypeError:
                raise TypeError(f"measured_states must be a sequence of state names, got {measured_states!r}") from None
            if wanted != tuple(plant.measured_states):
                if not hasattr(plant, "with_measured_states"):
                    raise ValueError(
                        f"measured_states: {type(plant).__name__} has a fixed sensor vector "
                        f"{list(plant.measurement_names)}; measured states are chosen for compiled models of the "
                        "general class (ControlAffineSystem(...).compile())")
                plant = plant.with_measured_states(wanted)
        if not isinstance(observer, str) or observer not in OBSERVER_KINDS:
            raise ValueError(f"observer must be one of {OBSERVER_KINDS}, got {observer!r}")
        if not isinstance(observer_form, str) or observer_form not in OBSERVER_FORMS:
            raise ValueError(f"observer_form must be one of {OBSERVER_FORMS}, got {observer_form!r}")
        self._plant = plant
        self._observer = observer
        self._form = observer_form
        kind = OBSERVERS[observer]
        integral = kind.integral

        ny = plant.n_outputs
        if isinstance(feedback_poles, (str, bytes)) or not isinstance(feedback_poles, Sequence):
            raise TypeError(f"feedback_poles must be a sequence of {ny} pole tuples, got {feedback_poles!r}")
        if len(feedback_poles) != ny:
            raise ValueError(f"feedback_poles must hold one pole tuple per output ({ny}), got {len(feedback_poles)}")
        gains_k = []
        for i, (poles, r) in enumerate(zip(feedback_poles, plant.relative_degree)):
            try:
                k = design.chain_feedback_gains(poles)
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"feedback_poles[{i}]: {exc}") from None
            if k.size != r:
                raise ValueError(
                    f"feedback_poles[{i}] must hold {r} poles (the relative degree of output "
                    f"{plant.output_names[i]}), got {k.size}"
                )
            gains_k.append(k)
        self._feedback_poles = tuple(tuple(complex(p) if np.iscomplex(p) else float(np.real(p)) for p in ps)
                                     for ps in feedback_poles)
        self._feedback_gains = tuple(gains_k)

        self._orders = tuple(plant.relative_degree) + (2,) * len(plant.extra_coordinates)
        n_obs = len(self._orders)
        gain_fn = kind.gains
        if observer_gains is not None and observer_bandwidth is not None:
            raise ValueError("give either observer_bandwidth or observer_gains, not both")
        if observer_gains is not None:
            if isinstance(observer_gains, (str, bytes)) or not isinstance(observer_gains, Sequence):
                raise TypeError(f"observer_gains must be a sequence of {n_obs} gain arrays, got {observer_gains!r}")
            if len(observer_gains) != n_obs:
                raise ValueError(
                    f"observer_gains must hold {n_obs} gain arrays (output chains, then extra velocity "
                    f"observers), got {len(observer_gains)}"
                )
            gains_l = []
            for j, (g, r) in enumerate(zip(observer_gains, self._orders)):
                size = r + 1 if integral else r
                g = vector(g, f"observer_gains[{j}]", size)
                poles = design.observer_poles(g, integral=integral)
                if not np.all(poles.real < 0):
                    raise ValueError(
                        f"observer_gains[{j}] gives an unstable observer (poles {np.round(poles, 6).tolist()}); "
                        "all observer poles must lie in the open left half plane"
                    )
                gains_l.append(g)
            self._bandwidth = None
        else:
            if observer_bandwidth is None:
                fastest = max(abs(complex(p)) for ps in self._feedback_poles for p in ps)
                observer_bandwidth = DEFAULT_BANDWIDTH_RATIO * fastest
            if isinstance(observer_bandwidth, numbers.Real) or np.ndim(observer_bandwidth) == 0:
                bw = (real(observer_bandwidth, "observer_bandwidth", positive=True),) * n_obs
            else:
                bw_arr = vector(observer_bandwidth, "observer_bandwidth", n_obs)
                if np.any(bw_arr <= 0):
                    raise ValueError(f"observer_bandwidth must be > 0, got {bw_arr.tolist()}")
                bw = tuple(float(b) for b in bw_arr)
            gains_l = [gain_fn(r, bandwidth=b) for r, b in zip(self._orders, bw)]
            self._bandwidth = bw
        self._observer_gains = tuple(gains_l)

        self._reference_signals = None
        if reference is None:
            ref = np.zeros(ny)
        elif isinstance(reference, Signal) or (
            isinstance(reference, Sequence) and not isinstance(reference, (str, bytes))
            and any(isinstance(r, Signal) for r in reference)
        ):
            self._reference_signals = tuple(as_signals(reference, ny, "reference"))
            ref = np.array([float(r(0.0)) for r in self._reference_signals])
        else:
            ref = vector(reference, "reference", ny)
        self._reference = ref
        self._shaper = None if reference_shaper is None else real(reference_shaper, "reference_shaper", positive=True)
        self._min_rcond = real(min_rcond, "min_rcond", nonnegative=True)
        if self._min_rcond > 1.0:  # the pivot ratio is at most 1: every evaluation would be refused
            raise ValueError(f"min_rcond must lie in [0, 1] (a reciprocal condition number), got {self._min_rcond!r}")
        self._limits = None
        if input_limits is not None:
            lim = np.array(real_array(input_limits, "input_limits"), dtype=float)
            if lim.shape != (plant.n_inputs, 2):
                raise ValueError(f"input_limits must hold one (low, high) pair per input ({plant.n_inputs}), "
                                 f"got shape {lim.shape}")
            if np.any(np.isnan(lim)) or np.any(lim[:, 0] >= lim[:, 1]):
                raise ValueError(f"input_limits must have low < high (inf allowed), got {lim.tolist()}")
            lim.setflags(write=False)
            self._limits = lim
        if self._shaper is not None:
            for i, cmd in enumerate(self._reference_signals or ()):
                _, sines, tables = cmd._components()
                if sines or tables or any(order for *_, order in cmd._steps()):
                    raise ValueError(
                        f"reference[{i}]: the reference_shaper applies to piecewise-constant commands "
                        f"(constants and raw Steps), got {cmd!r}"
                    )
        for a in (*self._feedback_gains, *self._observer_gains, self._reference):
            a.setflags(write=False)
        self._discretizations = {}
        self._corrections = {}

    # ---- read-only design ------------------------------------------------------------------
    plant = property(lambda self: self._plant, doc="The nominal model.")
    observer = property(lambda self: self._observer, doc='"pi" or "luenberger".')
    observer_form = property(lambda self: self._form, doc='"zoh" or "current" (sampled loop).')
    feedback_poles = property(lambda self: self._feedback_poles, doc="Closed-loop poles per output chain.")
    feedback_gains = property(lambda self: self._feedback_gains, doc="K_i per output chain (K_1 acts on y_i - ref_i).")
    observer_gains = property(lambda self: self._observer_gains, doc="L of every observer (chains, then extras).")
    observer_bandwidth = property(lambda self: self._bandwidth, doc="Bandwidth per observer, or None for explicit gains.")
    observer_orders = property(lambda self: self._orders, doc="Chain order of every observer.")
    reference = property(lambda self: self._reference, doc="Reference per output (at t = 0 for signals).")
    reference_shaper = property(lambda self: self._shaper, doc="Set-point shaper bandwidth, or None.")
    input_limits = property(lambda self: self._limits, doc="(low, high) per input, or None.")
    min_rcond = property(lambda self: self._min_rcond, doc="Guard on the conditioning of Gamma(x^).")
    measured_states = property(lambda self: tuple(self._plant.measured_states),
                               doc="States measured besides the outputs (general class).")

    def reference_signals(self, initial_output=None):
        """The reference each output tracks, as signals for the loop; None for a constant
        reference without shaper (the controller's own constant is used).

        With the shaper, a constant c becomes ``y0 + Step(c - y0, 0, omega, r + 1)`` from the
        initial output y0 (`initial_output`, default the reference itself: no transition) and
        every raw step a shaped one of the same height and time.
        """
        y0 = self._reference if initial_output is None else vector(initial_output, "initial_output",
                                                                   self._plant.n_outputs)
        if self._shaper is None:
            return None if self._reference_signals is None else list(self._reference_signals)
        cmds = self._reference_signals or tuple(Constant(float(r)) for r in self._reference)
        out = []
        for i, (cmd, r) in enumerate(zip(cmds, self._plant.relative_degree)):
            constant, _, _ = cmd._components()
            terms = [Constant(float(y0[i])), Step(constant - float(y0[i]), 0.0, omega=self._shaper, order=r + 1)]
            terms += [Step(h, t, omega=self._shaper, order=r + 1) for t, h, _, _ in cmd._steps()]
            out.append(Sum(terms))
        return out

    def _loop_references(self, x0):
        """`reference_signals` for a run that starts from the plant state `x0`: the initial
        output is read off `x0` only when the shaper needs it (simulate and simulate_batch)."""
        if self._shaper is None:
            return self.reference_signals()
        return self.reference_signals(initial_output=self._plant.output(x0))

    @property
    def integral(self) -> bool:
        """True for PI-observers (with disturbance state)."""
        return OBSERVERS[self._observer].integral

    def observer_poles(self) -> Tuple[np.ndarray, ...]:
        """Eigenvalues of every observer's error dynamics (eq. 13).

        Returns
        -------
        tuple of ndarray
            One complex array per observer (output chains, then extra velocity observers).
        """
        return tuple(design.observer_poles(g, integral=self.integral) for g in self._observer_gains)

    def discretization(self, sample_time: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The observer bank's per-sample update z_next = Phi z + g_v w + g_y y: (Phi block
        diagonal, g_v, g_y).

        ZOH form: the exact ZOH discretization of the continuous observers
        (:func:`pi_robust.design.discretize_observer`). Current form: the prediction step, the
        chain model without output injection (Phi = expm(A_e Ts), g_v its ZOH input vector,
        g_y = 0; :func:`pi_robust.design.current_observer`); the correction gain is
        :meth:`correction`. Computed once per sample time (scipy's matrix exponential) and
        cached.
        """
        ts = real(sample_time, "sample_time", positive=True)
        if ts not in self._discretizations:
            if self._form == "zoh":
                blocks = [design.discretize_observer(g, ts, integral=self.integral) for g in self._observer_gains]
                correction = None
            else:
                cur = [design.current_observer(g, ts, integral=self.integral) for g in self._observer_gains]
                blocks = [(phi, gv, np.zeros_like(gv)) for _, phi, gv in cur]
                correction = np.concatenate([m for m, _, _ in cur])
                correction.setflags(write=False)
            phi = block_diag(*[b[0] for b in blocks])
            gv = np.concatenate([b[1] for b in blocks])
            gy = np.concatenate([b[2] for b in blocks])
            for a in (phi, gv, gy):
                a.setflags(write=False)
            self._discretizations[ts] = (phi, gv, gy)
            self._corrections[ts] = correction
        return self._discretizations[ts]

    def correction(self, sample_time: float) -> Optional[np.ndarray]:
        """The current form's correction gain M at `sample_time`, stacked like the bank (the
        observers' M of :func:`pi_robust.design.current_observer`); None for the ZOH form."""
        ts = real(sample_time, "sample_time", positive=True)
        self.discretization(ts)
        return self._corrections[ts]

    def to_core(self, sample_time: Optional[float] = None):
        """A fresh C++ controller (``pi_robust._core``) with this design.

        With `sample_time`, its observers carry their exact discretization so ``step(y)`` can be
        called once per sample: it returns u_k from y_k and advances the observers. This is the
        object to drive a real loop from Python; a C++ user builds the same template directly.
        For a generated model, what ``step()`` needs of the model's second library is loaded
        here (built first if the cache does not hold it), not at the first step.
        """
        core = self._new_core(sample_time)
        if sample_time is not None:
            core.load_deferred()
        return core

    def _new_core(self, sample_time: Optional[float]):
        """to_core's controller, without loading a generated model's second library (a run of
        `simulate` steps in the loop's C++, which the first library holds)."""
        core = self._core_type(
            self._plant._core,
            np.concatenate(self._observer_gains),
            np.concatenate(self._feedback_gains),
            self._reference,
        )
        if sample_time is not None:
            core.set_discretization(*self.discretization(sample_time), sample_time=float(sample_time))
            if self._form == "current":
                core.set_correction(self.correction(sample_time))
        if self._limits is not None:
            core.set_input_limits(self._limits[:, 0], self._limits[:, 1])
        core.min_rcond = self._min_rcond
        return core

    def to_step(self, sample_time: float) -> "SampledStep":
        """The sampled controller as a real loop runs it (:class:`SampledStep`): ``step(y)``
        takes the plant's measurements and returns the plant's inputs, once per sample. For a
        plant compiled from a dynamic extension (:meth:`ControlAffineSystem.dynamic_extension`),
        the extension's integrators run inside it, so a quadrotor's step takes (X, Y, Z, psi)
        and returns the thrust and the torques; for any other plant it is :meth:`to_core`'s
        ``step``."""
        return SampledStep(self, sample_time)

    @property
    def _core_type(self):
        """The C++ controller type of this design (``_core.ControllerType``: the plant's, for the
        observer kind; looked up, not kept, so that a design pickles without C++ objects)."""
        return self._plant._core_controllers[self._observer]

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_cores", None)  # C++ objects: rebuilt where needed (e.g. on a dask worker)
        return state

    def _core_for(self, sample_time: Optional[float]):
        """The C++ controller of this design for `sample_time`, built once and kept: the loops
        take it by const reference (the sampled loop works on a copy), so runs can share it."""
        cache = self.__dict__.setdefault("_cores", {})
        core = cache.get(sample_time)
        if core is None:
            core = cache[sample_time] = self._new_core(sample_time)
        return core

    def export_design(self, path, sample_time: float, *, monitor=None):
        """Write this design for a C++ loop: gains, the exact discretization for `sample_time`,
        references, limits and model parameters, as the small versioned text file that
        ``pi_robust::load_controller<Model, Integral>(path, model)`` (``design_io.hpp``) reads.

        Written atomically (a temporary file in the same directory, then renamed), so a crash
        never leaves a half-written design. Returns the path. Only constant references are
        exported (a C++ loop sets its own trajectory with ``set_reference_state``). `monitor`: a
        :class:`pi_robust.fdi.Detector` calibrated on runs sampled at `sample_time` (or its
        :class:`~pi_robust.monitoring.MonitorSettings`), whose
        thresholds the file carries (``load_controller`` then sets the monitor up), and its notch
        stage if it has declared disturbance frequencies (then the file is format version 4,
        else 3).

        For a plant compiled from a dynamic extension (a quadrotor, a unicycle), the file also
        carries the extension's integrators as :meth:`to_step` runs them -- where each is in the
        extended measurement vector, their values at reset (the operating point's: the hover
        thrust) and their exact sampled form A, B, C, D -- and is format version 5:
        ``pi_robust::load_step<Model>(path, model)`` (``input_integrators.hpp``) then gives the
        C++ step from the plant's measurements to the plant's inputs, the integrators inside.
        Such a plant must measure its integrators (ValueError naming ``measured_states``
        otherwise), as for :meth:`to_step`.

        The file names its model (C++ models that name themselves, the built-in and every
        generated one, refuse a file for another) and carries a checksum after its header (both
        loaders refuse a copy cut short or changed). At a sample time where the sampled loop is
        unstable on this design's model the file is written and a RuntimeWarning says so
        (:func:`pi_robust.export_c.export_design`).
        """
        from .export_c import export_design

        return export_design(self, path, sample_time, monitor=monitor)

    def export_c(self, directory, sample_time: float, *, precision: str = "double", prefix: str = "pi_ctrl"):
        """Write this design's sampled step at `sample_time` as dependency-free C99 for a
        microcontroller, ``<prefix>.h`` and ``<prefix>.c`` in `directory` (written atomically):
        ``<prefix>_init``, ``<prefix>_reset`` and ``<prefix>_step`` mirror the C++ ``step`` (the
        same status bits), in ``precision`` "double" or "float". Returns the two paths. See
        :func:`pi_robust.export_c.export_c` (what is exported, what raises, the float32 warning)."""
        from .export_c import export_c

        return export_c(self, directory, sample_time, precision=precision, prefix=prefix)

    def with_reference(self, reference) -> "IoLinearizingController":
        """A copy of this design with another constant reference.

        Parameters
        ----------
        reference : array_like (n_outputs,)

        Returns
        -------
        IoLinearizingController
        """
        new = object.__new__(IoLinearizingController)
        new.__dict__.update(self.__dict__)
        new.__dict__.pop("_cores", None)  # built for the old reference
        ref = vector(reference, "reference", self._plant.n_outputs)
        ref.setflags(write=False)
        new._reference = ref
        new._reference_signals = None
        return new

    def to_nlsys(self, *, name="controller"):
        """This controller (continuous time) as a ``control.NonlinearIOSystem``
        (:func:`pi_robust.interop.controller_nlsys`): inputs the measurements, outputs the plant
        inputs, so ``control.interconnect`` connects it to ``plant.to_nlsys()`` by name."""
        from .interop import controller_nlsys

        return controller_nlsys(self, name=name)

    def _extension_layout(self, where: str):
        """The model's dynamic-extension integrators, ``((state, plant input, order), ...)``
        (``ControlAffineSystem.extension_integrators``; empty for a model that is no extension),
        and where each is in the measurement vector. Raises ValueError (prefixed by `where`)
        naming ``measured_states`` when one is not measured: the integrators are the
        controller's own states, known exactly."""
        return _extension_measurements(self._plant, where)

    def report(self, plant=None, sample_time=None, **kw):
        """The design report (:func:`pi_robust.analysis.design_report`): observer and feedback
        poles, the largest stable sample time, the stability interval of every model parameter
        and input gain, the largest condition number of Gamma on the operating region. Print it."""
        from .analysis import design_report

        return design_report(self, plant, sample_time, **kw)

    def describe(self) -> dict:
        """The design as JSON-serialisable data (for result metadata)."""
        return {
            "observer": self._observer,
            "observer_form": self._form,
            "feedback_poles": [[p if isinstance(p, float) else [p.real, p.imag] for p in ps] for ps in self._feedback_poles],
            "feedback_gains": [k.tolist() for k in self._feedback_gains],
            "observer_bandwidth": None if self._bandwidth is None else list(self._bandwidth),
            "observer_gains": [g.tolist() for g in self._observer_gains],
            "reference": self._reference.tolist(),
            "reference_signals": None if self._reference_signals is None else [repr(r) for r in self._reference_signals],
            "reference_shaper": self._shaper,
            "input_limits": None if self._limits is None else self._limits.tolist(),
            "min_rcond": self._min_rcond,
            "measured_states": list(self._plant.measured_states),
            "nominal_model": {"type": type(self._plant).__name__, **self._plant.parameters},
        }

    def __repr__(self) -> str:
        return (
            f"IoLinearizingController({self._plant!r}, {list(self._feedback_poles)!r}, observer={self._observer!r}, "
            + ("" if self._form == "zoh" else f"observer_form={self._form!r}, ")
            + f"observer_bandwidth={self._bandwidth!r}, reference={self._reference.tolist()!r})"
        )


def require_model(plant, name: str = "plant"):
    """`plant` if it is a model the C++ loops run (an instance of the built-in
    :class:`~pi_robust.ThreeMassChain` or a compiled model); a TypeError naming `name` otherwise."""
    if isinstance(plant, type):
        raise TypeError(f"{name} must be a model instance (e.g. pi_robust.{plant.__name__}()), got the class "
                        f"{plant.__name__}")
    if getattr(plant, "_core_controllers", None) is None or getattr(plant, "_core_module", None) is None:
        hint = ": call its .compile() first" if callable(getattr(plant, "compile", None)) else ""
        raise TypeError(f"{name} must be a pi_robust model (pi_robust.ThreeMassChain() or a compiled model), got "
                        f"{'None' if plant is None else type(plant).__name__}{hint}")
    return plant


def require_controller(controller, name: str = "controller") -> "IoLinearizingController":
    """`controller` if it is an IoLinearizingController; else TypeError naming `name` (the one
    wording of this check for every function that takes a controller)."""
    if not isinstance(controller, IoLinearizingController):
        raise TypeError(f"{name} must be a pi_robust.IoLinearizingController, got {type(controller).__name__}")
    return controller


class SampledStep:
    """The sampled controller of a design, from the plant's measurements to the plant's inputs
    (:meth:`IoLinearizingController.to_step`).

    For a plant compiled from a dynamic extension, the extension's integrators are the
    controller's own states: at each sample, ``step(y)`` hands the C++ step
    (:meth:`IoLinearizingController.to_core`) the plant's measurements together with the
    integrators (the compiled model's measured states: they are known exactly), gets the
    extended input v_k (a quadrotor's T'', the torques), returns the plant's input
    u_k = C xi_k + D v_k, and advances xi_{k+1} = A xi_k + B v_k, exactly for v held over the
    sample (:func:`pi_robust.design.input_integrators`; a delayed
    input's u_k is its integrator's mean over the sample, an undelayed one is v_k). The
    integrators start at the operating point's values (the hover thrust, by default).
    For any other plant the step is the C++ step itself, with no integrators. A design with
    reference signals (a :class:`~pi_robust.Sine`, a :class:`~pi_robust.Step`, the shaper)
    has its reference state set at every sample, at the time k Ts after :meth:`reset`, as the
    sampled loop of :func:`pi_robust.simulate` sets it.

    Attributes
    ----------
    core : the C++ controller (``to_core(sample_time)``) the step drives.
    sample_time : float
    input_names, measurement_names : tuple of str
        The plant's: what ``step`` returns and takes (a dynamic extension's integrators are in
        neither).
    A, B, C, D : ndarray
        The integrators' sampled form (empty for a plant with none).
    """

    def __init__(self, controller: "IoLinearizingController", sample_time: float) -> None:
        require_controller(controller)
        ts = real(sample_time, "sample_time", positive=True)
        plant = controller._plant
        chains, positions = _extension_measurements(plant)
        names, states = tuple(plant.measurement_names), tuple(plant.state_names)
        self.sample_time = ts
        self.core = controller.to_core(ts)
        self._positions = np.array(positions, dtype=int)
        self._plant_rows = np.array([i for i in range(len(names)) if i not in positions], dtype=int)
        self.measurement_names = tuple(names[i] for i in self._plant_rows)
        inputs = list(plant.input_names)
        for k, j, order in chains:
            if order == 0:
                inputs[j] = states[k]  # a delayed input's own name (its chain's first state)
        self.input_names = tuple(inputs)
        # from the operating point (the hover thrust; a unicycle's speed as given to the extension)
        self._default = np.array([plant.operating_point[k] for k, _, _ in chains], dtype=float)
        # the arithmetic per sample is the C++ one (input_integrators.hpp), as load_step runs it
        self._integrators = _integrators(plant, chains, positions, ts, self._default)
        self.A, self.B, self.C, self.D = (self._integrators.a, self._integrators.b, self._integrators.c,
                                          self._integrators.d)
        self._controller = controller
        self._outputs = np.array(plant.output_coordinates, dtype=int)
        self._orders = tuple(int(r) for r in plant.relative_degree)
        self._k = 0
        self._signals = self._core_signals(controller.reference_signals())

    @staticmethod
    def _core_signals(signals):
        """The reference signals as C++ signals (their derivatives per sample), or None."""
        return None if signals is None else [sig._to_core() for sig in signals]

    @property
    def time(self) -> float:
        """The time of the next sample, k Ts after the last :meth:`reset` (the reference
        signals are evaluated there)."""
        return self._k * self.sample_time

    @property
    def integrator_state(self) -> np.ndarray:
        """The integrators xi (a copy; empty without a dynamic extension), in the extended
        state's order."""
        return self._integrators.state

    def _measurement(self, y, name: str) -> np.ndarray:
        arr = real_array(y, name)
        if arr.shape != (self._plant_rows.size,):
            raise ValueError(f"{name} must have {self._plant_rows.size} entries ({list(self.measurement_names)}), got "
                             f"shape {arr.shape}")
        return self._integrators.extend(arr)

    def reset(self, y0, integrators=None) -> None:
        """Observers at rest at the plant's measurements `y0` (finite), the integrators at
        `integrators` (default: their values at the operating point), the time
        back to 0 (a shaped reference starts its transition at y0's outputs)."""
        xi = self._default if integrators is None else vector(integrators, "integrators", self._default.size)
        y0 = vector(y0, "y0", self._plant_rows.size)
        self._integrators.reset(np.asarray(xi, dtype=float))
        y_ext = self._measurement(y0, "y0")
        self.core.reset(y_ext)
        self._k = 0
        if self._controller.reference_shaper is not None:  # the shaped transition starts at y0's outputs
            self._signals = self._core_signals(self._controller.reference_signals(initial_output=y_ext[self._outputs]))

    def step(self, y) -> np.ndarray:
        """u_k from the plant's measurements y_k (a non-finite entry is a missing sample, as in
        the C++ step), tracking the design's reference signals at :attr:`time` (a constant
        reference: the controller's own); the integrators and the time advance to the next
        sample."""
        y_ext = self._measurement(y, "y")
        if self._signals is not None:  # the design's reference signals at this sample
            t = self._k * self.sample_time
            self.core.reference_state = np.concatenate([sig.derivatives(t, r) for sig, r in zip(self._signals,
                                                                                                self._orders)])
        v = self.core.step(y_ext)
        self._k += 1
        return self._integrators.advance(v)

    def design_lines(self) -> list:
        """The design-file lines of the integrators (format version 5; see design_io.hpp): where
        each is in the extended measurement vector, their values at reset, A, B, C, D row-major.
        Empty for a plant without a dynamic extension."""
        if self._default.size == 0:
            return []
        return [design_line("extension_positions", self._positions), design_line("extension_initial", self._default),
                design_line("extension_a", self.A), design_line("extension_b", self.B),
                design_line("extension_c", self.C), design_line("extension_d", self.D)]

    def last_evaluation(self) -> dict:
        """The C++ step's last evaluation (``u`` there is the extended input v)."""
        return self.core.last_evaluation()


def _extension_measurements(plant, where: str = "to_step"):
    """A plant's dynamic-extension integrators (ControlAffineSystem.extension_integrators; none
    for a plant that is no extension) and where each is in its measurement vector; a ValueError
    (from `where`) naming measured_states where one is not measured."""
    system = getattr(plant, "system", None)
    chains = () if system is None else system.extension_integrators
    names, states = tuple(plant.measurement_names), tuple(plant.state_names)
    missing = [states[k] for k, _, _ in chains if states[k] not in names]
    if missing:
        wanted = [states[k] for k, _, _ in chains]
        raise ValueError(
            f"{where}: the dynamic extension's integrators {wanted} are the controller's own states, known "
            f"exactly, so the plant must measure them: compile the extended system with "
            f"measured_states={wanted} (this one measures {list(names)})")
    return chains, [names.index(states[k]) for k, _, _ in chains]


def sampled_integrators(plant, sample_time: float, initial, where: str = "to_step"):
    """A plant's dynamic-extension integrators sampled at `sample_time` as the C++ arithmetic
    runs them (``_core.InputIntegrators``: A, B, C, D of :func:`pi_robust.design.input_integrators`,
    their measurement positions, starting at `initial`); for a plant with none, the identity of
    its inputs. ValueError (from `where`) naming measured_states where one is not measured."""
    chains, positions = _extension_measurements(plant, where)
    return _integrators(plant, chains, positions, sample_time, initial)


def _integrators(plant, chains, positions, sample_time: float, initial):
    """sampled_integrators for the integrators `chains` at `positions` (_extension_measurements)."""
    n_in = len(plant.input_names)
    if not chains:
        return _core.InputIntegrators(n_in)
    A, B, C, D = design.input_integrators([(j, order) for _, j, order in chains], n_in, sample_time)
    return _core.InputIntegrators(A, B, C, D, list(positions), np.asarray(initial, dtype=float))


def design_checksum(tokens) -> int:
    """The checksum of a design file's entries after its header: the CRC-32 (zlib's, as
    ``pi_robust::design_crc32``) of their whitespace-separated tokens joined by single spaces."""
    return zlib.crc32(" ".join(tokens).encode("utf-8"))


def design_checksum_line(lines) -> str:
    """The ``checksum 1 <crc>`` entry that follows the header, for the entries `lines` after it."""
    return f"checksum 1 {design_checksum(' '.join(lines).split())}"


def design_line(key: str, values) -> str:
    """One vector entry of a design file: ``<key> <count> <values...>`` (exact reprs; inf allowed)."""
    values = np.asarray(values, dtype=float).ravel()
    return f"{key} {values.size} " + " ".join(repr(float(v)) for v in values)


def monitor_lines(settings: monitoring.MonitorSettings) -> list:
    """The design-file lines of an online monitor (format version 3, with a notch stage 4; see
    design_io.hpp)."""
    lines = [f"monitor {settings.kind}", design_line("monitor_mean", settings.mean),
             design_line("monitor_scale", settings.scale), design_line("monitor_threshold", settings.threshold),
             design_line("monitor_drift", [settings.drift]), design_line("monitor_window", [settings.window]),
             design_line("monitor_start_sample", [settings.start_sample])]
    if settings.has_notch or (settings.has_baseline and np.any(settings.notch_frequencies != 0)):
        lines += [design_line("monitor_notch_frequencies", settings.notch_frequencies),
                  design_line("monitor_notch_quality", [settings.notch_quality])]
    if settings.has_baseline:
        lines.append(design_line("monitor_baseline_samples", [settings.baseline_samples]))
        if settings.baseline_memory > 0:
            lines.append(design_line("monitor_baseline_memory", [settings.baseline_memory]))
    return lines


def load_design(path) -> dict:
    """Read a design file written by :meth:`IoLinearizingController.export_design`.

    Returns a dict with ``version``, ``model``, ``observer``, ``sample_time`` and one float array
    per vector entry (``observer_gains``, ``feedback_gains``, ``reference``, ``phi`` reshaped to
    a square matrix, ``gv``, ``gy``, ``parameters``, ...). Raises FileNotFoundError for a missing
    file and ValueError for a malformed one, one written by a newer pi_robust, or one whose
    ``checksum`` entry (written after the header since 2026-12-25) does not match what follows it:
    cut short or changed (a file without the entry is read unchecked, as before).
    """
    from pathlib import Path

    tokens = Path(path_like(path, "path")).read_text().split()
    if len(tokens) < 2 or tokens[0] != "pi_robust-design":
        raise ValueError(f"{path}: not a pi_robust design file")
    try:
        version = int(tokens[1])
    except ValueError:
        raise ValueError(f"{path}: bad format version {tokens[1]!r}") from None
    if version > DESIGN_FORMAT_VERSION:
        raise ValueError(f"{path}: format version {version} was written by a newer pi_robust "
                         f"(this one reads up to {DESIGN_FORMAT_VERSION})")
    out: dict = {"version": version}
    i = 2
    if len(tokens) > 2 and tokens[2] == "checksum":  # written since 2026-12-25: a cut or changed file is refused
        if len(tokens) < 5 or tokens[3] != "1":
            raise ValueError(f"{path}: 'checksum' must hold one value")
        try:
            want = float(tokens[4])
        except ValueError:
            want = None
        if want != design_checksum(tokens[5:]):
            raise ValueError(f"{path}: its contents do not match its checksum: the file was cut short or changed after "
                             f"it was written (export it again; to load a file edited by hand, delete its checksum line)")
        i = 5
    try:
        while i < len(tokens):
            key = tokens[i]
            if key in ("model", "observer", "observer_form", "monitor"):
                out[key] = tokens[i + 1]
                i += 2
            elif key == "sample_time":
                out[key] = float(tokens[i + 1])
                i += 2
            else:
                n = int(tokens[i + 1])
                out[key] = np.array([float(v) for v in tokens[i + 2:i + 2 + n]])
                if out[key].size != n:
                    raise ValueError(f"{path}: {key!r} has fewer than {n} values")
                i += 2 + n
    except (IndexError, ValueError) as exc:
        raise ValueError(f"{path}: malformed design file ({exc})") from None
    if "phi" in out:
        nz = int(round(np.sqrt(out["phi"].size)))
        out["phi"] = out["phi"].reshape(nz, nz)
    return out

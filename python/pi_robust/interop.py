"""python-control interop: plants and controllers as ``control.NonlinearIOSystem``, linearizations
as ``control.StateSpace``.

Needs the optional extra ``control`` (``pip install "pi_robust[control]"``); without python-control
every function raises an ImportError that says so.  The systems' signal names match, so that

.. code-block:: python

    import control
    from pi_robust import interop

    plant_sys = interop.plant_nlsys(plant, disturbance=[pr.Constant(5), pr.Sine(10, 5), pr.Sine(20, 10)])
    ctrl_sys = interop.controller_nlsys(ctrl)
    loop = control.interconnect([plant_sys, ctrl_sys], inplist=[], outlist=plant_sys.output_labels)
    resp = control.input_output_response(loop, t, initial_state=interop.initial_state(plant, ctrl))

connects them by name (the controller reads the plant's measurement signals and drives the
plant's inputs) and reproduces the continuous loop of :func:`pi_robust.simulate` (no
``sample_time``): state ``[x; z]``, ``u = law(y, z)``, ``x' = f(x, u, d(t))``,
``z' = observer_derivative(y, z)`` with ``y`` the measured signals.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Optional

import numpy as np

from ._validation import real_array

__all__ = ["plant_nlsys", "controller_nlsys", "initial_state", "statespace"]

_EXTRA_HINT = 'pi_robust.interop needs python-control: pip install "pi_robust[control]" (or pip install control)'


def _control():
    try:
        import control
    except ImportError as exc:
        raise ImportError(_EXTRA_HINT) from exc
    return control


def _measure(plant: Any, x: Any) -> np.ndarray:
    """The measured signals y of state x (what the controller reads)."""
    if hasattr(plant, "measure"):
        return np.asarray(plant.measure(x), dtype=float)
    return np.asarray(x, dtype=float)[: plant.n_measurements]


def _output(plant: Any, x: Any) -> np.ndarray:
    """The controlled outputs of state x."""
    if hasattr(plant, "output"):
        return np.asarray(plant.output(x), dtype=float)
    return np.asarray(x, dtype=float)[list(plant.output_coordinates)]


def _measurement_names(plant: Any) -> list:
    names = getattr(plant, "measurement_names", None)
    if names is None:
        names = list(plant.state_names)[: plant.n_measurements]
    return [str(n) for n in names]


def _check_plant(plant: Any, name: str = "plant") -> None:
    needed = ("dynamics", "state_names", "input_names", "disturbance_names", "n_states", "n_inputs",
              "n_disturbances", "n_measurements")
    missing = [a for a in needed if not hasattr(plant, a)]
    if missing:
        raise TypeError(f"{name} must be a pi_robust model (ThreeMassChain or a compiled model), got "
                        f"{type(plant).__name__} without {', '.join(missing)}")


def _check_name(name: Any, what: str) -> Optional[str]:
    if name is not None and not isinstance(name, str):
        raise TypeError(f"{what} must be a str or None, got {name!r} of type {type(name).__name__}")
    return name


def plant_nlsys(plant: Any, disturbance: Any = None, *, name: Optional[str] = "plant"):
    """The plant as a python-control nonlinear input/output system.

    Parameters
    ----------
    plant : model
        A pi_robust model (:class:`pi_robust.ThreeMassChain` or a compiled model).
    disturbance : sequence of Signal or float, optional
        One signal per disturbance channel, evaluated inside the system at its time argument
        (as :func:`pi_robust.simulate` does).  If omitted, the disturbances are exogenous inputs
        of the system, after the plant's inputs and named by ``plant.disturbance_names``.
    name : str or None, default "plant"
        The system's name (None: python-control's generic ``sys[k]``).

    Returns
    -------
    control.NonlinearIOSystem
        States ``plant.state_names``, inputs ``plant.input_names`` (then the disturbance names
        when `disturbance` is None), outputs the measured signals (``plant.measurement_names``;
        the displacements x1, x2, x3 for the three-mass chain).  Its update function is
        ``plant.dynamics(x, u, d(t))`` (the C++ model).

    Raises
    ------
    ImportError
        If python-control is not installed (the message names the extra to install).
    TypeError, ValueError
        If `plant` is not a model, `disturbance` does not hold one signal or number per channel,
        or `name` is not a str.
    """
    control = _control()
    _check_plant(plant)
    name = _check_name(name, "name")
    from .signals import as_signals

    nu, nd = plant.n_inputs, plant.n_disturbances
    inputs = [str(n) for n in plant.input_names]
    if disturbance is None:
        inputs += [str(n) for n in plant.disturbance_names]

        def updfcn(t, x, u, params):
            u = np.asarray(u, dtype=float)
            return np.asarray(plant.dynamics(np.asarray(x, dtype=float), u[:nu], u[nu:nu + nd]), dtype=float)
    else:
        signals = as_signals(disturbance, nd, "disturbance")

        def updfcn(t, x, u, params):
            d = np.array([s(float(t)) for s in signals], dtype=float)
            return np.asarray(plant.dynamics(np.asarray(x, dtype=float), np.asarray(u, dtype=float)[:nu], d),
                              dtype=float)

    def outfcn(t, x, u, params):
        return _measure(plant, x)

    return control.nlsys(updfcn, outfcn, inputs=inputs, outputs=_measurement_names(plant),
                         states=[str(n) for n in plant.state_names], name=name)


def _check_controller(controller: Any):
    if not hasattr(controller, "to_core") or not hasattr(controller, "plant"):
        raise TypeError(f"controller must be a pi_robust.IoLinearizingController, got {type(controller).__name__}")
    refs = controller.reference_signals() if hasattr(controller, "reference_signals") else None
    if refs is not None:
        raise ValueError("controller must have constant references without reference_shaper for "
                         "controller_nlsys (the C++ law reads its own constants); got time-varying references")


def controller_nlsys(controller: Any, *, name: Optional[str] = "controller"):
    """The controller (observers and linearizing law) as a python-control nonlinear I/O system.

    Parameters
    ----------
    controller : IoLinearizingController
        A design with constant references (no `reference_shaper`, no reference signals): the
        C++ law evaluates them itself.
    name : str or None, default "controller"
        The system's name.

    Returns
    -------
    control.NonlinearIOSystem
        Inputs the plant's measured signals (``plant.measurement_names``), outputs the plant's
        inputs (``plant.input_names``), states the observer states ``z1 ... zNZ`` (output
        chains in output order, then the extra velocity observers, as in ``SimulationResult.z``).
        Update ``z' = core.observer_derivative(y, z)``, output ``u = core.law(y, z)["u"]`` of
        the continuous-time C++ controller (``controller.to_core()``).

        For a design of a dynamic extension (``ControlAffineSystem.dynamic_extension``, compiled
        with its integrators measured) the integrators are the controller's: it connects to the
        plant as written. Inputs the plant's measurements without the integrators (the
        quadrotor's X, Y, Z, psi), outputs the plant's inputs (the thrust ``T`` and the torques,
        as :class:`~pi_robust.SampledStep` names them), states ``z1 ... zNZ`` and then the
        integrators (``T``, ``T_d1``): the law sees the measurements with the integrators
        inserted, each integrator's derivative is the next one (the last: the law's extended
        input), a delayed input is its chain's first integrator, the others the law's output.

    Raises
    ------
    ImportError
        If python-control is not installed (the message names the extra to install).
    TypeError
        If `controller` is not an IoLinearizingController or `name` is not a str.
    ValueError
        If the controller tracks time-varying or shaped references.
    """
    control = _control()
    _check_controller(controller)
    name = _check_name(name, "name")
    core = controller.to_core()
    plant = controller.plant
    nz = int(core.NZ)
    extension = _extension(controller)
    if extension is not None:
        return _extended_controller(control, core, plant, extension, name)

    def updfcn(t, z, y, params):
        return np.asarray(core.observer_derivative(np.asarray(y, dtype=float), np.asarray(z, dtype=float)),
                          dtype=float)

    def outfcn(t, z, y, params):
        return np.asarray(core.law(np.asarray(y, dtype=float), np.asarray(z, dtype=float))["u"], dtype=float)

    return control.nlsys(updfcn, outfcn, inputs=_measurement_names(plant),
                         outputs=[str(n) for n in plant.input_names],
                         states=[f"z{i + 1}" for i in range(nz)], name=name)


def _extension(controller: Any):
    """A dynamic extension's integrators of the controller's model and their measurement
    positions (the controller's own check: a ValueError naming measured_states where one is not
    measured), or None for any other plant."""
    chains, positions = controller._extension_layout("controller_nlsys")
    return (chains, positions) if chains else None


def _extended_controller(control, core, plant, extension, name):
    """controller_nlsys of a dynamic extension's design: the integrators inside (see there), in
    their continuous form (:func:`pi_robust.design.integrator_chains`)."""
    from .design import integrator_chains

    chains, positions = extension
    nz, names, states = int(core.NZ), list(plant.measurement_names), list(plant.state_names)
    plant_rows = [i for i in range(len(names)) if i not in positions]
    a, b, c, d = integrator_chains([(j, order) for _, j, order in chains], len(plant.input_names))
    outputs = list(plant.input_names)
    for k, j, order in chains:
        if order == 0:
            outputs[j] = states[k]  # a delayed input's own name, as SampledStep names it

    def law(q, y):
        """(v, y_ext): the law's extended input at the measurements with the integrators inserted."""
        y_ext = np.empty(len(names))
        y_ext[plant_rows] = y
        y_ext[positions] = q[nz:]
        return np.asarray(core.law(y_ext, q[:nz])["u"], dtype=float), y_ext

    def updfcn(t, q, y, params):
        q = np.asarray(q, dtype=float)
        v, y_ext = law(q, np.asarray(y, dtype=float))
        return np.concatenate([np.asarray(core.observer_derivative(y_ext, q[:nz]), dtype=float), a @ q[nz:] + b @ v])

    def outfcn(t, q, y, params):
        q = np.asarray(q, dtype=float)
        return c @ q[nz:] + d @ law(q, np.asarray(y, dtype=float))[0]

    return control.nlsys(updfcn, outfcn, inputs=[str(names[i]) for i in plant_rows], outputs=[str(n) for n in outputs],
                         states=[f"z{i + 1}" for i in range(nz)] + [str(states[k]) for k, _, _ in chains], name=name)


def initial_state(plant: Any, controller: Any, x0: Any = None) -> np.ndarray:
    """The initial state ``[x0; z0]`` of the interconnection ``[plant_sys, ctrl_sys]``.

    Parameters
    ----------
    plant : model
        The true plant.
    controller : IoLinearizingController
        The design.
    x0 : array_like, optional
        Initial plant state, default zeros (as in :func:`pi_robust.simulate`).

    Returns
    -------
    numpy.ndarray
        ``x0`` followed by the observers' initial state ``z0 = initial_observer_state(y(x0))``
        (at rest at the measured displacements), as :func:`pi_robust.simulate` starts. For a
        dynamic extension's design (`plant` the extended model, `x0` its state) the plant as
        written is connected: ``x0`` without the integrators, ``z0``, then the integrators' values
        in `x0` (the controller's states, :func:`controller_nlsys`).

    Raises
    ------
    TypeError, ValueError
        If `plant` or `controller` is not one, or `x0` is not a finite vector of
        ``plant.n_states`` entries.
    """
    from ._validation import vector

    _check_plant(plant)
    if not hasattr(controller, "to_core"):
        raise TypeError(f"controller must be a pi_robust.IoLinearizingController, got {type(controller).__name__}")
    x0 = np.zeros(plant.n_states) if x0 is None else vector(x0, "x0", plant.n_states)
    z0 = np.asarray(controller.to_core().initial_observer_state(_measure(plant, x0)), dtype=float)
    extension = _extension(controller)
    if extension is None:
        return np.concatenate([x0, z0])
    integrators = [k for k, _, _ in extension[0]]
    return np.concatenate([np.delete(x0, integrators), z0, x0[integrators]])


def _matrix(value: Any, name: str) -> np.ndarray:
    arr = real_array(value, name)
    if arr.ndim == 1 and name != "A":  # a single row or column is ambiguous; only 2-D accepted
        raise ValueError(f"{name} must be a 2-D array, got an array of shape {arr.shape}")
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array, got an array of shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return np.array(arr, dtype=float)


def statespace(linearization: Any, *, name: Optional[str] = None):
    """A linearization as a python-control ``StateSpace``.

    Parameters
    ----------
    linearization : tuple or object
        ``(A, B, C, D)``, or an object with the attribute ``A`` and optionally ``B``, ``C``,
        ``D`` (the linearizations of :mod:`pi_robust.analysis`).  A missing ``B`` means no input,
        a missing ``C`` the states as outputs (identity), a missing ``D`` zeros.  Names are taken
        from the attributes ``state_names``, ``input_names`` and ``output_names`` when present,
        and a ``sample_time`` that is not None makes the system discrete-time with that step.
    name : str, optional
        The system's name.

    Returns
    -------
    control.StateSpace

    Raises
    ------
    ImportError
        If python-control is not installed (the message names the extra to install).
    TypeError
        If `linearization` is neither a 4-tuple nor has an attribute ``A``, or a matrix is not
        real.
    ValueError
        If a matrix is not 2-D and finite, or the shapes do not fit together (A n x n, B n x m,
        C p x n, D p x m).
    """
    control = _control()
    name = _check_name(name, "name")
    if isinstance(linearization, Sequence) and not isinstance(linearization, (str, bytes)):
        if len(linearization) != 4:
            raise ValueError(f"linearization must be (A, B, C, D), got a sequence of {len(linearization)} items")
        A, B, C, D = linearization
        labels: dict = {}
        dt = 0
    elif hasattr(linearization, "A"):
        A = linearization.A
        B, C, D = (getattr(linearization, k, None) for k in ("B", "C", "D"))
        labels = {key: list(getattr(linearization, attr)) for key, attr in
                  (("states", "state_names"), ("inputs", "input_names"), ("outputs", "output_names"))
                  if getattr(linearization, attr, None) is not None}
        ts = getattr(linearization, "sample_time", None)
        dt = 0 if ts is None else float(ts)
    else:
        raise TypeError(f"linearization must be (A, B, C, D) or an object with an attribute A, got "
                        f"{type(linearization).__name__}")
    A = _matrix(A, "A")
    n = A.shape[0]
    if A.shape != (n, n):
        raise ValueError(f"A must be square, got shape {A.shape}")
    B = np.zeros((n, 0)) if B is None else _matrix(B, "B")
    if B.shape[0] != n:
        raise ValueError(f"B must have {n} rows (as A), got shape {B.shape}")
    C = np.eye(n) if C is None else _matrix(C, "C")
    if C.shape[1] != n:
        raise ValueError(f"C must have {n} columns (as A), got shape {C.shape}")
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else _matrix(D, "D")
    if D.shape != (C.shape[0], B.shape[1]):
        raise ValueError(f"D must have shape {(C.shape[0], B.shape[1])} (rows of C, columns of B), got {D.shape}")
    if "outputs" not in labels and "states" in labels and C.shape[0] == n and np.array_equal(C, np.eye(n)):
        labels["outputs"] = list(labels["states"])
    for key, count in (("states", n), ("inputs", B.shape[1]), ("outputs", C.shape[0])):
        if key in labels and len(labels[key]) != count:
            del labels[key]  # names that do not fit the matrices: python-control's defaults
    kwargs = {k: [str(s) for s in v] for k, v in labels.items()}
    if name is not None:
        kwargs["name"] = name
    return control.ss(A, B, C, D, dt, **kwargs)

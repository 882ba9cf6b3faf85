"""The paper's scenario (section 5): the three-mass chain under d1 = 5, d2 = 10 sin 5t,
d3 = 20 sin 10t, tracking x1 -> 0.25 and x3 -> 0.3 from rest."""

from __future__ import annotations

from types import MappingProxyType

from .controller import IoLinearizingController
from .models import ThreeMassChain
from .signals import Constant, Sine
from .simulate import simulate

__all__ = ["PAPER", "paper_controller", "paper_example"]

#: The documented defaults of :func:`paper_example`. Gains, references, disturbances and plant
#: are the paper's (eq. 23, 31, 32); the paper gives no observer weights, sample time or step,
#: so those are ours: observers with all poles at 500 rad/s (10x the fastest feedback pole), the
#: continuous-time loop of the paper integrated by RK4 at dt = 1e-4 s for 2 s.
PAPER = MappingProxyType(
    {
        "m": 0.5,
        "k": 217.0,
        "kp": 63.5,
        "feedback_poles": ((-10.0, -10.0), (-50.0,) * 4),
        "reference": (0.25, 0.3),
        "observer_bandwidth": 500.0,
        "t_final": 2.0,
        "dt": 1e-4,
        "sample_time": None,
        "record_every": 10,
    }
)


def paper_disturbance():
    """d1 = 5, d2 = 10 sin 5t, d3 = 20 sin 10t (section 5.1)."""
    return [Constant(5.0), Sine(10.0, 5.0), Sine(20.0, 10.0)]


def paper_controller(observer: str = "pi", **overrides) -> IoLinearizingController:
    """The paper's controller (eq. 26-32) with `observer` "pi" or "luenberger" (Fig. 3's classical
    comparison: same v1, v2 without the disturbance terms). `overrides` may replace m, k, kp (the
    nominal model), feedback_poles, reference, observer_bandwidth or give observer_gains or
    observer_form ("zoh", default, or "current": see IoLinearizingController)."""
    unknown = set(overrides) - {"m", "k", "kp", "feedback_poles", "reference", "observer_bandwidth", "observer_gains",
                                "observer_form"}
    if unknown:
        raise TypeError(f"paper_controller got unexpected overrides {sorted(unknown)}")
    p = {**PAPER, **overrides}
    bandwidth = None if "observer_gains" in overrides else p["observer_bandwidth"]
    return IoLinearizingController(
        ThreeMassChain(p["m"], p["k"], p["kp"]),
        p["feedback_poles"],
        observer=observer,
        observer_form=overrides.get("observer_form", "zoh"),
        observer_bandwidth=bandwidth,
        observer_gains=overrides.get("observer_gains"),
        reference=p["reference"],
    )


def paper_example(observer: str = "pi", **overrides):
    """Run the paper's scenario and return its :class:`~pi_robust.SimulationResult`.

    Parameters
    ----------
    observer : {"pi", "luenberger"}
        The proposed approach (PI-observers, disturbance rejection) or the classical IO
        linearization with Luenberger observers.
    **overrides
        Any key of :data:`PAPER` (m, k, kp of plant and nominal model, feedback_poles, reference,
        observer_bandwidth, t_final, dt, sample_time, record_every), plus ``observer_gains``,
        ``observer_form`` ("zoh" or "current"), ``input_delay`` (sampled mode), ``disturbance``
        (a list of three signals) and ``x0``.

    Examples
    --------
    >>> res = paper_example()
    >>> abs(res.tracking_error[:, res.t >= 1.0]).max() < 1e-3
    True
    """
    allowed = set(PAPER) | {"observer_gains", "observer_form", "input_delay", "disturbance", "x0"}
    unknown = set(overrides) - allowed
    if unknown:
        raise TypeError(f"paper_example got unexpected overrides {sorted(unknown)}; valid: {sorted(allowed)}")
    p = {**PAPER, **overrides}
    ctrl_keys = {"m", "k", "kp", "feedback_poles", "reference", "observer_bandwidth", "observer_gains", "observer_form"}
    controller = paper_controller(observer, **{k: v for k, v in overrides.items() if k in ctrl_keys})
    plant = ThreeMassChain(p["m"], p["k"], p["kp"])
    return simulate(
        plant,
        controller,
        t_final=p["t_final"],
        dt=p["dt"],
        sample_time=p["sample_time"],
        disturbance=p.get("disturbance", paper_disturbance()),
        x0=p.get("x0"),
        record_every=p["record_every"],
        input_delay=p.get("input_delay"),
    )

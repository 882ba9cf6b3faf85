"""Figures in the style of the paper, with matplotlib's object-oriented API.

Every function builds on a :class:`matplotlib.figure.Figure` made directly
(never through :mod:`matplotlib.pyplot`), so it works headless, needs no
particular backend and leaves pyplot's global state alone.  Save the
returned figure with ``fig.savefig("name.png")``.

- :func:`plot_outputs`: controlled outputs of one run against their
  references on one Axes (what :meth:`SimulationResult.plot` draws);
- :func:`plot_tracking`: controlled outputs of one or more runs against the
  reference (analogue of the paper's Fig. 3);
- :func:`plot_disturbances`: true disturbances against their estimates
  (analogue of Fig. 4);
- :func:`plot_estimation`: true against reconstructed states (by default
  the velocities).

The functions accept any object with the attributes of
:class:`pi_robust.result.SimulationResult` (``t``, ``output``,
``reference``, ``d``, ``d_hat``, ``x``, ``x_hat``, ``info``).  Axes carry
the signals' names and units (:meth:`SimulationResult.units`; a signal
whose unit is unknown is labelled by its name alone) and time in seconds.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["plot_outputs", "plot_tracking", "plot_disturbances", "plot_estimation"]


def _check_result(obj: Any, name: str, fields: Sequence[str]) -> None:
    missing = [f for f in ("t", "info", *fields) if not hasattr(obj, f)]
    if missing:
        raise TypeError(
            f"{name} must be a SimulationResult, got {type(obj).__name__} "
            f"(missing attribute(s) {', '.join(missing)})"
        )
    if not isinstance(obj.info, Mapping):
        raise TypeError(f"{name}.info must be a dict, got {type(obj.info).__name__}")


def _names(result: Any, key: str, prefix: str, count: int) -> list[str]:
    names = result.info.get(key)
    if isinstance(names, (list, tuple)) and len(names) == count:
        return [str(n) for n in names]
    return [f"{prefix}{i + 1}" for i in range(count)]


def _units(result: Any, field: str, count: int) -> list[str]:
    units = getattr(result, "units", None)
    if callable(units):
        found = units(field)
        if len(found) == count:
            return list(found)
    return [""] * count


def _with_unit(text: str, unit: str) -> str:
    return f"{text} [{unit}]" if unit else text


def _common_unit(units: Sequence[str]) -> str:
    return units[0] if units and all(u == units[0] for u in units) else ""


#: How a run's observer kind (``info["observer"]``) is named in titles.
_OBSERVER_TITLES = {"pi": "PI-observers", "luenberger": "Luenberger observers"}


def _design(result: Any) -> str | None:
    """The design a run shows, for a title ("PI-observers"), or None when unknown."""
    observer = getattr(result, "info", {}).get("observer")
    return None if observer is None else _OBSERVER_TITLES.get(observer, str(observer))


def plot_outputs(result: Any, ax: Any = None) -> Any:
    """Controlled outputs of one run and their references, on one Axes.

    Parameters
    ----------
    result : SimulationResult
        The run to show.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into.  If omitted, a new figure is made with
        :func:`matplotlib.pyplot.subplots` (the caller closes it).

    Returns
    -------
    matplotlib.axes.Axes
        ``2 * ny`` lines: each output (solid) and its reference (dashed, same
        colour), a legend, ``t [s]`` on the x axis and ``output [unit]`` on
        the y axis (the unit when all outputs share one).

    Raises
    ------
    TypeError
        If `result` is not a result or `ax` is not a matplotlib Axes.
    """
    _check_result(result, "result", ("output", "reference"))
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots()
    else:
        from matplotlib.axes import Axes

        if not isinstance(ax, Axes):
            raise TypeError(f"ax must be a matplotlib Axes or None, got {type(ax).__name__}")
    ny = np.shape(result.output)[0]
    names = _names(result, "output_names", "output", ny)
    units = _units(result, "output", ny)
    for i, name in enumerate(names):
        (line,) = ax.plot(result.t, result.output[i], label=name)
        ax.plot(result.t, result.reference[i], linestyle="--", color=line.get_color(),
                label=f"{name} reference")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(_with_unit("output", _common_unit(units)))
    design = _design(result)
    if design is not None:
        ax.set_title(f"Tracking ({design})")
    if names:
        ax.legend()
    return ax


def _prepare_figure(fig: Any, nrows: int, height: float) -> tuple[Any, list[Any]]:
    from matplotlib.figure import Figure, FigureBase

    if fig is None:
        fig = Figure(figsize=(8.0, max(2.5, height * nrows)), layout="constrained")
    elif not isinstance(fig, FigureBase):
        raise TypeError(
            f"fig must be a matplotlib Figure (or SubFigure) or None, got {type(fig).__name__}"
        )
    elif fig.axes:
        raise ValueError(
            f"fig must be empty, got a figure that already has {len(fig.axes)} axes"
        )
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, list(axes)


def plot_tracking(results: Mapping[str, Any], *, fig: Any = None, title: str | None = None) -> Any:
    """Controlled outputs of one or more runs and their reference.

    Parameters
    ----------
    results : Mapping[str, SimulationResult]
        Label -> result, e.g. ``{"PI-observer": r1, "classical
        (Luenberger)": r2}``.  All results must have the same number of
        controlled outputs.
    fig : matplotlib.figure.Figure, optional
        An empty figure to draw into; by default a new one is made.
    title : str, optional
        The figure's title; default "Tracking: " and the labels.

    Returns
    -------
    matplotlib.figure.Figure
        One subplot per controlled output, holding one line per result plus
        one dashed black line for the reference (taken from the first
        result), a legend, ``t [s]`` on the bottom x axis and
        ``<output name> [<unit>]`` on each y axis (the name alone when the
        unit is unknown).

    Raises
    ------
    TypeError
        If ``results`` is not a mapping, a label is not a string or a value
        is not a result, or ``fig`` is not a Figure.
    ValueError
        If ``results`` is empty, the results disagree on the number of
        outputs, there is no output, or ``fig`` already has axes.
    """
    if not isinstance(results, Mapping):
        raise TypeError(
            "results must be a Mapping label -> SimulationResult, got "
            f"{type(results).__name__}"
        )
    if len(results) == 0:
        raise ValueError("results must hold at least one SimulationResult, got an empty mapping")
    items = list(results.items())
    for label, res in items:
        if not isinstance(label, str):
            raise TypeError(f"results: labels must be strings, got {label!r}")
        _check_result(res, f"results[{label!r}]", ("output", "reference"))
    first_label, first = items[0]
    ny = np.shape(first.output)[0]
    if ny == 0:
        raise ValueError(f"results[{first_label!r}] has no controlled output to plot")
    for label, res in items[1:]:
        if np.shape(res.output)[0] != ny:
            raise ValueError(
                f"results[{label!r}] has {np.shape(res.output)[0]} controlled outputs, "
                f"but results[{first_label!r}] has {ny}"
            )

    fig, axes = _prepare_figure(fig, ny, 2.5)
    names = _names(first, "output_names", "output", ny)
    units = _units(first, "output", ny)
    for i, ax in enumerate(axes):
        for label, res in items:
            ax.plot(res.t, res.output[i], label=label)
        ax.plot(first.t, first.reference[i], "k--", linewidth=1.0, label="reference")
        ax.set_ylabel(_with_unit(names[i], units[i]))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    axes[-1].set_xlabel("t [s]")
    if title is not None and not isinstance(title, str):
        raise TypeError(f"title must be a str or None, got {type(title).__name__}")
    fig.suptitle(title if title is not None else "Tracking: " + " vs ".join(label for label, _ in items))
    return fig


def plot_disturbances(result: Any, *, fig: Any = None, transient: float | None = None,
                      notes: Mapping[int, str] | None = None) -> Any:
    """True disturbances against their estimates.

    Parameters
    ----------
    result : SimulationResult
        The run to show.
    fig : matplotlib.figure.Figure, optional
        An empty figure to draw into; by default a new one is made.
    transient : float, optional
        Length [s] of the observers' start-up, shaded grey.  With it each
        y axis is scaled to the true disturbance over the whole run and the
        estimate after the start-up, so a start-up spike of the estimate
        (high-gain observers starting from rest) does not squash the rest;
        the clipped spike is said in the legend.  Default: autoscale.
    notes : mapping of int to str, optional
        Channel index -> a note written above that subplot (e.g. why an
        estimate is biased).

    Returns
    -------
    matplotlib.figure.Figure
        One subplot per disturbance channel, each with two lines: the true
        ``d`` (solid) and the estimate ``d_hat`` (dashed), a legend, ``t
        [s]`` on the bottom x axis and the channel's name and unit on the y
        axis.

    Raises
    ------
    TypeError
        If ``result`` is not a result, ``fig`` is not a Figure, ``transient``
        is not a number or ``notes`` is not a mapping of int to str.
    ValueError
        If the result has no disturbance channel, ``fig`` has axes,
        ``transient`` is negative or leaves no sample, or a note's channel
        is out of range.
    """
    from ._validation import integer, real

    _check_result(result, "result", ("d", "d_hat"))
    nd = np.shape(result.d)[0]
    if nd == 0:
        raise ValueError("result has no disturbance channel to plot")
    t = np.asarray(result.t)
    if transient is not None:
        transient = real(transient, "transient", nonnegative=True)
        if not (t >= t[0] + transient).any():
            raise ValueError(f"transient={transient!r} leaves no sample (the run ends at t = {t[-1]:g} s)")
    checked_notes: dict[int, str] = {}
    if notes is not None:
        if not isinstance(notes, Mapping):
            raise TypeError(f"notes must be a mapping channel index -> str, got {type(notes).__name__}")
        for key, text in notes.items():
            k = integer(key, "notes: channel index", minimum=0, maximum=nd - 1)
            if not isinstance(text, str):
                raise TypeError(f"notes[{key!r}] must be a str, got {type(text).__name__}")
            checked_notes[k] = text
    fig, axes = _prepare_figure(fig, nd, 2.0)
    names = _names(result, "disturbance_names", "d", nd)
    units = _units(result, "d", nd)
    for i, ax in enumerate(axes):
        ax.plot(t, result.d[i], label=f"{names[i]} (true)")
        estimate_label = f"{names[i]} (estimated)"
        if transient is not None:
            after = t >= t[0] + transient
            values = np.concatenate([np.asarray(result.d[i]), np.asarray(result.d_hat[i])[after]])
            lo, hi = float(np.min(values)), float(np.max(values))
            pad = max(0.1 * (hi - lo), 0.1 * max(abs(lo), abs(hi)), 1e-12)
            if (np.asarray(result.d_hat[i]) < lo - pad).any() or (np.asarray(result.d_hat[i]) > hi + pad).any():
                estimate_label += ", start-up clipped"
            ax.set_ylim(lo - pad, hi + pad)
            if transient > 0:
                ax.axvspan(t[0], t[0] + transient, color="0.9", zorder=0,
                           label=f"observer start-up (0-{transient:g} s)")
        ax.plot(t, result.d_hat[i], "--", label=estimate_label)
        ax.set_ylabel(_with_unit(names[i], units[i]))
        ax.grid(True, alpha=0.3)
        # beside the axes, where it covers no curve
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", borderaxespad=0.0)
        if i in checked_notes:
            ax.set_title(checked_notes[i], fontsize="small", loc="left")
    axes[-1].set_xlabel("t [s]")
    design = _design(result)
    if design is not None:
        fig.suptitle(f"Disturbance estimation ({design})")
    return fig


def plot_estimation(
    result: Any, *, states: Sequence[int] | None = None, fig: Any = None
) -> Any:
    """True states against the controller's reconstruction.

    Parameters
    ----------
    result : SimulationResult
        The run to show.
    states : sequence of int, optional
        Indices of the states to show.  Default: the second half of the
        state vector, i.e. the velocities of a mechanical plant ordered
        (positions, velocities) such as the three-mass chain
        ``(x1, x2, x3, x1', x2', x3')``.
    fig : matplotlib.figure.Figure, optional
        An empty figure to draw into; by default a new one is made.

    Returns
    -------
    matplotlib.figure.Figure
        One subplot per selected state with two lines: ``x`` (solid) and
        ``x_hat`` (dashed), ``t [s]`` on the bottom x axis and the state's
        name and unit on each y axis.

    Raises
    ------
    TypeError
        If ``result`` is not a result, ``states`` holds a non-integer or
        ``fig`` is not a Figure.
    ValueError
        If no state is selected, an index is out of range, or ``fig`` has
        axes.
    """
    _check_result(result, "result", ("x", "x_hat"))
    nx = np.shape(result.x)[0]
    if states is None:
        indices = list(range(nx // 2, nx))
    else:
        if isinstance(states, (str, bytes)) or not isinstance(states, Sequence):
            raise TypeError(
                f"states must be a sequence of integers, got {type(states).__name__}"
            )
        indices = []
        for k, idx in enumerate(states):
            if isinstance(idx, (bool, np.bool_)) or not isinstance(idx, numbers.Integral):
                raise TypeError(f"states[{k}] must be an integer, got {idx!r}")
            if not 0 <= int(idx) < nx:
                raise ValueError(f"states[{k}] must be in [0, {nx}), got {int(idx)}")
            indices.append(int(idx))
    if not indices:
        raise ValueError("states selects no state to plot")
    fig, axes = _prepare_figure(fig, len(indices), 2.0)
    names = _names(result, "state_names", "x", nx)
    units = _units(result, "x", nx)
    for ax, i in zip(axes, indices):
        ax.plot(result.t, result.x[i], label=f"{names[i]} (true)")
        ax.plot(result.t, result.x_hat[i], "--", label=f"{names[i]} (estimated)")
        ax.set_ylabel(_with_unit(names[i], units[i]))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best")
    axes[-1].set_xlabel("t [s]")
    design = _design(result)
    if design is not None:
        fig.suptitle(f"State estimation ({design})")
    return fig

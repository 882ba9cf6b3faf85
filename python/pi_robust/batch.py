"""Many closed-loop runs: Monte-Carlo robustness studies in parallel C++ threads.

A :class:`Scenario` is one call of :func:`pi_robust.simulate` frozen into data: the true plant
(its parameters may differ from the controller's nominal model), the controller design, the
disturbance signals, the initial state and the sample time. :func:`simulate_batch` runs a list
of them on C++ threads with the GIL released (or as tasks on a ``dask.distributed`` cluster) and
returns a :class:`BatchResult`: a tidy table with one row per scenario whose metrics were
computed online during each run, so a study of many thousands of runs keeps no trajectory in
memory, and, on request, every run's :class:`~pi_robust.SimulationResult`.

Examples
--------
>>> import dataclasses
>>> import numpy as np
>>> import pi_robust as pr
>>> from pi_robust.batch import Scenario, simulate_batch
>>> rng = np.random.default_rng(0)
>>> base = Scenario(pr.ThreeMassChain(), pr.paper_controller("pi"),
...                 disturbance=[pr.Constant(5), pr.Sine(10, 5), pr.Sine(20, 10)])
>>> scenarios = [dataclasses.replace(base, plant=pr.ThreeMassChain(m=0.5 * f)) for f in rng.uniform(0.9, 1.1, 4)]
>>> out = simulate_batch(scenarios, t_final=1.5, dt=1e-4, settling_time=1.0, progress=False)
>>> len(out), bool(out.table["diverged"].any())
(4, False)
>>> bool((out.table["max_abs_tracking_error_x1"] < 1e-3).all())
True
"""

from __future__ import annotations

import functools
import math
import os
import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from . import _core
from . import faults as _faults
from . import loop as _loop
from ._validation import integer, multiple_of, real
from .controller import IoLinearizingController
from .result import SimulationResult

__all__ = ["BatchResult", "Scenario", "default_lane_width", "max_lane_width", "simulate_batch"]


@dataclass(frozen=True, eq=False, init=False)
class Scenario(_loop.Loop):
    """One closed-loop run of a batch: the arguments of :func:`pi_robust.simulate` as data.

    Parameters
    ----------
    plant : model
        The true system (e.g. :class:`pi_robust.ThreeMassChain` with perturbed m, k, kp), of the
        same model type as ``controller.plant``, whose parameters may differ (model error).
    controller : IoLinearizingController
        The design: observer kind, observer bandwidth or gains, feedback poles, reference and
        nominal model.
    disturbance : sequence of Signal or float, optional
        One signal per disturbance channel (:mod:`pi_robust.signals`); default none.
    x0 : array_like, optional
        Initial plant state; default zeros. The observers start at rest at the measured
        initial displacements, as in :func:`pi_robust.simulate`.
    sample_time : float, optional
        None (default) runs the controller in continuous time; a value runs the sampled-data loop
        with that period, which must be an integer multiple of the batch's ``dt`` (checked by
        :func:`simulate_batch`).
    label : str, optional
        A name for the scenario, copied to the table's ``label`` column.
    input_delay : float, optional
        Computation delay [s] of the sampled loop, as in :func:`pi_robust.simulate`: 0 <=
        input_delay <= sample_time, a multiple of the batch's ``dt`` (checked by
        :func:`simulate_batch`); needs `sample_time`.
    measurement_noise : float or array_like, optional
        Standard deviation of white Gaussian noise on each measured signal, as in
        :func:`pi_robust.simulate` (sampled mode only), reproducible through `noise_seed`.
    noise_seed : int, default 0
    dropouts : sequence of (start, end, channel), optional
        Sensor dropouts, as in :func:`pi_robust.simulate` (sampled mode only).
    faults : sequence of pi_robust.faults faults, optional
        Faults of the true loop (:mod:`pi_robust.faults`), as in :func:`pi_robust.simulate`;
        onset times are checked against the batch's ``t_final`` by :func:`simulate_batch`.
    monitor : pi_robust.fdi.Detector or pi_robust.monitoring.MonitorSettings, optional
        A calibrated fault detector run online in the sampled controller's step; the table gets
        ``alarm_time``, ``alarm_channel`` and ``alarm_samples``.

    Raises
    ------
    TypeError
        If `controller` is not an IoLinearizingController, `plant` is not of the controller's
        model type, or an argument has the wrong type (the message names it).
    ValueError
        Wrong number of disturbance signals, `x0` of the wrong length or not finite, a
        non-positive `sample_time`.

    Notes
    -----
    Frozen: fields hold validated, normalised values (`disturbance` a tuple of Signal, `x0` a
    read-only float array). Derive variants with :func:`dataclasses.replace`, which validates
    again. Scenarios pickle (so they can be sent to dask workers); compare by identity.
    """

    plant: Any
    controller: IoLinearizingController
    disturbance: tuple = field(default=None)
    x0: np.ndarray = field(default=None)
    sample_time: Optional[float] = None
    label: Optional[str] = None
    input_delay: float = 0.0
    measurement_noise: tuple = ()
    noise_seed: int = 0
    dropouts: tuple = ()
    faults: tuple = ()
    monitor: Any = None

    def __init__(self, plant, controller, *, disturbance=None, x0=None, sample_time=None, label=None,
                 input_delay=None, measurement_noise=None, noise_seed=0, dropouts=None, faults=None,
                 monitor=None) -> None:
        if label is not None and not isinstance(label, str):
            raise TypeError(f"Scenario: label must be a str or None, got {label!r} of type {type(label).__name__}")
        self._check(plant, controller, disturbance=disturbance, x0=x0, sample_time=sample_time,
                    input_delay=input_delay, measurement_noise=measurement_noise, noise_seed=noise_seed,
                    dropouts=dropouts, faults=faults, monitor=monitor, where="Scenario: ")
        object.__setattr__(self, "label", label)

    def __repr__(self) -> str:
        parts = [repr(self.plant), f"observer={self.controller.observer!r}"]
        if self.sample_time is not None:
            parts.append(f"sample_time={self.sample_time!r}")
        if self.input_delay:
            parts.append(f"input_delay={self.input_delay!r}")
        if self.faults:
            parts.append(f"faults={len(self.faults)}")
        if self.label is not None:
            parts.append(f"label={self.label!r}")
        return "Scenario(" + ", ".join(parts) + ")"


@dataclass(frozen=True, eq=False, repr=False)
class BatchResult:
    """The outcome of :func:`simulate_batch`: a table with one row per scenario, in order.

    Attributes
    ----------
    table : dict of str to numpy.ndarray
        Read-only columns of equal length (one entry per scenario):

        - ``index`` (int): the scenario's position in the input;
        - ``label`` (object: str or None), ``observer`` (str: "pi" or "luenberger");
        - the true plant's parameters, one column each (``m``, ``k``, ``kp`` for the
          three-mass chain);
        - ``sample_time`` (float; NaN for the continuous-time controller);
        - ``diverged`` (bool), ``failure_time`` (float, NaN unless diverged), ``steps`` (int,
          RK4 steps completed), ``message`` (str, empty unless diverged);
        - per controlled output ``<o>``, of the tracking error ``y - y_ref(t)`` (the reference
          the loop tracks, shaped or time-varying included): ``max_abs_tracking_error_<o>`` and
          ``rms_tracking_error_<o>`` over ``t >= settling_time``, ``final_tracking_error_<o>``
          (signed, at ``t_final``); per input ``<u>``: ``max_abs_input_<u>`` over the whole run.
          NaN for a diverged run;
        - when some scenario has a ``monitor``: ``alarm_time`` (float, the online monitor's first
          alarm, NaN if none), ``alarm_channel`` (object: the residual channel's name or None),
          ``alarm_samples`` (int, samples in alarm).
    results : list of SimulationResult or None
        Each run's trajectory when ``record_every`` was given, else None; None for a diverged
        run.
    info : dict
        The batch settings (t_final, dt, settling_time, record_every, max_abs_state); with
        monitors, ``info["monitor"]``: per run (rows) and residual channel (columns) the peak
        statistic and the residual moments (sum, sum of squares, count) the monitor saw.

    Notes
    -----
    The metrics are those of :meth:`SimulationResult.metrics` for a run recorded at every RK4
    step (``record_every=1``), computed online in C++ during the run.
    """

    table: Dict[str, np.ndarray]
    results: List[Optional[SimulationResult]]
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.table["index"])

    def __repr__(self) -> str:
        n = len(self)
        return (
            f"BatchResult({n} runs, {int(self.table['diverged'].sum())} diverged, "
            f"columns={list(self.table)})"
        )

    def to_pandas(self):
        """The table as a :class:`pandas.DataFrame` (one row per scenario).

        Raises
        ------
        ImportError
            If pandas is not installed (it is optional).
        """
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("BatchResult.to_pandas needs pandas, which is not installed: pip install pandas") from exc
        return pd.DataFrame({name: np.asarray(col) for name, col in self.table.items()})


# ---- the run of one homogeneous chunk (also the dask task) ----------------------------------


def _run_chunk(scenarios: Sequence[Scenario], settings: dict, threads: int, indices: Sequence[int]) -> dict:
    """Run scenarios of one model and observer type in one C++ call.

    Returns the C++ output (metric arrays, rows = runs) with ``"results"`` (SimulationResult or
    None per run) in place of the raw logs. Raises RuntimeError naming ``scenarios[indices[j]]``
    if a run raised inside C++. Module-level so that dask can ship it to workers.
    """
    plant = scenarios[0].plant
    module = getattr(plant, "_core_module", _core)
    if module is _core:  # the built-in model: its batch library is compiled when a batch first needs it
        from . import codegen  # here, not at the top: `import pi_robust` does not import sympy

        library = codegen.builtin_batch(scenarios[0].controller.observer)
        run = functools.partial(_core.simulate_batch_with, library)
    else:
        run = getattr(module, "simulate_batch", None)
    if run is None:
        raise TypeError(
            f"simulate_batch: the model {plant!r} has no compiled batch runner (its C++ side "
            f"{getattr(module, '__name__', module)!r} binds no simulate_batch)"
        )
    runs = [_loop.lower(s, settings["t_final"], settings["dt"], "Scenario: ") for s in scenarios]
    column = lambda field: [getattr(r, field) for r in runs]  # noqa: E731
    record_every = settings["record_every"]
    out = run(
        column("plant"), column("core"), column("disturbance"), column("reference_specs"), column("x0"),
        column("z0"), column("sample_every"), settings["t_final"], settings["dt"], settings["settling_time"],
        0 if record_every is None else record_every, settings["max_abs_state"], threads, column("delay_steps"),
        column("fault_specs"), column("plant_changes"), column("noise"), column("noise_seed"), column("dropouts"),
        settings.get("lanes", 0), column("integrators"),
    )
    for j, error in enumerate(out.pop("error")):
        if error:
            raise RuntimeError(f"simulate_batch: scenarios[{indices[j]}] failed inside the C++ core: {error}")
    logs = out.pop("logs")
    results = []
    for s, r, log in zip(scenarios, runs, logs):
        if log is None or log["diverged"]:
            results.append(None)
        else:
            info = _loop.run_info(s, r, log, dt=settings["dt"], t_final=settings["t_final"],
                                  record_every=settings["record_every"])
            results.append(_loop.result(log, info))
    out["results"] = results
    return out


# ---- progress ---------------------------------------------------------------------------------


class _Progress:
    """A one-line progress report on stderr, redrawn with a carriage return."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled = total, enabled
        self.start = time.monotonic()
        self.last = -1.0
        if enabled:
            self.update(0, 0, force=True)

    def update(self, done: int, diverged: int, *, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and done < self.total and now - self.last < 0.1:
            return
        self.last = now
        width = 30
        filled = int(width * done / self.total)
        elapsed = now - self.start
        eta = f", ~{elapsed * (self.total - done) / done:.0f} s left" if 0 < done < self.total else ""
        sys.stderr.write(
            f"\rsimulate_batch [{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} runs, "
            f"{diverged} diverged, {elapsed:.1f} s{eta}   "
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


# ---- the public entry point -------------------------------------------------------------------


def _optional_int(value, name: str) -> Optional[int]:
    return None if value is None else integer(value, name, minimum=1)


def _dask_client(client):
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise ImportError(
            "simulate_batch: client= needs dask.distributed, which is not installed: "
            "pip install 'dask[distributed]' (or the pi_robust[dask] extra)"
        ) from exc
    if not isinstance(client, Client):
        raise TypeError(f"client must be a dask.distributed.Client or None, got {type(client).__name__}")
    return client


def max_lane_width() -> int:
    """The widest lane group :func:`simulate_batch` can use on this CPU: 8 with AVX-512, 4 with
    AVX2, 2 otherwise (SSE2, NEON). The lane loops of each width are compiled for that
    instruction set and chosen at run time, so one installed package uses what the CPU has."""
    return int(_core.max_lane_width())


def default_lane_width() -> int:
    """The lane group :func:`simulate_batch` uses when `lanes` is not given: the widest this CPU
    has, :func:`max_lane_width` (8 with AVX-512, 4 with AVX2, 2 otherwise)."""
    return int(_core.default_lane_width())


def simulate_batch(
    scenarios: Iterable[Scenario],
    *,
    t_final: float,
    dt: float,
    settling_time: Optional[float] = None,
    record_every: Optional[int] = None,
    threads: Optional[int] = None,
    client=None,
    chunk_size: Optional[int] = None,
    progress: Optional[bool] = None,
    max_abs_state: float = 1e6,
    lanes: Optional[int] = None,
) -> BatchResult:
    """Simulate many closed loops in parallel C++ threads and tabulate their metrics.

    Every scenario runs the loop of :func:`pi_robust.simulate` (RK4 at `dt`, continuous or
    sampled controller), on C++ threads with the GIL released; metrics are accumulated online
    at every RK4 step. A diverged run is marked in the table (``diverged``, ``failure_time``,
    ``message``) and never affects the others. The table is bit-identical whatever `threads`,
    `chunk_size` or `client`.

    Parameters
    ----------
    scenarios : iterable of Scenario
        The runs, at least one. Model and observer types may be mixed: scenarios are grouped by
        type for the C++ calls and the rows come back in input order.
    t_final : float
        Simulated time [s] of every run, a positive integer multiple of `dt`.
    dt : float
        RK4 step [s].
    settling_time : float, optional
        Start [s] of the window ``t >= settling_time`` of the tracking-error metrics, in
        ``[0, t_final]``. Default None: half the run, ``t_final / 2``, as
        :meth:`SimulationResult.metrics` takes by default (1.0 for ``t_final=2.0``).
    record_every : int, optional
        None (default) keeps no trajectory (``results`` all None); an int records every run like
        ``simulate(..., record_every=record_every)`` and returns its SimulationResult. Costs one
        more pass of each run and the memory of every trajectory.
    threads : int, optional
        C++ threads of each local C++ call; default ``os.cpu_count()``. With `client`, the threads
        inside each dask task; default 1.
    client : dask.distributed.Client, optional
        Run chunks of scenarios as tasks on this cluster instead of locally. Scenarios are sent
        as plain Python objects (pickled); the C++ objects are built inside each task.
    chunk_size : int, optional
        Scenarios per C++ call (locally) or per task (dask). Default: locally all scenarios of a
        type in one call, or about 100 progress updates when the progress bar is shown (never
        fewer than 4 runs per thread); with dask, about 4 tasks per worker thread.
    progress : bool, optional
        Show a progress line on stderr, updated between chunks. Default None: only when stderr is
        a terminal.
    max_abs_state : float, default 1e6
        A plant state entry above this in magnitude counts as divergence.
    lanes : int, optional
        Runs stepped together, one per SIMD lane, for lane-capable models (the built-in
        ThreeMassChain and generated models whose expressions are arithmetic and elementary
        functions; ``plant.lane_capable``): None (default) :func:`default_lane_width` (the
        widest the CPU has: 8 with AVX-512, 4 with AVX2, 2 otherwise), 1 every run alone, or
        2, 4, 8 (capped at :func:`max_lane_width`). A generated model's batch library is compiled
        for the default width only and uses it for any value above 1. Scenarios with faults,
        and all of them when trajectories are kept, run alone. The table is the same whatever
        the value: each lane computes bit for bit what the run alone computes.

    Returns
    -------
    BatchResult
        ``info`` holds the settings, ``"lanes"`` (the width asked of the C++ batch) and
        ``"lane_width"`` (per scenario, the width of the lane group it was stepped in; 1: alone).

    Raises
    ------
    ValueError, TypeError
        For invalid arguments, named in the message (``scenarios[3]``, ``threads``, ...).
    ImportError
        If `client` is given but dask.distributed is not installed.
    RuntimeError
        If a run raised inside the C++ core (e.g. out of memory for its trajectory), naming the
        scenario.
    pi_robust.codegen.CompilationError
        If a batch library the scenarios need cannot be built (no C++ compiler, a model cache
        that cannot be written).

    Notes
    -----
    Every model's batch is a library of its own per observer kind, compiled into the model cache
    the first time a batch of that model and kind runs (with a progress line on stderr), then
    reused: a generated model's (:meth:`~pi_robust.codegen.CompiledModel.prepare_batch` builds
    it earlier) and the built-in ThreeMassChain's (:func:`pi_robust.codegen.builtin_batch`),
    which ``pip install`` does not compile.

    The metrics equal :meth:`SimulationResult.metrics` (with the same `settling_time`, or both
    defaults) of the run simulated with ``record_every=1``: the C++ metrics loop repeats the arithmetic of
    :func:`pi_robust.simulate` step for step (RMS values agree to rounding of the sum).

    Examples
    --------
    >>> import pi_robust as pr
    >>> from pi_robust.batch import Scenario, simulate_batch
    >>> runs = [Scenario(pr.ThreeMassChain(), pr.paper_controller(obs), disturbance=[5, 0, 0], label=obs)
    ...         for obs in ("pi", "luenberger")]
    >>> out = simulate_batch(runs, t_final=2.0, dt=1e-4, progress=False)
    >>> out.table["observer"].tolist(), out.table["max_abs_tracking_error_x1"].round(4).tolist()
    (['pi', 'luenberger'], [0.0001, 0.1057])
    """
    if isinstance(scenarios, (Scenario, str, bytes, Mapping)) or not isinstance(scenarios, Iterable):
        raise TypeError(f"scenarios must be an iterable of pi_robust.batch.Scenario, got {type(scenarios).__name__}")
    scenarios = list(scenarios)
    if not scenarios:
        raise ValueError("scenarios must hold at least one Scenario, got an empty sequence")
    for i, s in enumerate(scenarios):
        if not isinstance(s, Scenario):
            raise TypeError(f"scenarios[{i}] must be a pi_robust.batch.Scenario, got {type(s).__name__}")
    record_every = _optional_int(record_every, "record_every")
    # times checked as simulate does; the log-size limit only where trajectories are kept
    t_final, dt, _, _, _, _ = _loop.check_times(t_final, dt, None, record_every or 1, rows=64 if record_every else 0)
    for i, s in enumerate(scenarios):
        if s.sample_time is not None:
            multiple_of(s.sample_time, dt, f"scenarios[{i}].sample_time", "dt")
            _loop.delay_steps(s.input_delay, dt, 1 << 62, f"scenarios[{i}].input_delay")
        _faults.lower(s.faults, s.plant, t_final, f"scenarios[{i}].faults")
    settling_time = 0.5 * t_final if settling_time is None else real(settling_time, "settling_time",
                                                                      nonnegative=True)
    if settling_time > t_final:
        raise ValueError(f"settling_time must lie in [0, t_final = {t_final!r}], got {settling_time!r}")
    threads = _optional_int(threads, "threads")
    chunk_size = _optional_int(chunk_size, "chunk_size")
    max_abs_state = real(max_abs_state, "max_abs_state", positive=True)
    lanes = _optional_int(lanes, "lanes")
    if lanes is not None and lanes not in (1, 2, 4, 8):
        raise ValueError(f"lanes must be None (the default width), 1, 2, 4 or 8, got {lanes!r}")
    width = min(lanes, max_lane_width()) if lanes is not None else default_lane_width()
    if progress is not None and not isinstance(progress, (bool, np.bool_)):
        raise TypeError(f"progress must be True, False or None, got {progress!r}")
    show = bool(progress) if progress is not None else bool(getattr(sys.stderr, "isatty", lambda: False)())
    if client is not None:
        client = _dask_client(client)

    settings = {
        "t_final": t_final,
        "dt": dt,
        "settling_time": settling_time,
        "record_every": record_every,
        "max_abs_state": max_abs_state,
        "lanes": width,
    }
    n = len(scenarios)
    groups: Dict[tuple, List[int]] = {}
    for i, s in enumerate(scenarios):
        groups.setdefault((id(s.plant._core_module), s.controller.observer), []).append(i)

    if client is not None:
        task_threads = 1 if threads is None else threads
        if chunk_size is None:
            slots = max(1, sum(client.nthreads().values()))
            chunk_size = max(1, math.ceil(n / (4 * slots)))
    else:
        task_threads = (os.cpu_count() or 1) if threads is None else threads
        if chunk_size is None:
            chunk_size = max(4 * task_threads * width, math.ceil(n / 100)) if show else n
    chunks = [idx[j : j + chunk_size] for idx in groups.values() for j in range(0, len(idx), chunk_size)]

    outputs: List[Optional[dict]] = [None] * len(chunks)
    bar = _Progress(n, show)
    done = diverged = 0
    try:
        if client is None:
            for c, idx in enumerate(chunks):
                outputs[c] = _run_chunk([scenarios[i] for i in idx], settings, task_threads, idx)
                done += len(idx)
                diverged += int(outputs[c]["diverged"].sum())
                bar.update(done, diverged)
        else:
            from dask.distributed import as_completed

            futures = [
                client.submit(_run_chunk, [scenarios[i] for i in idx], settings, task_threads, idx, pure=False)
                for idx in chunks
            ]
            position = {f.key: c for c, f in enumerate(futures)}
            for future in as_completed(futures):
                c = position[future.key]
                outputs[c] = future.result()
                done += len(chunks[c])
                diverged += int(outputs[c]["diverged"].sum())
                bar.update(done, diverged)
    finally:
        bar.close()

    info = dict(settings)
    # per run: the width of the lane group it was stepped in (1: alone), in input order
    info["lane_width"] = np.ones(n, dtype=np.int64)
    for idx, out in zip(chunks, outputs):
        info["lane_width"][np.asarray(idx)] = out["lane_width"]
    if any(s.monitor is not None for s in scenarios):
        info["monitor"] = _monitor_data(n, chunks, outputs)
    return BatchResult(table=_table(scenarios, chunks, outputs), results=_results(n, chunks, outputs), info=info)


def _monitor_data(n: int, chunks, outputs) -> Dict[str, np.ndarray]:
    """The online monitors' raw figures per run (rows = runs): the statistics' peaks and the
    residual moments (what Detector.calibrate reads)."""
    keys = ("peak_statistic", "residual_sum", "residual_sum_squares", "residual_count")
    width = max(out[keys[0]].shape[1] for out in outputs)
    data = {k: np.full((n, width), np.nan) for k in keys}
    for idx, out in zip(chunks, outputs):
        for k in keys:
            data[k][np.asarray(idx), : out[k].shape[1]] = out[k]
    return data


def _results(n: int, chunks, outputs) -> List[Optional[SimulationResult]]:
    results: List[Optional[SimulationResult]] = [None] * n
    for idx, out in zip(chunks, outputs):
        for i, r in zip(idx, out["results"]):
            results[i] = r
    return results


def _table(scenarios: List[Scenario], chunks, outputs) -> Dict[str, np.ndarray]:
    n = len(scenarios)
    param_names: List[str] = []
    output_names: List[str] = []
    input_names: List[str] = []
    for s in scenarios:
        for name, names in ((s.plant.parameters, param_names), (s.plant.output_names, output_names),
                            (s.plant.input_names, input_names)):
            for key in name:
                if key not in names:
                    names.append(key)
    table: Dict[str, np.ndarray] = {
        "index": np.arange(n, dtype=np.int64),
        "label": np.empty(n, dtype=object),
        "observer": np.array([s.controller.observer for s in scenarios], dtype=str),
    }
    table["label"][:] = [s.label for s in scenarios]
    for p in param_names:
        table[p] = np.array([s.plant.parameters.get(p, np.nan) for s in scenarios], dtype=float)
    table["sample_time"] = np.array([np.nan if s.sample_time is None else s.sample_time for s in scenarios])
    table["diverged"] = np.zeros(n, dtype=bool)
    table["failure_time"] = np.full(n, np.nan)
    table["steps"] = np.zeros(n, dtype=np.int64)
    messages = [""] * n
    metric_columns = []
    for metric, names in (("max_abs_tracking_error", output_names), ("rms_tracking_error", output_names),
                          ("final_tracking_error", output_names), ("max_abs_input", input_names)):
        for name in names:
            table[f"{metric}_{name}"] = np.full(n, np.nan)
            metric_columns.append((metric, name))
    for idx, out in zip(chunks, outputs):
        rows = np.asarray(idx)
        plant = scenarios[idx[0]].plant
        table["diverged"][rows] = out["diverged"]
        table["failure_time"][rows] = out["failure_time"]
        table["steps"][rows] = out["steps"]
        for i, msg in zip(idx, out["message"]):
            messages[i] = msg
        for metric, name in metric_columns:
            names = plant.input_names if metric == "max_abs_input" else plant.output_names
            if name in names:
                table[f"{metric}_{name}"][rows] = out[metric][:, list(names).index(name)]
    table["message"] = np.array(messages, dtype=str)
    if any(s.monitor is not None for s in scenarios):
        table["alarm_time"] = np.full(n, np.nan)
        table["alarm_channel"] = np.empty(n, dtype=object)
        table["alarm_samples"] = np.zeros(n, dtype=np.int64)
        for idx, out in zip(chunks, outputs):
            for j, i in enumerate(idx):
                mon = scenarios[i].monitor_settings
                if mon is None:
                    continue
                table["alarm_time"][i] = out["alarm_time"][j]
                c = int(out["alarm_channel"][j])
                table["alarm_channel"][i] = mon.channel_names[c] if c >= 0 else None
                table["alarm_samples"][i] = out["alarm_samples"][j]
    # keep the documented column order: message right after steps
    order = ["index", "label", "observer", *param_names, "sample_time", "diverged", "failure_time", "steps", "message"]
    ordered = {k: table[k] for k in order}
    ordered.update({k: v for k, v in table.items() if k not in ordered})
    for col in ordered.values():
        col.setflags(write=False)
    return ordered

"""The outcome of one closed-loop simulation.

:class:`SimulationResult` holds every time series of a run as read-only
float64 arrays shaped ``(signals, times)``, the convention of
:func:`scipy.integrate.solve_ivp` and python-control's ``TimeResponseData``,
plus JSON-serialisable metadata.  It computes summary metrics, plots the
tracking behaviour and saves to / loads from a portable ``.npz`` file that
needs no pickle.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import iterable, real, real_array, write_atomic

__all__ = ["SimulationResult", "FORMAT_VERSION"]

#: Version of the ``.npz`` layout written by :meth:`SimulationResult.save`.
FORMAT_VERSION = 1

#: The array fields, in order: name -> (row-count symbol, description).
_ARRAY_FIELDS: dict[str, str] = {
    "x": "nx",
    "u": "nu",
    "y": "nq",
    "x_hat": "nx",
    "d": "nd",
    "d_hat": "nd",
    "z": "nz",
    "output": "ny",
    "reference": "ny",
}

#: Every array field, in order (t first).
_FIELDS = ("t", *_ARRAY_FIELDS)

#: info key holding names -> (field whose row count it must match, prefix).
_NAME_KEYS: dict[str, tuple[str, str]] = {
    "state_names": ("x", "x"),
    "input_names": ("u", "u"),
    "measurement_names": ("y", "y"),
    "output_names": ("output", "output"),
    "disturbance_names": ("d", "d"),
}


#: array field -> the info key of its signal names (z has none: its rows are z1, z2, ...).
_FIELD_NAMES: dict[str, str] = {
    "x": "state_names",
    "u": "input_names",
    "y": "measurement_names",
    "x_hat": "state_names",
    "d": "disturbance_names",
    "d_hat": "disturbance_names",
    "output": "output_names",
    "reference": "output_names",
}

#: array field -> the info key of its units, when a run records them (``info["units"]``).
_FIELD_UNITS: dict[str, str] = {
    "x": "x", "x_hat": "x", "u": "u", "y": "y", "d": "d", "d_hat": "d", "output": "output",
    "reference": "output", "z": "z",
}

#: Units of the models whose signals are known, by ``info["plant"]["type"]``.
_MODEL_UNITS: dict[str, dict[str, list[str]]] = {
    "ThreeMassChain": {
        "x": ["m", "m", "m", "m/s", "m/s", "m/s"],
        "u": ["N", "N"],
        "y": ["m", "m", "m"],
        "d": ["N", "N", "N"],
        "output": ["m", "m"],
    },
}


def _json_default(obj: Any) -> Any:
    """Make numpy scalars and arrays JSON-serialisable."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"object of type {type(obj).__name__} is not JSON-serialisable")


def _info_to_json(info: dict) -> str:
    try:
        return json.dumps(info, default=_json_default, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"SimulationResult: info must be JSON-serialisable: {exc}") from exc


def _as_float_array(name: str, value: Any) -> np.ndarray:
    arr = np.array(real_array(value, f"SimulationResult: {name}"), dtype=np.float64, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False, repr=False)
class SimulationResult:
    """Time series of one simulation, shaped ``(signals, times)``.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times in seconds, finite and strictly increasing, N >= 1.
    x : array_like, shape (nx, N)
        True plant state.
    u : array_like, shape (nu, N)
        Applied input.
    y : array_like, shape (nq, N)
        Measurements.
    x_hat : array_like, shape (nx, N)
        State as the controller reconstructs it.
    d : array_like, shape (nd, N)
        True disturbances.
    d_hat : array_like, shape (nd, N)
        Disturbance estimates, in the plant's original coordinates.
    z : array_like, shape (nz, N)
        Raw observer states.
    output : array_like, shape (ny, N)
        Controlled outputs.
    reference : array_like, shape (ny, N)
        References of the controlled outputs.
    info : dict, optional
        JSON-serialisable metadata, e.g. ``"observer"``, ``"dt"``,
        ``"sample_time"`` and the name lists ``"state_names"``,
        ``"input_names"``, ``"measurement_names"``, ``"output_names"``,
        ``"disturbance_names"``.  Missing name lists get generic names
        (``x1``, ``u1``, ``y1``, ``output1``, ``d1``, ...).

    Raises
    ------
    ValueError
        If shapes are inconsistent, ``t`` is not 1-D, finite and strictly
        increasing, or a name list in ``info`` has the wrong length; the
        message names the field.
    TypeError
        If a field is not a real array or ``info`` is not a JSON-serialisable
        dict.

    Notes
    -----
    All arrays are float64 copies with ``writeable=False``; the dataclass is
    frozen.  ``info`` is stored as a normalised copy (round-tripped through
    JSON, so tuples become lists and numpy scalars Python numbers), which
    makes :meth:`save` / :meth:`load` exact.  Instances compare by identity.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    x_hat: np.ndarray
    d: np.ndarray
    d_hat: np.ndarray
    z: np.ndarray
    output: np.ndarray
    reference: np.ndarray
    info: dict = field(default_factory=dict)

    # ------------------------------------------------------------------
    def __post_init__(self) -> None:
        t = _as_float_array("t", self.t)
        if t.ndim != 1:
            raise ValueError(f"SimulationResult: t must be 1-D, got shape {t.shape}")
        if t.size == 0:
            raise ValueError("SimulationResult: t must have at least 1 sample, got 0")
        if not np.isfinite(t).all():
            raise ValueError("SimulationResult: t must be finite")
        if t.size > 1 and not (np.diff(t) > 0).all():
            i = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise ValueError(
                "SimulationResult: t must be strictly increasing, got "
                f"t[{i}]={float(t[i])!r} followed by t[{i + 1}]={float(t[i + 1])!r}"
            )
        object.__setattr__(self, "t", t)
        n = t.size

        rows: dict[str, int] = {}
        for name, symbol in _ARRAY_FIELDS.items():
            arr = _as_float_array(name, getattr(self, name))
            if arr.ndim != 2:
                raise ValueError(
                    f"SimulationResult: {name} must be 2-D ({symbol}, N), "
                    f"got shape {arr.shape}"
                )
            if arr.shape[1] != n:
                raise ValueError(
                    f"SimulationResult: {name} must have len(t) = {n} columns, "
                    f"got shape {arr.shape}"
                )
            if symbol in rows and rows[symbol] != arr.shape[0]:
                other = next(k for k, s in _ARRAY_FIELDS.items() if s == symbol)
                raise ValueError(
                    f"SimulationResult: {name} must have as many rows as {other} "
                    f"({rows[symbol]}), got shape {arr.shape}"
                )
            rows.setdefault(symbol, arr.shape[0])
            object.__setattr__(self, name, arr)

        if not isinstance(self.info, dict):
            raise TypeError(
                f"SimulationResult: info must be a dict, got {type(self.info).__name__}"
            )
        info = json.loads(_info_to_json(self.info))
        for key, (fname, prefix) in _NAME_KEYS.items():
            count = getattr(self, fname).shape[0]
            if key not in info or info[key] is None:
                info[key] = [f"{prefix}{i + 1}" for i in range(count)]
                continue
            names = info[key]
            if not isinstance(names, list) or not all(isinstance(s, str) for s in names):
                raise TypeError(
                    f"SimulationResult: info[{key!r}] must be a list of strings, got {names!r}"
                )
            if len(names) != count:
                raise ValueError(
                    f"SimulationResult: info[{key!r}] must have {count} names "
                    f"(rows of {fname}), got {len(names)}"
                )
        object.__setattr__(self, "info", info)

    @classmethod
    def _from_core(cls, info, arrays) -> "SimulationResult":
        """A result from the arrays the C++ loop has just returned, without the checks and
        copies of the public constructor: they are fresh float64 arrays owned by nobody else,
        with the shapes of the layout by construction, already read-only (the binding clears
        their WRITEABLE flag). `info` (``simulate._run_info``) holds JSON types and every name
        list already; it may also be given as a function of no arguments that returns it, called
        on the first access of ``info`` (building the metadata was a third of the cost of a
        short simulation; its inputs must not change afterwards). Internal: the overhead of a
        short simulation was dominated by what the public constructor checks."""
        self = object.__new__(cls)
        fields = {name: arrays[name] for name in _FIELDS}  # `arrays`: any mapping, e.g. the C++ log
        if callable(info):
            fields["_info_builder"] = info
        else:
            fields["info"] = info
        self.__dict__.update(fields)  # what the frozen dataclass's __init__ would store
        return self

    def __getattr__(self, name: str):
        # Reached only for attributes not in the instance dict: `info` of a result whose metadata
        # is built on first access (_from_core).
        if name == "info":
            d = self.__dict__
            build = d.get("_info_builder")
            if build is not None:
                info = d.setdefault("info", build())
                d.pop("_info_builder", None)
                return info
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __getstate__(self) -> dict:
        # pickle and copy see the metadata itself, never the function that builds it
        return {name: getattr(self, name) for name in (*_FIELDS, "info")}

    # ------------------------------------------------------------------
    def __repr__(self) -> str:
        dims = ", ".join(
            f"{sym}={getattr(self, name).shape[0]}"
            for name, sym in _ARRAY_FIELDS.items()
            if name in ("x", "u", "y", "d", "z", "output")
        )
        observer = self.info.get("observer")
        extra = f", observer={observer!r}" if observer is not None else ""
        return (
            f"SimulationResult(N={self.t.size}, t=[{self.t[0]:g}, {self.t[-1]:g}], "
            f"{dims}{extra})"
        )

    # ------------------------------------------------------------------
    @staticmethod
    def _check_field(field: Any) -> str:
        if not isinstance(field, str):
            raise TypeError(f"field must be a str, one of {list(_ARRAY_FIELDS)}, got {field!r}")
        if field not in _ARRAY_FIELDS:
            raise ValueError(f"field must be one of {list(_ARRAY_FIELDS)}, got {field!r}")
        return field

    def names(self, field: str) -> list[str]:
        """The signal names of an array field's rows.

        Parameters
        ----------
        field : str
            One of ``"x"``, ``"u"``, ``"y"``, ``"x_hat"``, ``"d"``, ``"d_hat"``, ``"z"``,
            ``"output"``, ``"reference"``.

        Returns
        -------
        list of str
            From ``info`` (``x`` and ``x_hat`` share ``info["state_names"]``, ``d`` and ``d_hat``
            the disturbance names, ``output`` and ``reference`` the output names); the observer
            states are ``z1, z2, ...``.

        Raises
        ------
        TypeError, ValueError
            If `field` is not one of the array fields.
        """
        field = self._check_field(field)
        key = _FIELD_NAMES.get(field)
        if key is None:
            return [f"z{i + 1}" for i in range(self.z.shape[0])]
        return list(self.info[key])

    def units(self, field: str) -> list[str]:
        """The physical units of an array field's rows (``""`` where unknown).

        Parameters
        ----------
        field : str
            As for :meth:`names`.

        Returns
        -------
        list of str
            ``info["units"][key]`` when the run records units (a dict with the keys ``"x"``,
            ``"u"``, ``"y"``, ``"d"``, ``"output"``, ``"z"``, each a list of one unit per row;
            ``x_hat`` uses ``"x"``, ``d_hat`` ``"d"``, ``reference`` ``"output"``), else the
            units of a known model (the three-mass chain: m, m/s, N), else empty strings.

        Raises
        ------
        TypeError, ValueError
            If `field` is not one of the array fields.
        """
        field = self._check_field(field)
        rows = getattr(self, field).shape[0]
        key = _FIELD_UNITS[field]
        recorded = self.info.get("units")
        if isinstance(recorded, dict) and isinstance(recorded.get(key), list) and len(recorded[key]) == rows:
            return [str(u) for u in recorded[key]]
        plant = self.info.get("plant")
        model = plant.get("type") if isinstance(plant, dict) else None
        known = _MODEL_UNITS.get(model, {}).get(key)
        if known is not None and len(known) == rows:
            return list(known)
        return [""] * rows

    def labels(self, field: str) -> list[str]:
        """Axis and column labels of a field's rows: ``"name [unit]"`` (``"name"`` without a unit).

        Parameters
        ----------
        field : str
            As for :meth:`names`.

        Returns
        -------
        list of str
            ``x_hat``, ``d_hat`` rows are labelled ``"x1 estimate [m]"`` and so on, ``reference``
            rows ``"x1 reference [m]"``.

        Raises
        ------
        TypeError, ValueError
            If `field` is not one of the array fields.
        """
        field = self._check_field(field)
        suffix = {"x_hat": " estimate", "d_hat": " estimate", "reference": " reference"}.get(field, "")
        return [f"{n}{suffix} [{u}]" if u else f"{n}{suffix}"
                for n, u in zip(self.names(field), self.units(field))]

    def to_pandas(self, fields: Any = None) -> Any:
        """The time series as a :class:`pandas.DataFrame` indexed by time.

        Parameters
        ----------
        fields : sequence of str, optional
            Which array fields to include, in this order; default all of them
            (x, u, y, x_hat, d, d_hat, z, output, reference).

        Returns
        -------
        pandas.DataFrame
            One row per sample, index ``t`` (seconds, named ``"t"``), columns a two-level
            :class:`pandas.MultiIndex` ``(field, signal name)``, e.g. ``("x", "x1")`` or
            ``("d_hat", "d3")``; ``df["u"]`` is the frame of the inputs.  ``df.attrs["units"]``
            maps every column to its unit (``""`` where unknown) and ``df.attrs["info"]`` holds
            ``info``.  The values are a copy.

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install "pi_robust[pandas]"``).
        TypeError, ValueError
            If `fields` is not a sequence of field names, is empty, or names a field twice.
        """
        try:
            import pandas as pd
        except ImportError as exc:  # pragma: no cover - pandas is in the test extra
            raise ImportError(
                "SimulationResult.to_pandas needs pandas: pip install \"pi_robust[pandas]\"") from exc
        if fields is None:
            chosen = list(_ARRAY_FIELDS)
        else:
            chosen = [self._check_field(f) for f in iterable(fields, "fields", "field names (e.g. ['x', 'u'])")]
            if not chosen:
                raise ValueError(f"fields must name at least one field, of {list(_ARRAY_FIELDS)}, got {fields!r}; "
                                 "pass None for all of them")
            if len(set(chosen)) != len(chosen):
                raise ValueError(f"fields must name each field once, got {list(chosen)!r}")
        columns, blocks, units = [], [], {}
        for f in chosen:
            names = self.names(f)
            for name, unit in zip(names, self.units(f)):
                columns.append((f, name))
                units[(f, name)] = unit
            blocks.append(getattr(self, f))
        data = np.concatenate(blocks, axis=0).T if blocks else np.empty((self.t.size, 0))
        df = pd.DataFrame(
            np.array(data, dtype=float),
            index=pd.Index(np.array(self.t), name="t"),
            columns=pd.MultiIndex.from_tuples(columns, names=["field", "signal"]) if columns
            else pd.MultiIndex.from_tuples([], names=["field", "signal"]),
        )
        df.attrs["units"] = units
        df.attrs["info"] = json.loads(_info_to_json(self.info))
        return df

    # ------------------------------------------------------------------
    @property
    def tracking_error(self) -> np.ndarray:
        """numpy.ndarray, shape (ny, N): ``output - reference``."""
        return self.output - self.reference

    @property
    def state_estimation_error(self) -> np.ndarray:
        """numpy.ndarray, shape (nx, N): ``x_hat - x``."""
        return self.x_hat - self.x

    @property
    def disturbance_estimation_error(self) -> np.ndarray:
        """numpy.ndarray, shape (nd, N): ``d_hat - d``."""
        return self.d_hat - self.d

    def _extension(self) -> list:
        """The dynamic extension's integrators of the run's plant, [state, input, order] each
        (``info["extension_integrators"]``; empty for any other plant or an older file)."""
        return [tuple(int(v) for v in item) for item in (self.info.get("extension_integrators") or [])]

    @property
    def plant_inputs(self) -> np.ndarray:
        """numpy.ndarray, shape (nu, N): what the plant as written receives. For a plant compiled
        from a dynamic extension (a quadrotor, a unicycle) ``u`` is the extended input (the
        quadrotor's T'') and a delayed input is its chain's first state (T, a state of ``x``),
        an undelayed one ``u`` itself. In the sampled mode the integrators run in the controller
        and that state is the input the plant holds over the sample (the integrator's mean over
        it, as :class:`~pi_robust.SampledStep` returns it); in continuous time the integrators are
        states of the simulated plant (the same loop). For any other plant, ``u``. Names:
        :attr:`plant_input_names`."""
        out = np.array(self.u, dtype=float, copy=True)
        for state, j, order in self._extension():
            if order == 0:
                out[j] = self.x[state]
        return out

    @property
    def plant_input_names(self) -> list:
        """The names of :attr:`plant_inputs`: a delayed input's own (its integrator's state
        name, e.g. ``T``), the others the inputs' names."""
        names = self.names("u")
        states = self.names("x")
        for state, j, order in self._extension():
            if order == 0:
                names[j] = states[state]
        return names

    # ------------------------------------------------------------------
    def metrics(self, settling_time: float | None = None) -> dict[str, Any]:
        """Summary figures of merit, JSON-serialisable.

        Parameters
        ----------
        settling_time : float, optional
            Length of the initial transient to ignore, in seconds after
            ``t[0]``.  Default: half the run, ``(t[-1] - t[0]) / 2``.  The
            window is ``t >= t[0] + settling_time`` (to within a few ulps).

        Returns
        -------
        dict
            ``"settling_time"`` (float, the value used) and lists of floats,
            one entry per signal:

            - ``"max_abs_tracking_error"``, ``"rms_tracking_error"``: over
              the window, per controlled output;
            - ``"rms_state_estimation_error"``: ``x_hat - x`` over the
              window, per state;
            - ``"rms_disturbance_estimation_error"``: ``d_hat - d`` over the
              window, per disturbance channel;
            - ``"max_abs_input"``: over the whole run, per input;
            - ``"final_tracking_error"``: signed ``output - reference`` at
              the last sample, per output.

            RMS values are sample-based, ``sqrt(mean(e**2))`` over the
            window's samples (not time-weighted).

        Raises
        ------
        ValueError
            If ``settling_time`` is negative or not finite, or leaves no
            sample.
        TypeError
            If ``settling_time`` is not a real number.
        """
        t = self.t
        if settling_time is None:
            ts = float(0.5 * (t[-1] - t[0]))
        else:
            ts = real(settling_time, "metrics: settling_time", nonnegative=True)
        tol = 4 * np.finfo(float).eps * max(abs(t[0]), abs(t[-1]), ts, 1.0)
        window = t >= t[0] + ts - tol
        if not window.any():
            raise ValueError(
                f"metrics: settling_time={ts!r} leaves no samples "
                f"(the run lasts {float(t[-1] - t[0])!r} s)"
            )

        def rms(e: np.ndarray) -> list[float]:
            return np.sqrt(np.mean(e[:, window] ** 2, axis=1)).tolist()

        def max_abs(e: np.ndarray) -> list[float]:
            if e.shape[0] == 0:
                return []
            return np.max(np.abs(e), axis=1).tolist()

        err = self.tracking_error
        return {
            "settling_time": float(ts),
            "max_abs_tracking_error": max_abs(err[:, window]),
            "rms_tracking_error": rms(err),
            "rms_state_estimation_error": rms(self.state_estimation_error),
            "rms_disturbance_estimation_error": rms(self.disturbance_estimation_error),
            "max_abs_input": max_abs(self.u),
            "final_tracking_error": err[:, -1].tolist(),
        }

    # ------------------------------------------------------------------
    def plot(self, ax: Any = None, *, path: Any = None) -> Any:
        """Plot controlled outputs and their references versus time.

        The same as :func:`pi_robust.plotting.plot_outputs` ``(self, ax=ax)``, and with `path`
        the figure saved there (no display needed: ``res.plot(path="run.png")``).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into.  If omitted, a new figure is made with
            :func:`matplotlib.pyplot.subplots` (the caller closes it).
        path : str or os.PathLike, optional
            Save the figure there (the format from the suffix, e.g. ``.png``, ``.pdf``), written
            atomically.

        Returns
        -------
        matplotlib.axes.Axes
            The Axes, holding ``2 * ny`` lines: each output (solid) and its
            reference (dashed), labelled with ``info["output_names"]``, and
            the outputs' unit on the y axis when known.

        Notes
        -----
        Never calls ``plt.show()``.
        """
        from .plotting import plot_outputs

        if path is not None and not isinstance(path, (str, os.PathLike)):
            raise TypeError(f"path must be a str, an os.PathLike or None, got {type(path).__name__}")
        ax = plot_outputs(self, ax=ax)
        if path is not None:
            fmt = os.path.splitext(os.fspath(path))[1].lstrip(".").lower() or "png"
            write_atomic(path, lambda p: ax.figure.savefig(p, dpi=120, format=fmt), use_path=True)
        return ax

    # ------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> Path:
        """Write the result to a portable ``.npz`` file, atomically.

        Parameters
        ----------
        path : str or os.PathLike
            Destination, used exactly as given (no ``.npz`` is appended).
            An existing file is replaced.

        Returns
        -------
        pathlib.Path
            The path written.

        Notes
        -----
        The archive holds every array field under its own name, ``info`` as
        a JSON string (0-d unicode array) and an integer ``format_version``
        (:data:`FORMAT_VERSION`); it loads with ``allow_pickle=False``.  The
        data go to a temporary file in the same directory that is then
        renamed over ``path`` with :func:`os.replace`, so a crash never
        leaves a half-written file at ``path``.

        Raises
        ------
        TypeError
            If `path` is not a str or os.PathLike.
        FileNotFoundError
            If the directory of `path` does not exist (the message names `path`).
        """
        payload: dict[str, np.ndarray] = {"t": self.t}
        for name in _ARRAY_FIELDS:
            payload[name] = getattr(self, name)
        payload["info"] = np.array(_info_to_json(self.info))
        payload["format_version"] = np.array(FORMAT_VERSION, dtype=np.int64)

        return write_atomic(path, lambda fh: np.savez(fh, **payload))

    @classmethod
    def load(cls, path: str | os.PathLike) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            File to read (any name; no suffix is added).

        Returns
        -------
        SimulationResult

        Raises
        ------
        FileNotFoundError
            If ``path`` does not exist.
        ValueError
            If the file is not a SimulationResult archive, lacks a field,
            or was written by a newer pi_robust (``format_version`` greater
            than :data:`FORMAT_VERSION`).
        """
        p = Path(os.fspath(path))
        if not p.exists():
            raise FileNotFoundError(f"SimulationResult.load: no such file: {str(p)!r}")
        try:
            data = np.load(p, allow_pickle=False)
        except ValueError as exc:
            raise ValueError(
                f"SimulationResult.load: {str(p)!r} is not a SimulationResult .npz file ({exc})"
            ) from exc
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise ValueError(
                f"SimulationResult.load: {str(p)!r} is not a SimulationResult .npz file"
            )
        with data:
            files = set(data.files)
            if "format_version" not in files:
                raise ValueError(
                    f"SimulationResult.load: {str(p)!r} has no 'format_version' field; "
                    "not a SimulationResult file"
                )
            raw_version = data["format_version"]
            if raw_version.shape != () or raw_version.dtype.kind not in "iu":
                raise ValueError(
                    f"SimulationResult.load: {str(p)!r} has an invalid format_version "
                    f"{raw_version!r}"
                )
            version = int(raw_version)
            if version > FORMAT_VERSION:
                raise ValueError(
                    f"SimulationResult.load: {str(p)!r} was written by a newer pi_robust "
                    f"(format_version {version}, this version reads up to {FORMAT_VERSION})"
                )
            if version < 1:
                raise ValueError(
                    f"SimulationResult.load: {str(p)!r} has unsupported format_version {version}"
                )
            required = ["t", *_ARRAY_FIELDS, "info"]
            missing = [name for name in required if name not in files]
            if missing:
                raise ValueError(
                    f"SimulationResult.load: {str(p)!r} is missing field(s) {missing}"
                )
            arrays = {name: data[name] for name in ["t", *_ARRAY_FIELDS]}
            raw_info = data["info"]
        if raw_info.shape != () or raw_info.dtype.kind != "U":
            raise ValueError(
                f"SimulationResult.load: {str(p)!r} has an invalid info field (expected a JSON string)"
            )
        try:
            info = json.loads(str(raw_info[()]))
        except json.JSONDecodeError as exc:
            raise ValueError(
                f"SimulationResult.load: {str(p)!r} has an info field that is not valid JSON ({exc})"
            ) from exc
        if not isinstance(info, dict):
            raise ValueError(
                f"SimulationResult.load: {str(p)!r} has an info field that is not a JSON object"
            )
        return cls(**arrays, info=info)

    # ------------------------------------------------------------------
    def replace(self, **changes: Any) -> SimulationResult:
        """Return a copy with some fields replaced (validated again).

        Parameters
        ----------
        **changes
            New values for fields, as for :func:`dataclasses.replace`.

        Returns
        -------
        SimulationResult
        """
        return dataclasses.replace(self, **changes)

"""Tests of pi_robust.result and pi_robust.plotting."""

import dataclasses
import io
import json

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pi_robust.plotting import plot_disturbances, plot_estimation, plot_tracking  # noqa: E402
from pi_robust.result import FORMAT_VERSION, SimulationResult  # noqa: E402

N = 201
D_OFFSET = np.array([0.1, -0.2, 0.05])
X_OFFSET = 1e-2 * np.arange(1, 7)


def _arrays(n=N):
    """Synthetic three-mass-chain-shaped arrays with known errors."""
    t = np.linspace(0.0, 4.0, n)
    ref = np.vstack([np.ones(n), 0.5 * np.ones(n)])
    err = np.where(t > 1.0, 1e-3 * np.sin(t), 0.2)
    output = ref + np.vstack([err, 2.0 * err])
    x = np.vstack([np.sin((k + 1) * t) for k in range(6)])
    x_hat = x + X_OFFSET[:, None] * np.where(t > 2.0, 1.0, 5.0)
    d = np.vstack([np.cos(t), np.full(n, 0.3), t / 4])
    d_hat = d + D_OFFSET[:, None]
    u = np.vstack([np.sin(t) - 2.0, 3.0 * np.cos(t)])
    y = x[:3].copy()
    z = np.vstack([x_hat, d_hat, np.zeros((2, n))])
    return dict(t=t, x=x, u=u, y=y, x_hat=x_hat, d=d, d_hat=d_hat, z=z, output=output, reference=ref)


def _result(**info):
    return SimulationResult(**_arrays(), info=info)


@pytest.fixture
def result():
    return _result(
        observer="PI",
        dt=0.02,
        sample_time=None,
        output_names=["x1", "x3"],
        disturbance_names=["d1", "d2", "d3"],
        plant={"type": "ThreeMassChain"},
    )


def test_fields_have_expected_shapes_and_are_float(result):
    assert result.t.shape == (N,)
    assert result.x.shape == result.x_hat.shape == (6, N)
    assert result.u.shape == (2, N) and result.y.shape == (3, N)
    assert result.d.shape == result.d_hat.shape == (3, N)
    assert result.z.shape == (11, N)
    assert result.output.shape == result.reference.shape == (2, N)
    assert all(getattr(result, f).dtype == np.float64 for f in ("t", "x", "u", "z"))


def test_tracking_error_is_output_minus_reference(result):
    a = _arrays()
    np.testing.assert_array_equal(result.tracking_error, a["output"] - a["reference"])


def test_metrics_against_hand_computed_values(result):
    a = _arrays()
    m = result.metrics(settling_time=2.0)
    w = a["t"] >= 2.0
    e = a["output"] - a["reference"]
    assert m["settling_time"] == 2.0
    np.testing.assert_allclose(m["max_abs_tracking_error"], np.abs(e[:, w]).max(axis=1), rtol=1e-14)
    np.testing.assert_allclose(m["max_abs_tracking_error"], [1e-3 * np.sin(2.0), 2e-3 * np.sin(2.0)], rtol=1e-12)
    rms = np.sqrt(np.mean((1e-3 * np.sin(a["t"][w])) ** 2))
    np.testing.assert_allclose(m["rms_tracking_error"], [rms, 2 * rms], rtol=1e-12)
    # x_hat - x is exactly X_OFFSET for t > 2 and 5 * X_OFFSET at t == 2 (one sample)
    nw = int(w.sum())
    expected_x = X_OFFSET * np.sqrt((25.0 + (nw - 1)) / nw)
    np.testing.assert_allclose(m["rms_state_estimation_error"], expected_x, rtol=1e-12)
    np.testing.assert_allclose(m["rms_disturbance_estimation_error"], np.abs(D_OFFSET), rtol=1e-12)
    np.testing.assert_allclose(m["max_abs_input"], [np.abs(a["u"][0]).max(), 3.0], rtol=1e-14)
    np.testing.assert_allclose(m["final_tracking_error"], [1e-3 * np.sin(4.0), 2e-3 * np.sin(4.0)], rtol=1e-12)
    json.dumps(m)  # JSON-serialisable
    assert all(type(v) is float for v in m["rms_tracking_error"])


def test_metrics_default_settling_time_is_half_the_run(result):
    m = result.metrics()
    assert m["settling_time"] == 2.0
    assert m == result.metrics(2.0)
    # including the transient changes the numbers
    assert result.metrics(0.0)["max_abs_tracking_error"][0] == pytest.approx(0.2)


def test_metrics_window_at_last_sample(result):
    m = result.metrics(settling_time=4.0)
    np.testing.assert_allclose(m["rms_tracking_error"], np.abs(m["final_tracking_error"]), rtol=1e-12)


def test_metrics_rejects_bad_settling_time(result):
    with pytest.raises(ValueError, match=r"settling_time must be >= 0, got -1\.0"):
        result.metrics(settling_time=-1.0)
    with pytest.raises(ValueError, match=r"settling_time=4\.5 leaves no samples"):
        result.metrics(settling_time=4.5)
    with pytest.raises(TypeError, match=r"settling_time"):
        result.metrics(settling_time="1")


def test_frozen_and_read_only(result):
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.t = np.zeros(3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.info = {}
    for name in ("t", "x", "u", "y", "x_hat", "d", "d_hat", "z", "output", "reference"):
        arr = getattr(result, name)
        assert not arr.flags.writeable, name
        with pytest.raises(ValueError):
            arr[..., 0] = 1.0


def test_inputs_are_copied():
    a = _arrays()
    r = SimulationResult(**a)
    a["x"][0, 0] = 123.0
    assert r.x[0, 0] == 0.0


def test_info_defaults_and_normalisation():
    r = SimulationResult(**_arrays(), info={"observer": "PI", "gains": (1, 2), "dt": np.float32(0.5)})
    assert r.info["state_names"] == ["x1", "x2", "x3", "x4", "x5", "x6"]
    assert r.info["input_names"] == ["u1", "u2"]
    assert r.info["output_names"] == ["output1", "output2"]
    assert r.info["disturbance_names"] == ["d1", "d2", "d3"]
    assert r.info["gains"] == [1, 2]
    assert r.info["dt"] == 0.5 and type(r.info["dt"]) is float
    assert "observer='PI'" in repr(r) and "N=201" in repr(r)


@pytest.mark.parametrize(
    ("field", "value", "pattern"),
    [
        ("x", np.zeros((6, N - 1)), r"x must have len\(t\) = 201 columns"),
        ("x_hat", np.zeros((5, N)), r"x_hat must have as many rows as x \(6\)"),
        ("d_hat", np.zeros((2, N)), r"d_hat must have as many rows as d \(3\)"),
        ("reference", np.zeros((3, N)), r"reference must have as many rows as output \(2\)"),
        ("u", np.zeros(N), r"u must be 2-D"),
        ("t", np.zeros((1, N)), r"t must be 1-D"),
        ("t", np.r_[np.linspace(0, 1, N - 1), 0.5], r"t must be strictly increasing"),
        ("t", np.r_[np.linspace(0, 1, N - 1), np.nan], r"t must be finite"),
        ("z", np.zeros((2, N), dtype=complex), r"z must be an array of real numbers"),
    ],
)
def test_invalid_shapes_are_rejected(field, value, pattern):
    a = _arrays()
    a[field] = value
    with pytest.raises((ValueError, TypeError), match=pattern):
        SimulationResult(**a)


def test_invalid_info_is_rejected():
    with pytest.raises(ValueError, match=r"info\['output_names'\] must have 2 names"):
        _result(output_names=["x1"])
    with pytest.raises(TypeError, match=r"info must be JSON-serialisable"):
        _result(callback=print)
    with pytest.raises(TypeError, match=r"info must be a dict"):
        SimulationResult(**_arrays(), info=[("a", 1)])


def _assert_same(a, b):
    for f in dataclasses.fields(SimulationResult):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if f.name == "info":
            assert va == vb
        else:
            assert np.array_equal(va, vb), f.name
            assert vb.dtype == np.float64 and not vb.flags.writeable


def test_save_load_round_trip_is_exact(result, tmp_path):
    path = tmp_path / "run.npz"
    returned = result.save(path)
    assert returned == path
    loaded = SimulationResult.load(path)
    _assert_same(result, loaded)
    assert loaded.info["observer"] == "PI" and loaded.info["sample_time"] is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]  # no temp file left
    with np.load(path, allow_pickle=False) as data:
        assert int(data["format_version"]) == FORMAT_VERSION
        assert json.loads(str(data["info"])) == result.info


def test_save_keeps_path_without_npz_suffix(result, tmp_path):
    path = tmp_path / "run.result"
    result.save(str(path))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.result"]
    _assert_same(result, SimulationResult.load(str(path)))


def test_save_overwrites_existing_file(result, tmp_path):
    path = tmp_path / "run.npz"
    path.write_bytes(b"old contents")
    result.save(path)
    _assert_same(result, SimulationResult.load(path))


def _write_npz(path, **arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())


def _payload(result):
    payload = {f: getattr(result, f) for f in ("t", "x", "u", "y", "x_hat", "d", "d_hat", "z", "output", "reference")}
    payload["info"] = np.array(json.dumps(result.info))
    return payload


def test_load_rejects_newer_format_version(result, tmp_path):
    path = tmp_path / "future.npz"
    _write_npz(path, **_payload(result), format_version=np.array(FORMAT_VERSION + 1))
    with pytest.raises(ValueError, match=r"written by a newer pi_robust"):
        SimulationResult.load(path)


def test_load_rejects_missing_fields(result, tmp_path):
    payload = _payload(result)
    del payload["d_hat"]
    path = tmp_path / "partial.npz"
    _write_npz(path, **payload, format_version=np.array(FORMAT_VERSION))
    with pytest.raises(ValueError, match=r"missing field.*d_hat"):
        SimulationResult.load(path)
    path2 = tmp_path / "noversion.npz"
    _write_npz(path2, **_payload(result))
    with pytest.raises(ValueError, match=r"format_version"):
        SimulationResult.load(path2)


def test_load_missing_path_and_non_npz(tmp_path):
    with pytest.raises(FileNotFoundError):
        SimulationResult.load(tmp_path / "nope.npz")
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip archive at all")
    with pytest.raises(ValueError, match=r"not a SimulationResult"):
        SimulationResult.load(garbage)
    npy = tmp_path / "plain.npy"
    np.save(npy, np.zeros(3))
    with pytest.raises(ValueError, match=r"not a SimulationResult"):
        SimulationResult.load(npy)


def test_plot_returns_axes_with_lines(result):
    ax = result.plot()
    try:
        assert isinstance(ax, Axes)
        assert len(ax.get_lines()) == 4  # 2 outputs + 2 references
        labels = [line.get_label() for line in ax.get_lines()]
        assert labels == ["x1", "x1 reference", "x3", "x3 reference"]
        assert ax.get_xlabel() == "t [s]"
    finally:
        plt.close(ax.figure)


def test_plot_saves_to_a_path_without_a_display(result, tmp_path):
    ax = result.plot(path=tmp_path / "run.png")
    try:
        assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert [p.name for p in tmp_path.iterdir()] == ["run.png"]  # no temporary file left
    finally:
        plt.close(ax.figure)
    ax = result.plot(path=str(tmp_path / "run.pdf"))
    plt.close(ax.figure)
    assert (tmp_path / "run.pdf").read_bytes()[:5] == b"%PDF-"
    with pytest.raises(TypeError, match="path must be a str, an os.PathLike or None"):
        result.plot(path=3)


def test_titles_name_the_design_not_its_key():
    a = _arrays()
    res = SimulationResult(**a, info={"plant": {"type": "ThreeMassChain"}, "observer": "pi"})
    ax = res.plot()
    try:
        assert ax.get_title() == "Tracking (PI-observers)"
    finally:
        plt.close(ax.figure)
    assert plot_disturbances(res)._suptitle.get_text() == "Disturbance estimation (PI-observers)"
    assert plot_estimation(res)._suptitle.get_text() == "State estimation (PI-observers)"
    assert plot_tracking({"A": res, "B": res})._suptitle.get_text() == "Tracking: A vs B"
    assert plot_tracking({"A": res}, title="Fig. 3")._suptitle.get_text() == "Fig. 3"
    # the start-up band has its legend entry
    fig = plot_disturbances(res, transient=0.1)
    assert "observer start-up (0-0.1 s)" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_plot_into_given_axes(result):
    fig = Figure()
    ax = fig.add_subplot()
    assert result.plot(ax=ax) is ax
    assert len(ax.get_lines()) == 4


def test_plot_tracking_figure(result, tmp_path):
    other = _result(observer="Luenberger", plant={"type": "ThreeMassChain"})
    fig = plot_tracking({"PI-observer": result, "classical (Luenberger)": other})
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 2
    for ax in fig.axes:
        assert len(ax.get_lines()) == 3  # two results + one reference
        assert ax.get_legend() is not None
        assert ax.get_ylabel() in ("x1 [m]", "x3 [m]")
    assert [line.get_label() for line in fig.axes[0].get_lines()] == [
        "PI-observer",
        "classical (Luenberger)",
        "reference",
    ]
    assert fig.axes[-1].get_xlabel() == "t [s]"
    out = tmp_path / "f.png"
    fig.savefig(out)
    assert out.stat().st_size > 0


def test_plot_disturbances_figure(result, tmp_path):
    fig = plot_disturbances(result)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 3
    assert all(len(ax.get_lines()) == 2 for ax in fig.axes)
    np.testing.assert_array_equal(fig.axes[1].get_lines()[1].get_ydata(), result.d_hat[1])
    out = tmp_path / "f.png"
    fig.savefig(out)
    assert out.stat().st_size > 0


def test_plot_estimation_defaults_to_velocities(result):
    fig = plot_estimation(result)
    assert len(fig.axes) == 3
    np.testing.assert_array_equal(fig.axes[0].get_lines()[0].get_ydata(), result.x[3])
    fig2 = plot_estimation(result, states=[0])
    assert len(fig2.axes) == 1


def test_plotting_validates_inputs(result):
    with pytest.raises(ValueError, match=r"results must hold at least one"):
        plot_tracking({})
    with pytest.raises(TypeError, match=r"results must be a Mapping"):
        plot_tracking([result])
    with pytest.raises(TypeError, match=r"results\['a'\] must be a SimulationResult"):
        plot_tracking({"a": 1.0})
    with pytest.raises(TypeError, match=r"result must be a SimulationResult"):
        plot_disturbances({"a": result})
    with pytest.raises(TypeError, match=r"fig must be a matplotlib Figure"):
        plot_disturbances(result, fig="figure")
    busy = Figure()
    busy.add_subplot()
    with pytest.raises(ValueError, match=r"fig must be empty"):
        plot_tracking({"a": result}, fig=busy)
    with pytest.raises(ValueError, match=r"states\[0\] must be in \[0, 6\)"):
        plot_estimation(result, states=[6])
    a = _arrays()
    a["d"] = a["d_hat"] = np.zeros((0, N))
    with pytest.raises(ValueError, match=r"no disturbance channel"):
        plot_disturbances(SimulationResult(**a))


def test_plot_tracking_draws_into_given_figure(result):
    fig = Figure()
    assert plot_tracking({"PI": result}, fig=fig) is fig
    assert len(fig.axes) == 2


# ---------------------------------------------------------------------------
# names, units, labels, to_pandas, plot through the plotting module
# ---------------------------------------------------------------------------
def test_names_units_and_labels(result):
    assert result.names("d_hat") == ["d1", "d2", "d3"]
    assert result.names("z") == [f"z{i}" for i in range(1, 12)]
    assert result.units("x") == ["m", "m", "m", "m/s", "m/s", "m/s"]  # the three-mass chain's
    assert result.units("d_hat") == ["N"] * 3 and result.units("z") == [""] * 11
    assert result.labels("x_hat")[3] == "x4 estimate [m/s]"
    assert result.labels("reference") == ["x1 reference [m]", "x3 reference [m]"]
    unknown = _result()  # no plant type: no units, names only
    assert unknown.units("u") == ["", ""] and unknown.labels("u") == ["u1", "u2"]
    recorded = _result(units={"u": ["V", "V"]})  # a run that records its units
    assert recorded.labels("u") == ["u1 [V]", "u2 [V]"]
    with pytest.raises(ValueError, match=r"field must be one of \['x', 'u'"):
        result.units("speed")
    with pytest.raises(TypeError, match=r"field must be a str"):
        result.names(0)


def test_to_pandas(result):
    df = result.to_pandas()
    assert df.shape == (N, 6 + 2 + 3 + 6 + 3 + 3 + 11 + 2 + 2)
    assert df.index.name == "t"
    np.testing.assert_array_equal(df.index.to_numpy(), result.t)
    np.testing.assert_array_equal(df[("d_hat", "d2")].to_numpy(), result.d_hat[1])
    np.testing.assert_array_equal(df["u"].to_numpy(), result.u.T)
    assert list(df["output"].columns) == ["x1", "x3"]
    assert df.attrs["units"][("x", "x4")] == "m/s" and df.attrs["info"]["observer"] == "PI"
    df.iloc[0, 0] = 99.0  # a copy: the result stays as it was
    assert result.x[0, 0] == 0.0
    only = result.to_pandas(fields=["u", "x"])
    assert list(only.columns.get_level_values(0).unique()) == ["u", "x"]
    with pytest.raises(ValueError, match=r"fields must name each field once"):
        result.to_pandas(fields=["u", "u"])
    with pytest.raises(TypeError, match=r"fields must be a sequence of field names"):
        result.to_pandas(fields="u")
    with pytest.raises(ValueError, match=r"field must be one of"):
        result.to_pandas(fields=["q"])


def test_plot_is_plot_outputs_and_labels_units(result):
    from pi_robust.plotting import plot_outputs

    a, b = Figure().add_subplot(), Figure().add_subplot()
    result.plot(ax=a)
    plot_outputs(result, ax=b)
    assert [ln.get_label() for ln in a.get_lines()] == [ln.get_label() for ln in b.get_lines()]
    for la, lb in zip(a.get_lines(), b.get_lines()):
        np.testing.assert_array_equal(la.get_ydata(), lb.get_ydata())
    assert a.get_ylabel() == "output [m]" and a.get_xlabel() == "t [s]"
    with pytest.raises(TypeError, match=r"ax must be a matplotlib Axes or None"):
        result.plot(ax="axes")


def test_every_axis_has_a_unit(result):
    figs = [plot_tracking({"a": result}), plot_disturbances(result), plot_estimation(result)]
    for fig in figs:
        for ax in fig.axes:
            assert ax.get_ylabel().endswith("]"), ax.get_ylabel()
        assert fig.axes[-1].get_xlabel() == "t [s]"
    assert [ax.get_ylabel() for ax in figs[2].axes] == ["x4 [m/s]", "x5 [m/s]", "x6 [m/s]"]


def test_plot_disturbances_transient_scales_past_the_spike_and_notes():
    a = _arrays()
    a["d_hat"] = a["d"].copy()
    a["d_hat"][2, :5] = 1e4  # a start-up spike of the estimate, t < 0.1
    res = SimulationResult(**a, info={"plant": {"type": "ThreeMassChain"}})
    auto = plot_disturbances(res)
    assert auto.axes[2].get_ylim()[1] > 1e3  # autoscaled: squashed by the spike
    fig = plot_disturbances(res, transient=0.1, notes={2: "d3 is biased"})
    lo, hi = fig.axes[2].get_ylim()
    d3 = a["d"][2]
    assert lo < d3.min() and hi > d3.max() and hi < 2.0  # fits d3 (0..1), not the spike
    assert fig.axes[2].get_title(loc="left") == "d3 is biased"
    assert "start-up clipped" in fig.axes[2].get_lines()[1].get_label()
    assert "clipped" not in fig.axes[0].get_lines()[1].get_label()
    with pytest.raises(ValueError, match=r"transient must be >= 0"):
        plot_disturbances(res, transient=-1.0)
    with pytest.raises(ValueError, match=r"transient=10.0 leaves no sample"):
        plot_disturbances(res, transient=10.0)
    with pytest.raises(ValueError, match=r"notes: channel index must be an integer in \[0, 2\], got 3"):
        plot_disturbances(res, notes={3: "x"})
    with pytest.raises(TypeError, match=r"notes\[0\] must be a str"):
        plot_disturbances(res, notes={0: 1})
    with pytest.raises(TypeError, match=r"notes must be a mapping"):
        plot_disturbances(res, notes=["x"])

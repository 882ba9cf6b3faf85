"""Handing a design from Python to C++: the exported design file, the installed headers and CMake
package, and a generated model in a plain C++ loop."""

import re
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pi_robust as pr
from pi_robust import _core

POLES = [(-10, -10), (-50,) * 4]
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def edited(text: str, old: str, new: str) -> str:
    """A design file edited by hand: `old` replaced by `new` and, as the loaders' message says to,
    the checksum line deleted (else the checksum refuses the file before the check under test)."""
    assert old in text
    return re.sub(r"^checksum 1 \d+\n", "", text.replace(old, new), count=1, flags=re.M)


@pytest.mark.parametrize("observer", ["pi", "luenberger"])
def test_design_file_round_trip_through_the_cpp_loader(tmp_path, observer):
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, observer=observer, reference=(0.25, 0.3),
                                      input_limits=[(-100, 100), (-900, 900)], min_rcond=1e-9)
    path = ctrl.export_design(tmp_path / "design.txt", sample_time=1e-4)
    cls = _core.ThreeMassChainPIController if observer == "pi" else _core.ThreeMassChainLuenbergerController
    loaded = cls.load_design(str(path), plant._core)
    reference = ctrl.to_core(sample_time=1e-4)
    np.testing.assert_array_equal(loaded.observer_gains, reference.observer_gains)
    np.testing.assert_array_equal(loaded.feedback_gains, reference.feedback_gains)
    np.testing.assert_array_equal(loaded.reference, reference.reference)
    for a, b in zip(loaded.discretization, reference.discretization):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(loaded.input_limits, reference.input_limits):
        np.testing.assert_array_equal(a, b)
    assert loaded.min_rcond == 1e-9
    assert loaded.sample_time == reference.sample_time == 1e-4  # the loader keeps the design's Ts
    # and the loaded controller computes exactly what the Python-built one does
    y = np.array([0.01, -0.02, 0.03])
    np.testing.assert_array_equal(loaded.step(y), reference.step(y))
    back = pr.load_design(path)
    assert back["observer"] == observer and back["sample_time"] == 1e-4 and back["model"] == "ThreeMassChain"
    np.testing.assert_array_equal(back["phi"], ctrl.discretization(1e-4)[0])


def test_design_file_errors(tmp_path):
    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES)
    path = ctrl.export_design(tmp_path / "d.txt", sample_time=1e-4)
    newer = tmp_path / "newer.txt"
    text = path.read_text()
    assert re.search(r"^pi_robust-design \d+$", text, re.M)
    newer.write_text(re.sub(r"^pi_robust-design \d+$", "pi_robust-design 99", text, count=1, flags=re.M))
    with pytest.raises(ValueError, match="newer pi_robust"):
        pr.load_design(newer)
    with pytest.raises(ValueError, match="newer pi_robust"):
        _core.ThreeMassChainPIController.load_design(str(newer), plant._core)
    with pytest.raises(ValueError, match="observer 'pi', this controller type is 'luenberger'"):
        _core.ThreeMassChainLuenbergerController.load_design(str(path), plant._core)
    truncated = tmp_path / "short.txt"
    truncated.write_text(edited(path.read_text(), "observer_gains 11", "observer_gains 10"))
    with pytest.raises(ValueError, match="observer_gains"):
        _core.ThreeMassChainPIController.load_design(str(truncated), plant._core)
    with pytest.raises(ValueError, match="cannot open"):
        _core.ThreeMassChainPIController.load_design(str(tmp_path / "missing.txt"), plant._core)
    # a design for another model of the same sizes (a copy of the file under another model name)
    other = tmp_path / "other.txt"
    other.write_text(edited(text, "model ThreeMassChain\n", "model ThreeMassChainStiff\n"))
    assert pr.load_design(other)["model"] == "ThreeMassChainStiff"  # the Python reader takes it
    with pytest.raises(ValueError, match="written for model 'ThreeMassChainStiff', this model is 'ThreeMassChain'"):
        _core.ThreeMassChainPIController.load_design(str(other), plant._core)
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic write left nothing behind


def test_a_design_file_cut_short_or_changed_is_refused_by_both_loaders(tmp_path):
    """The checksum after the header (zlib's CRC-32 of every later token) catches a copy cut
    anywhere after it, inside a number or between lines, and a changed value; a file without the
    entry (as written before) loads unchecked; whitespace may change (a CRLF copy)."""
    import zlib

    plant = pr.ThreeMassChain()
    ctrl = pr.IoLinearizingController(plant, POLES, reference=(0.25, 0.3), input_limits=[(-100, 100), (-900, 900)])
    path = ctrl.export_design(tmp_path / "design.txt", sample_time=1e-4)
    text = path.read_text()
    header, checksum, *rest = text.splitlines()
    assert checksum == f"checksum 1 {zlib.crc32(' '.join(' '.join(rest).split()).encode())}"

    def loads(content):
        f = tmp_path / "x.txt"
        f.write_text(content)
        results = []
        for load in (lambda: pr.load_design(f), lambda: _core.ThreeMassChainPIController.load_design(str(f), plant._core)):
            try:
                load()
                results.append(True)
            except ValueError as exc:
                assert "do not match its checksum" in str(exc) and "delete its checksum line" in str(exc), str(exc)
                results.append(False)
        assert results[0] == results[1], results  # both loaders agree
        return results[0]

    assert loads(text)
    assert loads(text.replace("\n", "\r\n")) and loads(text.replace(" ", "  "))  # whitespace only
    last = rest[-1]  # u_max: cut inside its last number, a line and more lost
    assert not loads(text[:-2])
    assert not loads(text[: text.index(last)])
    assert not loads(text[: text.index("phi ")])
    assert not loads(text.replace("min_rcond 1 1e-12", "min_rcond 1 1e-11"))  # a changed value
    unchecked = "\n".join([header, *rest]) + "\n"
    assert loads(unchecked)  # a file from before the checksum: read as it always was
    assert pr.load_design(path)["min_rcond"][0] == 1e-12 and "checksum" not in pr.load_design(path)
    bad = tmp_path / "bad.txt"
    bad.write_text(text.replace(checksum, "checksum 2 1 2"))
    with pytest.raises(ValueError, match="'checksum' must hold one value"):
        pr.load_design(bad)
    with pytest.raises(ValueError, match="'checksum' must hold one value"):
        _core.ThreeMassChainPIController.load_design(str(bad), plant._core)


def test_a_generated_model_refuses_the_design_of_another_model(compiled, tmp_path):
    """The closed-form and the Newton magnetic levitation are the same equations under two names,
    with the same sizes: a design file names its model, and each generated model (its header's
    `model_name`) loads its own and refuses the other's."""
    closed, newton = compiled["magnetic_levitation"], compiled["magnetic_levitation_newton"]
    designs = {}
    for plant in (closed, newton):
        ctrl = pr.IoLinearizingController(plant, [(-40.0,) * 3], observer_bandwidth=400.0, reference=[0.012])
        designs[plant.system.name] = (ctrl, ctrl.export_design(tmp_path / f"{plant.system.name}.txt", 1e-4))
    for plant, other in ((closed, newton), (newton, closed)):
        ctrl, own = designs[plant.system.name]
        assert f'model_name = "{plant.system.name}"' in Path(plant.header_path).read_text()
        loaded = ctrl._core_type.load_design(str(own), plant._core)
        y = np.array([0.0101])
        np.testing.assert_array_equal(loaded.step(y), ctrl.to_core(sample_time=1e-4).step(y))
        with pytest.raises(ValueError, match=f"written for model '{other.system.name}', "
                                             f"this model is '{plant.system.name}'"):
            ctrl._core_type.load_design(str(designs[other.system.name][1]), plant._core)


def test_installed_headers_and_cmake_package():
    include = Path(pr.get_include())
    assert (include / "pi_robust" / "io_linearizing_controller.hpp").exists()
    assert (include / "pi_robust" / "design_io.hpp").exists()
    cmake_dir = Path(pr.get_cmake_dir())
    assert (cmake_dir / "pi_robustConfig.cmake").exists() and (cmake_dir / "pi_robustTargets.cmake").exists()
    out = subprocess.run([sys.executable, "-m", "pi_robust", "--cmakedir"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(cmake_dir)


def test_generated_model_runs_in_a_plain_cpp_loop(compiled, tmp_path, capsys):
    main = runpy.run_path(str(EXAMPLES / "generated_cpp" / "run.py"), run_name="example")["main"]
    result = main(tmp_path)
    assert result["max_tracking_error"] < 1e-3
    assert "mean step latency" in capsys.readouterr().out

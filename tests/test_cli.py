"""The ``refstate-dfm`` command line: mesh, demo, errors, --json, --set, outputs."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import meshio
import numpy as np
import pytest

import refstate_dfm
from refstate_dfm import cli, data
from scenes import TINY

REPO = Path(__file__).resolve().parents[1]
MESH_KEYS = {"matrix_cells", "fracture_cells", "interface_cells", "intersections", "min_angle_deg"}
SUMMARY_KEYS = {"version", "scene", "mesh", "timings", "cleaning", "files"}
#: the [mesh] keys of graded refinement at their defaults (scene.Mesh), as the summary echoes them
DEFAULT_GRADING = {k: getattr(refstate_dfm.scene.Mesh(), k) for k in ("tip_refinement", "intersection_refinement")}

def run(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``python -m refstate_dfm ARGS`` with this checkout's sources first on the path."""
    full_env = {**os.environ, **(env or {})}
    full_env["PYTHONPATH"] = os.pathsep.join([str(REPO / "src"), full_env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "refstate_dfm", *args], capture_output=True,
                          text=True, cwd=cwd, env=full_env, timeout=300)


@pytest.fixture
def tiny(tmp_path) -> Path:
    p = tmp_path / "tiny.toml"
    p.write_text(TINY)
    return p


def one_error_line(r: subprocess.CompletedProcess) -> str:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith("refstate-dfm: error: "), r.stderr
    return lines[0]


def test_mesh_json_prints_only_the_summary(tiny):
    r = run("mesh", str(tiny), "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)  # nothing but JSON on stdout (gmsh silenced)
    assert SUMMARY_KEYS <= set(summary)
    mesh = summary["mesh"]
    assert MESH_KEYS <= set(mesh)
    assert mesh["fracture_cells"] > 0 and mesh["interface_cells"] == 2 * mesh["fracture_cells"]
    assert mesh["intersections"] == 1 and 0 < mesh["min_angle_deg"] < 60
    assert mesh["matrix_cells"] > 50
    assert summary["files"] == []
    assert summary["scene"]["mesh"] == {"h_fracture": 0.5, "h_far": 2.0, **DEFAULT_GRADING}
    assert summary["scene"]["effects"]["contact"] is True
    assert summary["cleaning"]["crossings"] == 1
    assert {"clean", "mesh", "grid", "total"} <= set(summary["timings"])
    assert summary["version"] == refstate_dfm.__version__


def test_mesh_prints_the_mesh_block(tiny):
    r = run("mesh", str(tiny))
    assert r.returncode == 0, r.stderr
    for key in MESH_KEYS:
        assert key in r.stdout


def test_mesh_set_overrides(tiny):
    coarse = json.loads(run("mesh", str(tiny), "--json").stdout)["mesh"]
    r = run("mesh", str(tiny), "--json", "--set", "mesh.h_fracture=0.25", "--set", "mesh.h_far=1")
    assert r.returncode == 0, r.stderr
    fine = json.loads(r.stdout)
    assert fine["scene"]["mesh"] == {"h_fracture": 0.25, "h_far": 1.0, **DEFAULT_GRADING}
    assert fine["mesh"]["fracture_cells"] > coarse["fracture_cells"]
    assert fine["mesh"]["matrix_cells"] > coarse["matrix_cells"]


def test_mesh_out_writes_everything(tiny, tmp_path):
    out = tmp_path / "result" / "nested"
    r = run("mesh", str(tiny), "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    printed = json.loads(r.stdout)
    on_disk = json.loads((out / "summary.json").read_text())
    assert printed == on_disk
    assert set(on_disk["files"]) == {"matrix.vtu", "fractures.vtu", "network.png", "mesh.png",
                                     "summary.json"}
    assert sorted(p.name for p in out.iterdir()) == sorted(on_disk["files"])  # no temporaries
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]
    m = meshio.read(out / "matrix.vtu")
    assert m.cells[0].type == "triangle" and len(m.cells[0].data) == on_disk["mesh"]["matrix_cells"]
    assert np.allclose(m.points[:, 2], 0.0)
    assert np.array_equal(np.unique(m.cell_data["block"][0]), np.arange(on_disk["mesh"]["blocks"]))
    f = meshio.read(out / "fractures.vtu")
    assert f.cells[0].type == "line" and len(f.cells[0].data) == on_disk["mesh"]["fracture_cells"]
    assert set(np.unique(f.cell_data["polyline"][0])) == set(range(on_disk["mesh"]["polylines"]))
    for png in ("network.png", "mesh.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_mesh_out_into_an_existing_directory(tiny, tmp_path):
    out = tmp_path / "existing"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run("mesh", str(tiny), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "keep.txt").read_text() == "mine" and (out / "summary.json").is_file()
    assert "matrix_cells" in r.stdout and "wrote" in r.stdout


def test_mesh_without_fractures(tmp_path):
    p = tmp_path / "plain.toml"
    p.write_text("[domain]\nbox = [0.0, 0.0, 10.0, 10.0]\n[mesh]\nh_fracture = 1.0\nh_far = 2.0\n")
    r = run("mesh", str(p), "--json", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["mesh"]["fracture_cells"] == 0 and s["mesh"]["interface_cells"] == 0
    assert s["mesh"]["matrix_cells"] > 0 and "fractures.vtu" not in s["files"]


@pytest.mark.parametrize("text, key", [
    ("[rock]\nporosty = 0.1\n", "rock.porosty"),
    ("[mesh]\nh_fracture = -1.0\n", "mesh.h_fracture"),
    ("[domain]\nbox = [1.0, 0.0, 0.0, 1.0]\n", "domain.box"),
    ('[fractures]\nfile = "nowhere.csv"\n', "nowhere.csv"),
    ("[effects]\nfriction = true\n", "friction without contact"),
])
def test_bad_scene_exits_2_and_writes_nothing(tmp_path, text, key):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    out = tmp_path / "out"
    r = run("mesh", str(p), "--out", str(out), "--json")
    line = one_error_line(r)
    assert key in line and "bad.toml" in line
    assert r.stdout == ""
    assert not out.exists() and sorted(x.name for x in tmp_path.iterdir()) == ["bad.toml"]


def test_bad_set_value_names_the_key(tiny, tmp_path):
    r = run("mesh", str(tiny), "--set", "fracture.friction=-2", "--out", str(tmp_path / "o"))
    line = one_error_line(r)
    assert "fracture.friction" in line and "override" in line
    assert not (tmp_path / "o").exists()
    line = one_error_line(run("mesh", str(tiny), "--set", "nokey"))
    assert "nokey" in line


def test_malformed_network_file_names_file_and_line(tmp_path):
    (tmp_path / "net.csv").write_text("1.0,1.0,2.0,2.0\n1.0,2.0,x,3.0\n")
    p = tmp_path / "s.toml"
    p.write_text('[domain]\nbox = [0.0, 0.0, 5.0, 5.0]\n[fractures]\nfile = "net.csv"\n')
    line = one_error_line(run("mesh", str(p), "--out", str(tmp_path / "o")))
    assert "net.csv:2" in line
    assert not (tmp_path / "o").exists()


def test_missing_scene_file(tmp_path):
    r = run("mesh", str(tmp_path / "nope.toml"), "--json")
    assert r.returncode != 0 and r.stdout == ""
    assert "nope.toml" in one_error_line(r)


def test_out_that_is_a_file(tiny, tmp_path):
    target = tmp_path / "file.txt"
    target.write_text("x")
    assert "file.txt" in one_error_line(run("mesh", str(tiny), "--out", str(target)))
    assert target.read_text() == "x"


def test_help_and_version():
    r = run("--help")
    assert r.returncode == 0 and "mesh" in r.stdout and "demo" in r.stdout
    r = run("--version")
    assert r.returncode == 0 and refstate_dfm.__version__ in r.stdout


def test_version_matches_pyproject():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert meta["project"]["version"] == refstate_dfm.__version__
    assert meta["project"]["scripts"]["refstate-dfm"] == "refstate_dfm.cli:main"


def test_demo_on_salt_cove(tmp_path, data_dir):
    out = tmp_path / "demo"
    r = run("demo", "--out", str(out), "--json", env={"REFSTATE_DFM_DATA": str(data_dir)})
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["demo"]["network"] == "salt_cove"
    assert s["scene"]["mesh"] == {"h_fracture": 2.0, "h_far": 50.0, **DEFAULT_GRADING}
    assert s["scene"]["fractures"]["file"].endswith("salt_cove_fractures_vertical.csv")
    assert s["cleaning"]["points"] == 247 and s["cleaning"]["edges"] == 303
    assert s["cleaning"]["crossings"] == 36
    assert s["mesh"]["interface_cells"] == 2 * s["mesh"]["fracture_cells"] > 0
    # the main job: the Salt Cove initialization converges with the fixed-point property
    assert s["converged"] is True and s["fracture"]["aperture_mech"]["max"] == 0.0
    for name in ("summary.json", "mesh.png", "network.png", "matrix.vtu", "fractures.vtu",
                 "initializer.png", "aperture.png", "displacement_zoom.png", "slip_tendency.png"):
        assert (out / name).is_file(), name


def test_demo_falls_back_to_the_synthetic_network(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(data.ENV_DATA, raising=False)
    monkeypatch.setenv(data.ENV_CACHE, str(tmp_path / "cache"))

    def offline(url, timeout=None):
        raise OSError("network is unreachable")

    monkeypatch.setattr(data, "download_bytes", offline)
    out = tmp_path / "demo"
    assert cli.main(["demo", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    notes = [line for line in captured.err.splitlines() if "synthetic" in line]
    assert len(notes) == 1 and "REFSTATE_DFM_DATA" in notes[0]
    s = json.loads((out / "summary.json").read_text())
    assert s["demo"]["network"] == "synthetic"
    assert s["mesh"]["fracture_cells"] > 0 and s["mesh"]["intersections"] >= 5
    assert s["cleaning"]["crossings"] >= 5
    assert "fractures.vtu" in s["files"] and (out / "mesh.png").is_file()


def test_demo_scene_is_packaged():
    scene, network = cli.demo_scene({"mesh.h_far": 80.0})
    assert scene.mesh.h_fracture == 2.0 and scene.mesh.h_far == 80.0
    assert network in ("salt_cove", "synthetic")


def test_demo_scene_with_the_synthetic_network_on_request(capsys):
    """``synthetic=True`` (the benchmarks' ``--network synthetic``): the embedded network in the
    same scene, without a data lookup and without the fallback's notice."""
    from refstate_dfm.data import synthetic_network

    scene, network = cli.demo_scene({"mesh.h_far": 80.0}, synthetic=True)
    salt, _ = cli.demo_scene({"mesh.h_far": 80.0})
    assert network == "synthetic" and capsys.readouterr().err == ""
    np.testing.assert_array_equal(np.asarray(scene.fractures.segments), synthetic_network())
    assert scene.domain == salt.domain and scene.rock == salt.rock and scene.loads == salt.loads


# --------------------------------------------------------------------------------------------
# the output helpers the CLI uses
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_grid():
    from refstate_dfm import build_grid, load_scene_text

    return build_grid(load_scene_text(TINY))


def test_build_grid_report(tiny_grid):
    mdg, report = tiny_grid
    s = report.summary()
    assert MESH_KEYS <= set(s) and all(s[k] == v for k, v in mdg.summary().items())
    assert s["network_points"] == 5 and s["network_edges"] == 4 and s["network_crossings"] == 1
    assert s["network_source"] == "segments"
    assert set(report.timings) == {"clean", "mesh", "grid", "total"}
    assert all(v >= 0 for v in report.timings.values())
    assert report.cleaning.to_dict()["input_segments"] == 2


def test_write_mdgrid_with_fields(tiny_grid, tmp_path):
    from refstate_dfm.io.vtk import write_mdgrid

    mdg, _ = tiny_grid
    nc, nf = mdg.matrix.num_cells, mdg.fracture.num_cells
    u = np.arange(2 * nc, dtype=float).reshape(nc, 2)
    paths = write_mdgrid(mdg, tmp_path, cell_data={"u": u, "p": np.ones(nc)},
                         fracture_data={"jump": np.zeros((nf, 2))})
    assert [p.name for p in paths] == ["matrix.vtu", "fractures.vtu"]
    m = meshio.read(paths[0])
    assert m.cell_data["u"][0].shape == (nc, 3) and np.array_equal(m.cell_data["u"][0][:, :2], u)
    assert np.array_equal(m.cell_data["block"][0], mdg.cell_block)
    assert np.allclose(m.points[:, :2], mdg.matrix.nodes)
    f = meshio.read(paths[1])
    assert f.cell_data["jump"][0].shape == (nf, 3)
    assert np.array_equal(f.cell_data["polyline"][0], mdg.fracture.polyline)
    with pytest.raises(ValueError, match="'p'"):
        write_mdgrid(mdg, tmp_path, cell_data={"p": np.ones(nc + 1)})


def test_write_summary_converts_numpy(tmp_path):
    from refstate_dfm.io.summary import write_summary

    path = write_summary({"b": np.int64(3), "a": np.float32(0.5), "c": np.arange(3),
                          "d": float("nan"), "e": (1, 2), "f": tmp_path, "g": np.bool_(True)},
                         tmp_path / "s.json")
    text = path.read_text()
    assert text.index('"a"') < text.index('"b"')  # sorted keys
    assert json.loads(text) == {"a": 0.5, "b": 3, "c": [0, 1, 2], "d": None, "e": [1, 2],
                                "f": str(tmp_path), "g": True}
    with pytest.raises(TypeError, match="object"):
        write_summary({"x": object()}, tmp_path / "t.json")


def test_plots(tiny_grid, tmp_path):
    from refstate_dfm.io.plotting import plot_mesh, plot_network

    mdg, report = tiny_grid
    for path in (plot_network(report.network, tmp_path / "n.png", box=mdg.box),
                 plot_mesh(mdg, tmp_path / "m.png"),
                 plot_mesh(mdg, tmp_path / "z.png", zoom_box=(4.0, 4.0, 6.0, 6.0))):
        assert path.read_bytes()[:4] == b"\x89PNG"


# ----------------------------------------------------------------------------- exit codes by error class
@pytest.mark.parametrize("error, code, head", [
    ("input", 2, "refstate-dfm: error: the segment 3 is degenerate"),
    ("newton", 1, "refstate-dfm: error: NewtonError: singular Jacobian at iteration 4: rows [7]"),
    ("timestepping", 1, "refstate-dfm: error: TimeSteppingError: step 2 failed after 3 cuts"),
])
def test_errors_map_to_exit_codes_by_class(monkeypatch, capsys, tiny, error, code, head):
    """InputError (any stage's) -> 2, NumericalError escaping a command -> 1; one line each."""
    from refstate_dfm.errors import InputError
    from refstate_dfm.solvers.newton import NewtonError
    from refstate_dfm.solvers.timestepping import TimeSteppingError

    newton_error = NewtonError("singular", "singular Jacobian at iteration 4:\n  rows [7]", [])
    raised = {"input": InputError("the segment 3 is\ndegenerate"), "newton": newton_error,
              "timestepping": TimeSteppingError("step 2 failed after 3 cuts", [], newton_error)}[error]

    def fail(args):
        raise raised

    monkeypatch.setattr(cli, "_cmd_mesh", fail)
    assert cli.main(["mesh", str(tiny)]) == code
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.splitlines() == [head]


def test_study_input_error_exits_2():
    """The studies raise InputErrors of their own (StudyError), not the command line's."""
    line = one_error_line(run("study", "robustness", "--cases", "no_such_case"))
    assert "no_such_case" in line and "--cases" in line


def test_init_adapt_writes_both_levels_and_indicator_fields(tiny, tmp_path, capsys):
    """``init --adapt`` (in this process): the adapt block (cells and estimates of both levels),
    the indicator block and the indicator fields in the VTU files; --target-error needs --adapt."""
    out = tmp_path / "adapt"
    assert cli.main(["mesh", str(tiny), "--json"]) == 0
    scene_cells = json.loads(capsys.readouterr().out)["mesh"]["matrix_cells"]  # the tiny scene's own mesh
    code = cli.main(["init", str(tiny), "--adapt", "--json", "--out", str(out),
                     "--set", "loads.stress=[-1.0e6, -5.0e6, 0.0]", "--set", "fracture.friction=0.3"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    s = json.loads(captured.out)
    a = s["adapt"]
    assert a["remeshed"] is True and a["target_error"] == pytest.approx(0.5 * a["before"]["estimate"])
    assert a["after"]["matrix_cells"] > a["before"]["matrix_cells"] == scene_cells
    assert a["after"]["estimate"] < a["before"]["estimate"]  # measured 0.047 -> 0.030 (0.053 -> 0.031 ungraded)
    assert s["mesh"]["matrix_cells"] == a["after"]["matrix_cells"]
    assert s["error_indicators"]["mechanics"]["cells"] == a["after"]["matrix_cells"]
    assert {"first_solve", "remesh", "second_solve", "total"} <= set(a["seconds"])
    m = meshio.read(out / "matrix.vtu")
    assert m.cell_data["error_indicator_mechanics"][0].shape == (a["after"]["matrix_cells"],)
    f = meshio.read(out / "fractures.vtu")
    assert "error_indicator_mechanics" in f.cell_data
    assert cli.main(["init", str(tiny), "--target-error", "0.1"]) == 2
    assert capsys.readouterr().err.strip() == "refstate-dfm: error: --target-error needs --adapt"


def test_init_adapt_weight(tiny, tmp_path, capsys):
    """``--adapt-weight BLOCK=W`` reaches ``indicators.adapt(weights=...)`` and the summary; a bad
    value, a block the scene has not and the option without ``--adapt`` are errors naming it."""
    code = cli.main(["init", str(tiny), "--adapt", "--adapt-weight", "fracture_mechanics=10", "--json",
                     "--out", str(tmp_path / "w"), "--set", "loads.stress=[-1.0e6, -5.0e6, 0.0]"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert json.loads(captured.out)["adapt"]["weights"] == {"fracture_mechanics": 10.0}
    for bad, msg in ((["--adapt", "--adapt-weight", "fracture_mechanics"], "expects BLOCK=W"),
                     (["--adapt", "--adapt-weight", "flow=-1"], "expects BLOCK=W"),
                     (["--adapt", "--adapt-weight", "stress=2"], "no indicator block ['stress']"),
                     (["--adapt-weight", "flow=2"], "--adapt-weight needs --adapt")):
        assert cli.main(["init", str(tiny), *bad, "--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err
        assert msg in err and "--adapt-weight" in err, err
    assert not (tmp_path / "bad").exists()

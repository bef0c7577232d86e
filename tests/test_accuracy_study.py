"""The accuracy–cost study (``refstate_dfm.studies.accuracy``): Pareto front, the mesh transfer
behind the errors, cache keys, caching / resume, a tiny end-to-end study, and the checked-in
tables of docs/data/accuracy/ (their verification orders against the asserted rates)."""
from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import Delaunay

from refstate_dfm.scene import load_scene_text
from refstate_dfm.studies import accuracy as acc

TINY = """
[domain]
box = [0.0, -3100.0, 100.0, -3000.0]
[fractures]
segments = [[30.0, -3070.0, 70.0, -3040.0], [40.0, -3030.0, 60.0, -3075.0]]
[mesh]
h_fracture = 8.0
h_far = 25.0
[loads]
hydrostatic_datum = -3000.0
"""


# --------------------------------------------------------------------------------------------
# Pareto front
# --------------------------------------------------------------------------------------------
def test_pareto_front_on_a_crafted_set() -> None:
    t = [1.0, 2.0, 3.0, 4.0, 2.5, 1.0, 5.0, np.nan, 6.0]
    e = [1e-1, 1e-2, 1e-2, 1e-4, 1e-1, 2e-1, 1e-4, 1e-9, np.inf]
    front = acc.pareto_front(t, e)
    # 0 (fastest), 1 (faster than 2 at equal error), 3 (most accurate, faster than 6)
    assert front.tolist() == [True, True, False, True, False, False, False, False, False]
    assert acc.pareto_front([1.0], [1.0]).tolist() == [True]
    assert acc.pareto_front([1.0, 1.0], [0.5, 0.5]).tolist() == [True, True]  # ties: both kept


# --------------------------------------------------------------------------------------------
# mesh transfer
# --------------------------------------------------------------------------------------------
def _mesh(n: int, seed: int) -> acc.MatrixMesh:
    """A Delaunay triangulation of a perturbed n x n grid of the unit square."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    p = np.column_stack([x.ravel(), y.ravel()])
    inner = (p > 0).all(axis=1) & (p < 1).all(axis=1)
    p[inner] += rng.uniform(-0.25, 0.25, size=(inner.sum(), 2)) / n
    return acc.MatrixMesh.from_triangles(p, Delaunay(p).simplices)


def test_matrix_transfer_is_exact_for_fields_piecewise_constant_on_the_coarse_cells() -> None:
    coarse, fine = _mesh(8, 1), _mesh(37, 2)
    vc = np.random.default_rng(3).normal(size=(coarse.centers.shape[0], 2))
    vf = vc[acc.locate(coarse, fine.centers)]
    assert acc.matrix_error(coarse, fine, vc, vf, linear_correction=False) < 1e-14
    assert acc.matrix_error(coarse, fine, vc + 1e-3, vf, linear_correction=False) > 1e-4


def test_matrix_transfer_is_exact_for_linear_and_second_order_for_smooth_fields() -> None:
    def lin(x):
        return 2.0 + 3.0 * x[:, 0] - 1.5 * x[:, 1]

    def smooth(x):
        return np.sin(2.0 * x[:, 0]) * np.cos(1.5 * x[:, 1]) + 1.0

    coarse, fine = _mesh(10, 4), _mesh(31, 5)
    assert acc.matrix_error(coarse, fine, lin(coarse.centers), lin(fine.centers)) < 1e-13
    plain = acc.matrix_error(coarse, fine, lin(coarse.centers), lin(fine.centers), linear_correction=False)
    assert plain > 1e-5  # the O(h_fine) centroid shift the correction removes
    errs = []
    for n in (6, 12, 24):
        c, f = _mesh(n, n), _mesh(3 * n + 1, n + 1)
        errs.append(acc.matrix_error(c, f, smooth(c.centers), smooth(f.centers)))
    rates = [math.log2(a / b) for a, b in zip(errs, errs[1:])]
    assert min(rates) > 1.7, (errs, rates)
    # a coarse cell without fine centroids (the "coarse" mesh finer there) samples the fine field
    assert acc.matrix_error(fine, coarse, lin(fine.centers), lin(coarse.centers)) < 1e-12


def test_displacements_are_compared_modulo_a_rigid_motion() -> None:
    coarse, fine = _mesh(9, 6), _mesh(29, 7)

    def u(x):
        return np.column_stack([1e-3 * x[:, 0] ** 2 - 2e-3 * x[:, 1], 3e-3 * x[:, 0] * x[:, 1] + 1.0])

    def rigid(x):  # translation + small rotation about (0.3, 0.8)
        return np.column_stack([0.02 - 0.01 * (x[:, 1] - 0.8), -0.03 + 0.01 * (x[:, 0] - 0.3)])

    plain = acc.matrix_error(coarse, fine, u(coarse.centers), u(fine.centers), rigid=True)
    moved = acc.matrix_error(coarse, fine, u(coarse.centers) + rigid(coarse.centers), u(fine.centers), rigid=True)
    assert moved == pytest.approx(plain, abs=1e-12)
    assert acc.matrix_error(coarse, fine, u(coarse.centers) + rigid(coarse.centers), u(fine.centers)) > 1e-2


def test_fracture_transfer_and_nearest_segment() -> None:
    # coarse: a polyline of 5 segments; fine: 23 segments along the same line, not nested
    s = np.linspace(0.0, 1.0, 6)
    a = np.array([0.0, 0.0])
    d = np.array([3.0, 1.0])
    coarse = acc.FractureMesh(np.hstack([a + np.outer(s[:-1], d), a + np.outer(s[1:], d)]))
    sf = np.sort(np.r_[0.0, np.random.default_rng(0).uniform(0.01, 0.99, 22), 1.0])
    fine = acc.FractureMesh(np.hstack([a + np.outer(sf[:-1], d), a + np.outer(sf[1:], d)]))
    owner, dist = acc.nearest_segment(coarse.segments, fine.centers)
    assert dist.max() < 1e-12
    vc = np.arange(5.0) + 1.0
    assert acc.fracture_error(coarse, fine, vc, vc[owner]) < 1e-14
    assert acc.fracture_error(coarse, fine, 1.1 * vc, vc[owner]) == pytest.approx(0.1)
    idx, dist = acc.nearest_segment(coarse.segments, np.array([[0.0, 1.0], [4.0, 1.0]]))
    assert idx.tolist() == [0, 4]
    assert dist[0] == pytest.approx(abs(3.0 * 1.0) / math.hypot(3.0, 1.0))
    assert dist[1] == pytest.approx(1.0)


# --------------------------------------------------------------------------------------------
# keys, plan, caching
# --------------------------------------------------------------------------------------------
def test_run_keys_hash_the_resolved_scene() -> None:
    s = load_scene_text(TINY)
    plan = acc.scene_plan(s, "tiny", ladder=(1.0, 0.5), groups=("h_fracture",))
    keys = [acc.run_key(acc._job(plan, c)) for c in plan.configs]
    assert len(set(keys)) == 2  # base (factor 1) and reference
    again = acc.scene_plan(load_scene_text(TINY), "tiny", ladder=(1.0, 0.5), groups=("h_fracture",))
    assert [acc.run_key(acc._job(again, c)) for c in again.configs] == keys
    other = acc.scene_plan(s.replace(**{"fracture.friction": 0.5}), "tiny", ladder=(1.0, 0.5), groups=("h_fracture",))
    assert not set(acc.run_key(acc._job(other, c)) for c in other.configs) & set(keys)
    full = acc.scene_plan(s, "tiny")
    assert {c.group for c in full.configs} == {"reference", "base", "solver_base", *acc.GROUPS}
    solver = [c for c in full.configs if c.group in acc.SOLVER_GROUPS]
    assert all(dict(c.overrides)["mesh.h_fracture"] == 16.0 for c in solver)
    assert full.reference.overrides == (("mesh.h_fracture", 2.0),)
    tips = [dict(c.overrides) for c in full.configs if c.group == "tip_refinement"]
    assert sorted((o["mesh.h_fracture"], o["mesh.tip_refinement"]) for o in tips) == sorted(
        (f * s.mesh.h_fracture, t) for f in acc.TIP_FACTORS for t in acc.TIP_REFINEMENTS if t != s.mesh.tip_refinement)


def test_adapt_group_runs_one_adaptation_step() -> None:
    s = load_scene_text(TINY)
    plan = acc.scene_plan(s, "tiny", ladder=(1.0, 0.5), groups=("adapt",))
    ad = [c for c in plan.configs if c.group == "adapt"]
    assert sorted((dict(c.overrides)["mesh.h_fracture"], c.adapt, c.adapt_weights) for c in ad) == sorted(
        (f * 8.0, q, w) for f in acc.ADAPT_FACTORS for q in acc.ADAPT_FRACTIONS
        for w in ((), (("fracture_mechanics", acc.ADAPT_FRACTURE_WEIGHT),)))
    # only the adaptation runs carry the key: the cache keys of every other run stay as they were
    assert all(("adapt" in acc._job(plan, c)) == (c.group == "adapt") for c in plan.configs)
    cfg = next(c for c in ad if c.adapt == 0.5 and dict(c.overrides)["mesh.h_fracture"] == 8.0 and not c.adapt_weights)
    start, _ = acc._run_scene(acc._job(plan, plan.configs[1]))  # the base: h_fracture 8, no adaptation
    result, arrays = acc._run_scene(acc._job(plan, cfg))
    info = result["adapt"]
    assert info["remeshed"] and info["before"]["matrix_cells"] == start["cells"]
    assert result["cells"] == info["after"]["matrix_cells"] > start["cells"]
    assert info["after"]["estimate"] < info["before"]["estimate"]
    assert result["status"] == "ok" and arrays["centers"].shape[0] == result["cells"]
    # the split counts both levels' work
    assert result["seconds"]["mesh"] > start["seconds"]["mesh"] > 0
    assert result["seconds"]["total"] >= sum(result["seconds"][k] for k in ("mesh", "discretize", "assemble", "solve"))


def test_cached_runs_are_not_run_again(tmp_path: Path) -> None:
    s = load_scene_text(TINY)
    plan = acc.scene_plan(s, "tiny", ladder=(1.0, 0.5), groups=("newton_tolerance",))
    calls: list[str] = []

    def fake(job, key, cache, timeout):
        calls.append(key)
        res = {"status": "ok", "job": job, "seconds": {"total": 1.0}}
        (cache / f"{key}.json").write_text(json.dumps(res))
        return res

    first = acc.run_study(plan, tmp_path, launch=fake, progress=False)
    assert len(calls) == len({r.key for r in first}) and all(r.new for r in first)
    second = acc.run_study(plan, tmp_path, launch=fake, progress=False)
    assert len(calls) == len({r.key for r in first}) and not any(r.new for r in second)
    acc.run_study(plan, tmp_path, launch=fake, progress=False, fresh=True)
    assert len(calls) == 2 * len({r.key for r in first})
    # a failed run is retried
    bad = first[0].key
    (tmp_path / f"{bad}.json").write_text(json.dumps({"status": "failed", "error": "x"}))
    acc.run_study(plan, tmp_path, launch=fake, progress=False)
    assert calls[-1] == bad


# --------------------------------------------------------------------------------------------
# a tiny end-to-end study (real subprocesses)
# --------------------------------------------------------------------------------------------
def _args(**kw) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    acc.add_arguments(parser)
    argv = [kw.pop("scene")]
    for k, v in kw.items():
        flag = "--" + k.replace("_", "-")
        if v is True:
            argv.append(flag)
        elif isinstance(v, list):
            argv += [flag, *map(str, v)]
        else:
            argv += [flag, str(v)]
    return parser.parse_args(argv)


def test_tiny_study_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY)
    out, cache = tmp_path / "out", tmp_path / "cache"
    args = _args(scene=str(scene), out=str(out), cache=str(cache), levels=[1, 0.5], groups=["h_fracture"])
    assert acc.main(args) == 0
    text = capsys.readouterr().out
    assert "2 runs (2 new, 0 cached" in text
    table = json.loads((out / "tiny.json").read_text())
    rows = {r["label"]: r for r in table["rows"]}
    assert set(rows) == {"h_fracture=4", "h_fracture=8", "base (scene as given)"}  # 8 = base: one run
    assert rows["h_fracture=4"]["reference"] and rows["h_fracture=4"]["err_u0_far"] == 0.0
    base = rows["base (scene as given)"]
    assert base["status"] == "ok" and base["cells"] > 0 and base["unknowns"] > base["cells"]
    assert base["t_total"] >= base["t_solve"] > 0 and base["peak_rss_mb"] > 50
    for m in ("u0_far", "traction_n", "traction_t", "aperture", "pressure"):
        assert 0 < base[f"err_{m}"] < 1, (m, base[f"err_{m}"])
    assert base["open"] + base["stick"] + base["slip"] == base["fracture_cells"]
    assert table["meta"]["machine"]["cores"] >= 1
    assert (out / "tiny.csv").read_text().startswith("group,label,key,status")
    assert (out / "tiny_u0_far.png").is_file() and (out / "tiny_aperture.png").is_file()
    # resume: nothing new
    assert acc.main(args) == 0
    assert "2 runs (0 new, 2 cached" in capsys.readouterr().out


def test_verification_case_runs_and_orders(tmp_path: Path) -> None:
    from refstate_dfm.studies.verification_cases import CASES

    plan = acc.case_plan(["mandel"])
    plan.configs = [c for c in plan.configs if c.label == "default" and c.level in CASES["mandel"].levels[:2]]
    records = acc.run_study(plan, tmp_path, progress=False)
    rows = acc._case_rows(records)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert rows[0]["order_p"] is None and rows[1]["order_p"] >= CASES["mandel"].expected_order["p"]
    assert rows[1]["err_u"] < rows[0]["err_u"]


# --------------------------------------------------------------------------------------------
# the checked-in artefacts
# --------------------------------------------------------------------------------------------
def test_checked_in_tables_agree_with_the_verification_tests(repo_root: Path) -> None:
    from refstate_dfm.studies.verification_cases import CASES

    data = repo_root / "docs" / "data" / "accuracy"
    sc = json.loads((data / "salt_cove.json").read_text())
    ladder = sorted({r["h_fracture"] for r in sc["rows"] if r["group"] in ("h_fracture", "reference")})
    assert ladder[0] == min(r["h_fracture"] for r in sc["rows"]) and len(ladder) >= 4
    assert sum(r["reference"] for r in sc["rows"]) == 1
    assert all(r["status"] in ("ok", "not_converged") for r in sc["rows"]), \
        [r["label"] for r in sc["rows"] if r["status"] == "failed"]
    ver = json.loads((data / "verification.json").read_text())
    cases = {r["case"] for r in ver["rows"]}
    assert len(cases) >= 2
    for case in cases:
        spec = CASES[case]
        default = sorted((r for r in ver["rows"] if r["case"] == case and r["variant"] == "default"),
                         key=lambda r: r["level"])
        assert len(default) >= 2
        for name, bound in spec.expected_order.items():
            orders = [r[f"order_{name}"] for r in default[1:]]
            assert all(o is not None and o >= bound for o in orders), (case, name, orders, bound)
    page = (repo_root / "docs" / "accuracy_cost.md").read_text()
    for fig in sorted((repo_root / "docs" / "figures" / "accuracy").glob("*.png")):
        assert f"figures/accuracy/{fig.name}" in page, fig.name

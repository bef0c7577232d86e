"""Scaling diagnostics of the Newton Jacobian (``refstate_dfm.solvers.diagnostics``, issue 9)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.model import build
from refstate_dfm.solvers.diagnostics import COND_WARN, DENSE_MAX, SPAN_WARN, condition_1, scaling_report

sys.path.insert(0, str(Path(__file__).parent))
from test_initializer import BASE, FRACTURES, scene  # noqa: E402

MECH = "[effects]\nflow = false\nmechanics = true\ncontact = true\nfriction = true"


def _plant(model, unknown: str, factor: float) -> None:
    """Measure ``unknown`` in units 1/factor: J -> J S, D -> D S (S = factor on that block).

    This is a mis-scaled unknown that the model's nondimensionalization knows about, so the
    matrix Newton solves, R J S (D S)^-1 = R J D^-1, is unchanged."""
    s = np.ones(model.unknowns.total)
    sl = model.unknowns.slice(unknown)
    s[sl] = factor
    assemble, scale = model.assemble, model.increment_scale

    def planted(dx, *args, **kw):
        r, j = assemble(dx * s, *args, **kw)
        return r, (sps.csr_matrix(j) @ sps.diags(s)).tocsr()

    model.assemble = planted
    model.increment_scale = lambda: scale() * s


def test_planted_mis_scaling_is_flagged_raw_and_not_after_scaling() -> None:
    """Mechanics with contact: no warning as built. With the contact traction measured in
    units 1e-12 t_char the raw block magnitudes span > 1e10 and the raw condition exceeds
    1e12; the scaled matrix (R J D^-1) is the same as before (to round-off), without warnings."""
    clean = build(scene(hf=10.0, extra=MECH))
    ref = clean.zero_reference()
    base = scaling_report(clean, ref, 1.0)
    print("\n" + base.table())
    assert base.warnings == []
    planted = build(scene(hf=10.0, extra=MECH))
    _plant(planted, "lambda", 1e12)
    rep = scaling_report(planted, ref, 1.0)
    print(rep.table())
    raw = [w for w in rep.warnings if w.startswith("raw")]
    assert any("span" in w and "lambda" in w for w in raw), rep.warnings
    assert any("whole Jacobian" in w for w in raw), rep.warnings
    assert rep.span[0] > SPAN_WARN and rep.condition_total[0] > COND_WARN
    assert not [w for w in rep.warnings if w.startswith("scaled")]
    assert rep.span[1] == pytest.approx(base.span[1], rel=1e-9)
    assert rep.condition_total[1] == pytest.approx(base.condition_total[1], rel=1e-6)
    blk = {(b.equation, b.unknown): b for b in rep.blocks}
    assert blk[("force_balance", "lambda")].max_abs_raw == pytest.approx(
        1e12 * {(b.equation, b.unknown): b for b in base.blocks}[("force_balance", "lambda")].max_abs_raw)
    d = rep.to_dict()
    assert set(d) == {"blocks", "condition", "condition_total", "span", "warnings", "singular_blocks"}
    json.dumps(d)  # serializable


@pytest.mark.parametrize("n", [40, 400])
def test_condition_estimate_matches_numpy(n: int) -> None:
    """Dense path (n <= DENSE_MAX): numpy.linalg.cond(A, 1) itself. Estimated path: Higham's
    block 1-norm estimator (onenormest, t = 2) is a lower bound of |A^-1|_1, in practice within
    a factor 3 (Higham & Tisseur 2000); here it is checked against the exact value."""
    rng = np.random.default_rng(7)
    a = sps.random(n, n, density=0.05, random_state=rng) + sps.diags(rng.uniform(0.01, 10.0, n))
    a = sps.csr_matrix(a) @ sps.diags(np.logspace(0, 6, n))  # condition ~1e6-1e8
    exact = np.linalg.cond(a.toarray(), 1)
    est = condition_1(a)
    print(f"\nn = {n}: cond_1 exact {exact:.4e}, estimate {est:.4e} (ratio {est / exact:.3f})")
    if n <= DENSE_MAX:
        assert est == pytest.approx(exact, rel=1e-12)
    else:
        assert exact / 3.0 <= est <= exact * (1 + 1e-8)
    assert condition_1(sps.csr_matrix((n, n))) == float("inf")  # singular


def test_cli_diagnostics_flag_writes_the_key(tmp_path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(BASE.format(fractures=FRACTURES, hf=10.0, extra=""))
    r = subprocess.run([sys.executable, "-m", "refstate_dfm", "init", str(path), "--diagnostics", "--json",
                        "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    saved = json.loads((tmp_path / "out" / "summary.json").read_text())
    for d in (s["diagnostics"], saved["diagnostics"]):
        assert {"blocks", "condition", "condition_total", "warnings"} <= set(d)
        assert d["condition_total"]["scaled"] > 0
    assert "cond_1 raw" in r.stderr  # the table (stdout holds only the JSON)

"""The constitutive layer is the single source of the laws (issue 13):

* structural: no production module outside ``constitutive/`` forms a law expression (an offset
  by the reference aperture, the residual aperture, the reference porosity or the Biot modulus,
  or a clip of such an expression) — checked on the syntax trees of the sources;
* behavioural: every law of the scene is called by the model's residual and fields (spy laws
  registered under new names and selected by the scene record their calls), and what
  ``model.fields`` reports is what the laws returned;
* the scene's law names reach the model, and ``rd.laws()`` lists them.
"""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

import refstate_dfm as rd
from refstate_dfm.constitutive import QUANTITIES, get_law, unregister_law
from refstate_dfm.model import build
from refstate_dfm.scene import load_scene_text
from scenes import basin

SRC = Path(__file__).resolve().parents[1] / "src" / "refstate_dfm"
LAW_INPUTS = {"reference_aperture", "residual_aperture", "a_mech0", "a_res", "phi0", "biot_modulus_inv", "minv"}


def _names(node: ast.AST) -> set[str]:
    out = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Name):
            out.add(n.id)
        elif isinstance(n, ast.Attribute):
            out.add(n.attr)
    return out


def law_expressions(path: Path) -> list[str]:
    """``a + b`` / ``a - b`` with a law input on one side, and max/min/clip calls of such inputs."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    hits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub)):
            used = (_names(node.left) | _names(node.right)) & LAW_INPUTS
            if used:
                hits.append(f"{path.relative_to(SRC)}:{node.lineno}: {ast.unparse(node)[:90]}")
        elif isinstance(node, ast.Call):
            fn = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if fn in ("maximum", "minimum", "clip", "max") and set().union(*map(_names, node.args)) & LAW_INPUTS:
                hits.append(f"{path.relative_to(SRC)}:{node.lineno}: {ast.unparse(node)[:90]}")
    return hits


def test_no_law_expression_outside_the_constitutive_layer() -> None:
    hits = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC)
        if rel.parts[0] in ("constitutive", "studies", "verification"):
            continue  # the layer itself; post-processing of studies and closed forms
        hits += law_expressions(path)
    assert not hits, "law expressions outside constitutive/:\n" + "\n".join(hits)


def test_the_structural_check_sees_a_planted_law(tmp_path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy as np\n\ndef a(j, p):\n    return np.maximum(j + p.reference_aperture, 0.0)\n")
    (tmp_path / "ok.py").write_text("def s(p):\n    return 2.0 / p.residual_aperture\n")
    global SRC
    old, SRC = SRC, tmp_path
    try:
        assert len(law_expressions(bad)) == 2  # the offset and its clip
        assert not law_expressions(tmp_path / "ok.py")  # a scale is not a law
    finally:
        SRC = old


SCENE = basin('[rock]\nreference_porosity = "stress"')


@pytest.fixture
def spies():
    """Every quantity's law wrapped in a spy registered as 'spy' (the scene selects them)."""
    calls: dict[str, list] = {q: [] for q in QUANTITIES}
    names = {}
    for q, spec in QUANTITIES.items():
        base = get_law(q, "stress" if q == "matrix.reference_porosity" else spec.default)

        def spy(primary, _q=q, _base=base, **kw):
            out = _base(primary, **kw)
            calls[_q].append(out)
            return out

        rd.register_law(q, "spy", spy)
        names[spec.scene_key] = "spy"
    yield calls, names
    for q in QUANTITIES:
        unregister_law(q, "spy")


def test_the_model_calls_every_law_and_reports_what_they_return(spies) -> None:
    calls, names = spies
    model = build(load_scene_text(SCENE, overrides=names))
    assert set(model.laws.names().values()) == {"spy"}
    init = model.initialize(max_iterations=3)
    for q in QUANTITIES:
        if q not in ("matrix.stress", "fluid.viscosity"):  # mu(T): only with the thermal effect (below)
            assert calls[q], f"the residual never called the {q} law"
    assert not calls["fluid.viscosity"]
    for v in calls.values():
        v.clear()
    f = model.fields(init.reference)
    assert calls["matrix.stress"], "fields did not call the stress law"
    np.testing.assert_array_equal(f["stress"], calls["matrix.stress"][-1])
    def value(x):
        return np.asarray(getattr(x, "val", x))

    # (the porosity and apertures are evaluated at the state and at the "previous" one, which
    # for a field are the same state)
    np.testing.assert_array_equal(f["porosity"], value(calls["matrix.porosity"][-1]))
    np.testing.assert_array_equal(f["aperture_hydr"], value(calls["fracture.aperture_hydr"][-1]))
    np.testing.assert_array_equal(f["fracture_permeability"], value(calls["fracture.permeability"][-1]))


def test_the_thermal_effect_calls_the_viscosity_law(spies) -> None:
    """With the thermal effect the flow's mobility takes mu(T) from the scene's viscosity law."""
    calls, names = spies
    for v in calls.values():
        v.clear()
    model = build(load_scene_text(SCENE, overrides={**names, "effects.thermal": True}))
    res = model.solve_step(model.zero_reference().updated(model.reference_guess()), 3.15e7)
    assert res.converged
    assert calls["fluid.viscosity"], "the residual never called the fluid.viscosity law"
    assert calls["fluid.density"] and calls["fluid.mobility"]


def test_the_spied_model_equals_the_default_one(spies) -> None:
    """The spies change nothing: same fields as the scene's default laws (reference porosity
    "stress" in both). The density spy is left out: with a density law other than the
    exponential one the flow uses the cell form of gravity (no exact pressure potential)."""
    calls, names = spies
    names = {k: v for k, v in names.items() if k != "fluid.density_law"}
    a = build(load_scene_text(SCENE, overrides=names))
    b = build(load_scene_text(SCENE), mdg=a.mdg)
    fa, fb = a.fields(a.initialize().reference), b.fields(b.initialize().reference)
    for k in fb:
        np.testing.assert_array_equal(fa[k], fb[k], err_msg=k)

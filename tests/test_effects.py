"""Effects registry: active sets, impossible combinations, the union of unknowns."""
from __future__ import annotations

import pytest

from lattice import NETWORKS, lattice_mesh
from refstate_dfm.equations.effects import EffectError, layout, operators_needed, resolve
from refstate_dfm.grids.mdgrid import build_mdgrid

ALL = dict(mechanics=True, flow=True, contact=True, friction=True, dilation=True, gravity=True,
           fluid_compressibility=True)


def test_resolve_and_reject() -> None:
    assert set(resolve(ALL, True)) == set(ALL)
    for bad, words in [(dict(ALL, contact=False), "friction without contact"),
                       (dict(ALL, friction=False), "dilation without friction"),
                       (dict(ALL, mechanics=False), "contact without mechanics"),
                       (dict(ALL, flow=False), "fluid_compressibility without flow")]:
        with pytest.raises(EffectError, match=words):
            resolve(bad, True)
    with pytest.raises(EffectError, match="needs fractures"):
        resolve(ALL, False)
    with pytest.raises(EffectError, match="unknown effects"):
        resolve({"mechanics": True, "heat": True}, False)


@pytest.mark.parametrize("case", ["no_fracture", "mechanics_only", "flow_only", "full"])
def test_layout_has_exactly_the_expected_variables(case: str) -> None:
    mdg = build_mdgrid(lattice_mesh([] if case == "no_fracture" else NETWORKS["X"]), (0.0, 0.0, 1.0, 1.0))
    switches = {
        "no_fracture": dict(mechanics=True, flow=True, gravity=True),
        "mechanics_only": dict(mechanics=True, contact=True, friction=True),
        "flow_only": dict(flow=True, gravity=True, fluid_compressibility=True),
        "full": ALL,
    }[case]
    eff = resolve(switches, case != "no_fracture")
    unknowns, equations = layout(eff, mdg)
    expected = {
        "no_fracture": {"u", "p"},
        "mechanics_only": {"u", "u_m", "lambda"},
        "flow_only": {"p", "p_f", "v_m"},
        "full": {"u", "u_m", "lambda", "p", "p_f", "v_m"},
    }[case]
    assert set(unknowns.names) == expected
    assert unknowns.total == equations.total
    nc, nf = mdg.matrix.num_cells, mdg.fracture.num_cells
    d = unknowns.as_dict()
    assert d.get("u", 2 * nc) == 2 * nc and d.get("lambda", 2 * nf) == 2 * nf
    assert d.get("u_m", 4 * nf) == 4 * nf and d.get("v_m", 2 * nf) == 2 * nf
    ops = operators_needed(eff)
    assert ("mpfa" in ops) == ("p" in expected) and ("mpsa" in ops) == ("u" in expected)
    assert ("biot" in ops) == ({"u", "p"} <= expected)

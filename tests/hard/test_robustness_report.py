"""`refstate-dfm study robustness` (issue 9, item 4) on two fast cases: the table, the JSON and
the docs page between its markers, and the exit codes."""
from __future__ import annotations

import json

import pytest

from refstate_dfm.cli import main
from refstate_dfm.studies import hard_cases, robustness
from refstate_dfm.studies.hard_cases import CASES, Expect, HardCase

FAST = ["near_zero_normal_traction", "zero_friction"]


def test_report_writes_the_table_and_json(tmp_path, capsys) -> None:
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "robustness.md").write_text(f"# R\n\nbefore\n\n{robustness.BEGIN}\nold\n{robustness.END}\n\nafter\n")
    code = main(["study", "robustness", "--cases", *FAST, "--docs", "--docs-dir", str(docs)])
    out = capsys.readouterr().out
    print(out)
    assert code == 0
    for name in FAST:
        assert f"| `{name}` |" in out
    assert "2/2 cases as expected" in out
    page = (docs / "robustness.md").read_text()
    assert page.startswith("# R\n\nbefore\n\n") and page.endswith("\n\nafter\n") and "old" not in page
    assert page.count("| `") == 2 and "initializer its" in page and "cores" in page
    data = json.loads((docs / "data" / "robustness.json").read_text())
    assert [c["name"] for c in data["cases"]] == FAST
    for c in data["cases"]:
        assert c["converged"] and c["as_expected"] and c["contact_violation"] <= 1e-6
        assert {"initializer_iterations", "newton_iterations", "cuts", "flips", "frozen", "seconds",
                "feature"} <= set(c)
    assert data["machine"]["cpus"] >= 1


def test_report_exit_code_1_when_a_case_is_not_as_expected(monkeypatch, capsys) -> None:
    base = CASES["near_zero_normal_traction"]
    wrong = HardCase("wrong_expectation", "a converging scene that claims to fail", "test of the exit code",
                     base.scene, "none", Expect("raises", "SceneError", "nothing"))
    monkeypatch.setitem(hard_cases.CASES, wrong.name, wrong)
    code = main(["study", "robustness", "--cases", "wrong_expectation", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 1
    assert data["cases"][0]["outcome"] == "converged" and not data["cases"][0]["as_expected"]
    assert "expected raises SceneError" in data["cases"][0]["notes"][0]


def test_unknown_case_and_missing_markers_exit_2(tmp_path, capsys) -> None:
    assert main(["study", "robustness", "--cases", "no_such_case"]) == 2
    assert "no_such_case" in capsys.readouterr().err
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "robustness.md").write_text("# no markers\n")
    assert main(["study", "robustness", "--cases", FAST[0], "--docs", "--docs-dir", str(docs)]) == 2
    assert "markers" in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--list"])
def test_list(flag, capsys) -> None:
    assert main(["study", "robustness", flag]) == 0
    out = capsys.readouterr().out
    assert all(f"{n}:" in out for n in CASES)

"""The robustness study (``refstate-dfm study robustness``): every named hard case, converged or failed by name.

Runs the cases of :data:`refstate_dfm.studies.hard_cases.CASES` (all, or ``--cases a b``) with
a progress bar on stderr and prints one table row per case: the feature it relies on, the
expected and the actual outcome, initializer iterations, Newton iterations, pseudo-time-step
cuts, contact-state flips, frozen cells, the largest contact-condition violation, the
rigid-mode reaction relative to the load and the seconds. ``--ablate`` reruns each case with
each switchable solver feature off (line search,
cycling guard, step cuts, return map) and reports what happens. ``--docs`` writes
``docs/data/robustness.json`` and the table into ``docs/robustness.md`` between the markers
``<!-- robustness:begin -->`` / ``<!-- robustness:end -->``. Exit code 0 when every case has
its expected outcome, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from . import StudyError

BEGIN, END = "<!-- robustness:begin -->", "<!-- robustness:end -->"

#: --ablate: (label, scene overrides) switching one solver feature off
ABLATIONS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("no line search", {"solver.line_search": False}),
    ("no cycling guard", {"solver.freeze_after": 0}),
    ("guard never released", {"solver.release_after": 0}),
    ("no step cuts", {"initialization.max_step_cuts": 0}),
    ("complementarity form", {"solver.tangential_form": "complementarity"}),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this study's command-line arguments to ``parser``."""
    parser.add_argument("--cases", nargs="+", metavar="NAME", help="run only these cases (default: all)")
    parser.add_argument("--ablate", action="store_true",
                        help="also rerun every case with each switchable solver feature off")
    parser.add_argument("--docs", action="store_true",
                        help="write docs/data/robustness.json and the table into docs/robustness.md")
    parser.add_argument("--docs-dir", type=Path, default=Path("docs"), metavar="DIR",
                        help="the documentation directory for --docs (default: ./docs)")
    parser.add_argument("--json", action="store_true", help="print the JSON results on stdout instead of the table")
    parser.add_argument("--list", action="store_true", help="list the cases and exit")


def machine() -> dict[str, Any]:
    """What the numbers were measured on."""
    import numpy
    import scipy

    from ..solvers.linear import pardiso_available

    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"platform": platform.platform(), "machine": platform.machine(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "load_average": load, "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__, "pardiso": pardiso_available(),
            "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())}


def _newton(r) -> str:
    return f"{r.newton_total} (max {max(r.newton_iterations)})" if r.newton_iterations else "0"


def table(results: list, ablations: dict[str, dict[str, Any]] | None = None) -> str:
    """The results as a Markdown table (plus the ablation table when given)."""
    head = ("| case | feature relied on | expected | outcome | as expected | initializer its | "
            "Newton its (max/step) | cuts | flips | frozen | max violation | rigid reaction | min angle | s |")
    rows = [head, "|" + "---|" * 14]
    for r in results:
        out = r.outcome + (f" ({r.error})" if r.error else "")
        viol = "–" if r.contact_violation is None else f"{r.contact_violation:.1e}"
        angle = "–" if r.min_angle_deg is None else f"{r.min_angle_deg:.1f}°"
        react = r.values.get("rigid_reaction")
        react = "–" if react is None else f"{react:.1e}"
        flips = str(r.flips)
        if "failed_step_cells_named" in r.values:  # the flips include the failed step's; its cells are named
            flips += f" (failed step: {r.values['failed_step_cells_named']} cells named)"
        rows.append(f"| `{r.name}` | {r.feature} | {r.expected.split(' /')[0]} | {out} | "
                    f"{'yes' if r.as_expected else '**no**'} | {r.initializer_iterations} | {_newton(r)} | "
                    f"{r.cuts} | {flips} | {r.frozen} | {viol} | {react} | {angle} | {r.seconds:.1f} |")
    text = "\n".join(rows)
    if ablations:
        labels = [a for a, _ in ABLATIONS]
        rows = ["| case | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
        for name, per in ablations.items():
            cells = []
            for a in labels:
                x = per[a]
                cells.append(f"{x['outcome']}{' (' + x['error'] + ')' if x['error'] else ''}"
                             f"{'' if x['as_expected'] else ' ✗'}, {x['newton_total']} Newton")
            rows.append(f"| `{name}` | " + " | ".join(cells) + " |")
        text += "\n\nWith one feature switched off (✗: not the expected outcome):\n\n" + "\n".join(rows)
    return text


def describe_cases(names: list[str]) -> str:
    """What each case is, why it is hard and what holds it (from the registry)."""
    from .hard_cases import CASES, FEATURES

    out = []
    for n in names:
        c = CASES[n]
        out.append(f"* **`{n}`**{' (regression from the property sweep)' if c.regression else ''}: {c.title}. "
                   f"*Hard because* {c.why}. *Held by* {c.feature} ({FEATURES[c.feature]}). "
                   f"*Expected:* {c.expect.describe()}"
                   + (f"; the variants must agree to {c.same_answer_tol:g}" if c.variants else "") + ".")
    return "\n".join(out)


def write_docs(docs: Path, results: list, ablations, info: dict[str, Any]) -> list[Path]:
    """docs/data/robustness.json and the table between the markers of docs/robustness.md."""
    data = docs / "data"
    data.mkdir(parents=True, exist_ok=True)
    js = data / "robustness.json"
    js.write_text(json.dumps({"machine": info, "cases": [r.to_dict() for r in results],
                              "ablations": ablations or {}}, indent=1) + "\n", encoding="utf-8")
    page = docs / "robustness.md"
    text = page.read_text(encoding="utf-8") if page.is_file() else f"# Robustness\n\n{BEGIN}\n{END}\n"
    if BEGIN not in text or END not in text:
        raise StudyError(f"{page}: the markers {BEGIN} / {END} are missing")
    m = info
    block = (f"{BEGIN}\n\n_Measured {m['date_utc']} UTC on {m['machine']}, {m['cpus']} cores (load "
             f"{m['load_average']}), Python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, "
             f"pardiso {'yes' if m['pardiso'] else 'no'}; `refstate-dfm study robustness"
             f"{' --ablate' if ablations else ''} --docs`._\n\n{table(results, ablations)}\n\n"
             f"### The cases\n\n{describe_cases([r.name for r in results])}\n\n{END}")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    page.write_text(head + block + tail, encoding="utf-8")
    return [js, page]


def main(args: argparse.Namespace) -> int:
    """Run the study from parsed arguments; return the exit code."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .hard_cases import CASES, run_hard_case

    if args.list:
        for name, case in CASES.items():
            print(f"{name}: {case.title} [{case.feature}; {case.expect.describe()}]")
        return 0
    names = list(args.cases or CASES)
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise StudyError(f"--cases: unknown hard case(s) {unknown}; known: {', '.join(CASES)}")
    runs = len(names) * (1 + (len(ABLATIONS) if args.ablate else 0))
    results, ablations = [], {}
    console = Console(stderr=True)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("hard cases", total=runs)
        for name in names:
            bar.update(task, description=f"hard case {name}")
            r = run_hard_case(name)
            results.append(r)
            bar.advance(task)
            console.print(f"{'ok ' if r.as_expected else 'NO '} {name}: {r.outcome}"
                          f"{' (' + r.error + ')' if r.error else ''}, {r.seconds:.1f} s", highlight=False)
            if args.ablate:
                per = {}
                for label, ov in ABLATIONS:
                    bar.update(task, description=f"hard case {name}, {label}")
                    a = run_hard_case(name, **ov)
                    per[label] = {"outcome": a.outcome, "error": a.error, "as_expected": a.as_expected,
                                  "newton_total": a.newton_total, "cuts": a.cuts, "flips": a.flips,
                                  "frozen": a.frozen, "seconds": round(a.seconds, 2)}
                    bar.advance(task)
                ablations[name] = per
    info = machine()
    if args.json:
        print(json.dumps({"machine": info, "cases": [r.to_dict() for r in results], "ablations": ablations},
                         indent=1))
    else:
        print(table(results, ablations or None))
        bad = [r for r in results if not r.as_expected]
        for r in bad:
            print(f"\nNOT AS EXPECTED {r.name}: {'; '.join(r.notes)}")
        print(f"\n{len(results) - len(bad)}/{len(results)} cases as expected")
    if args.docs:
        for p in write_docs(args.docs_dir, results, ablations or None, info):
            print(f"wrote {p}", file=sys.stderr)
    return 0 if all(r.as_expected for r in results) else 1

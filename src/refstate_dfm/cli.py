"""The ``refstate-dfm`` command line (DESIGN §7).

Subcommands: ``mesh SCENE`` (clean, mesh, build the grids), ``init SCENE`` (the initializer),
``run SCENE`` (initializer, then the forward schedule), ``demo`` (the Salt Cove
initialization at a modest resolution), ``ensemble SCENE`` (the scene's ``[ensemble]`` on
Dask, refstate_dfm.ensemble) and ``study accuracy|robustness`` (refstate_dfm.studies).

Exit codes follow the error hierarchy of :mod:`refstate_dfm.errors`, by class: bad input (an
:class:`~refstate_dfm.errors.InputError`, a missing file) exits with code 2 and one line
``refstate-dfm: error: ...`` on stderr; nothing is written to ``--out`` unless every stage
succeeded. An initializer that does not converge writes its summary and exits with code 1; a
solver failure (:class:`~refstate_dfm.errors.NumericalError`) that escapes a command exits with
code 1 and one line ``refstate-dfm: error: NewtonError: ...`` naming it. Nothing below this
module imports it.
"""
from __future__ import annotations

import argparse
import contextlib
import importlib.resources
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .data import DataError, synthetic_salt_cove_tables
from .errors import InputError, NumericalError
from .scene import Scene, load_scene, load_scene_text, parse_overrides, scene_from_dict

__all__ = ["main", "build_parser"]

PROG = "refstate-dfm"
#: the demo resolution (the paper uses 1 m / 30 m)
DEMO_OVERRIDES = {"mesh.h_fracture": 2.0, "mesh.h_far": 50.0}


class CLIError(InputError):
    """A user error detected by the command line itself (e.g. --out is a file)."""


#: errors that mean bad input (exit 2, one line): the library's input errors (``SceneError``,
#: ``DataError``, ``NetworkError``, ``MeshError``, ... all derive from InputError) and a missing file
INPUT_ERRORS: tuple[type[BaseException], ...] = (InputError, FileNotFoundError)


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
@contextlib.contextmanager
def _stdout_to_stderr(enabled: bool) -> Iterator[None]:
    """Send everything written to file descriptor 1 (also by C libraries such as gmsh) to
    stderr, so that ``--json`` leaves only the JSON on stdout."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


@contextlib.contextmanager
def _progress(enabled: bool, total: int) -> Iterator[Callable[[str], None]]:
    """A stage display on stderr (rich); ``advance(name)`` starts stage ``name``."""
    if not enabled:
        yield lambda name: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    progress = Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                        TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                        console=Console(stderr=True), transient=True)
    labels = {"clean": "cleaning the network", "mesh": "meshing (gmsh)",
              "grid": "building the split grid", "write": "writing files"}
    with progress:
        task = progress.add_task("starting", total=total)
        started = [0]

        def advance(name: str) -> None:
            if started[0]:
                progress.advance(task)
            started[0] += 1
            progress.update(task, description=labels.get(name, name))

        yield advance
        progress.update(task, completed=total)


def _check_out(out: Path | None) -> None:
    if out is not None and out.exists() and not out.is_dir():
        raise CLIError(f"--out {out} exists and is not a directory")


def _commit_dir(tmp: Path, out: Path) -> None:
    """Move the files of ``tmp`` into ``out`` (created if missing), replacing same-named files."""
    if not out.exists():
        os.replace(tmp, out)
        return
    for item in tmp.iterdir():
        target = out / item.name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(item, target)
    tmp.rmdir()


def _write_outputs(out: Path, summary: dict[str, Any],
                   writers: Sequence[Callable[[Path], list[Path] | Path]]) -> list[str]:
    """Run ``writers`` into a temporary directory beside ``out``, then move the files into
    ``out``; ``summary['files']`` lists the written names (and ``summary.json``)."""
    from .io.summary import write_summary

    out = out.expanduser().absolute()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        names: list[str] = []
        for write in writers:
            result = write(tmp)
            for p in result if isinstance(result, list) else [result]:
                names.append(Path(p).name)
        names.append("summary.json")
        summary["files"] = names
        write_summary(summary, tmp / "summary.json")
        _commit_dir(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return names


def _print_mesh_block(summary: dict[str, Any]) -> None:
    mesh, timings = summary["mesh"], summary["timings"]
    width = max(len(k) for k in mesh)
    print(f"mesh ({mesh.get('network_source', '?')} network)")
    for key, value in mesh.items():
        text = f"{value:.3g}" if isinstance(value, float) else str(value)
        print(f"  {key:<{width}}  {text}")
    print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items()))
    if summary.get("files"):
        print(f"wrote {', '.join(summary['files'])} to {summary['out']}")


def _mesh_job(scene: Scene, args: argparse.Namespace, extra: dict[str, Any]) -> dict[str, Any]:
    """Run the mesh stage for ``scene``, write the outputs, return the summary."""
    from .meshing import build_grid

    out = Path(args.out) if args.out else None
    _check_out(out)
    show = sys.stderr.isatty() and not args.json
    t0 = time.perf_counter()
    with _stdout_to_stderr(args.json), _progress(show, 4 if out else 3) as advance:
        mdg, report = build_grid(scene, quiet=True, on_stage=advance)
        summary: dict[str, Any] = {
            "version": __version__,
            "scene": scene.to_dict(),
            "scene_file": str(scene.path) if scene.path else None,
            "mesh": report.summary(),
            "timings": dict(report.timings),
            "cleaning": report.cleaning.to_dict() if report.cleaning is not None else {},
            "files": [],
            **extra,
        }
        summary["timings"]["total"] = time.perf_counter() - t0  # computation, before writing
        if out is not None:
            advance("write")
            from .io.plotting import plot_mesh, plot_network
            from .io.vtk import write_mdgrid

            box = scene.domain.box
            summary["out"] = str(out)
            _write_outputs(out, summary, [
                lambda d: write_mdgrid(mdg, d),
                lambda d: plot_network(report.network, d / "network.png", box=box),
                lambda d: plot_mesh(mdg, d / "mesh.png"),
            ])
    return summary


def _init_job(scene: Scene, args: argparse.Namespace, extra: dict[str, Any], forward: bool) -> dict[str, Any]:
    """Mesh, discretize, initialize (and run forward); write VTU, figures and summary.json."""
    from .io.summary import model_summary
    from .model import build

    out = Path(args.out) if args.out else None
    _check_out(out)
    show = sys.stderr.isatty() and not args.json
    t0 = time.perf_counter()
    with _stdout_to_stderr(args.json):
        from .indicators import WeightsError, adapt, error_indicators

        adapted = None
        if getattr(args, "adapt", False):  # solve, indicators, remesh once, re-initialize (indicators.adapt)
            with _iteration_display(show, scene.initialization.max_iterations) as on_iteration:
                try:
                    adapted = adapt(scene, target_error=args.target_error, weights=args.adapt_weights,
                                    on_iteration=on_iteration)
                except WeightsError as e:  # a weight naming no indicator block of the scene
                    raise CLIError(f"--adapt-weight: {e}") from e
            model, init, indicators = adapted.model, adapted.init, adapted.indicators
        else:
            model = build(scene, quiet=True)
            with _iteration_display(show, scene.initialization.max_iterations) as on_iteration:
                init = model.initialize(on_iteration=on_iteration)
            indicators = error_indicators(model, init.reference)
        run = model.run(init.reference) if forward and init.converged else None
        t = model.timings
        timings = {"mesh": t.get("mesh", 0.0), "discretize": t.get("discretize", 0.0),
                   "assemble": t.get("assemble", 0.0), "solve": t.get("solve", 0.0)}
        timings["total"] = time.perf_counter() - t0
        if run is not None:
            timings["run"] = t.get("run", 0.0)
        summary = model_summary(model, init, timings=timings, run=run, indicators=indicators,
                                adapt=None if adapted is None else adapted.summary())
        summary.update(extra)
        if getattr(args, "diagnostics", False):  # Jacobian scaling at X0 (solvers.diagnostics)
            from .solvers.diagnostics import scaling_report

            rep = scaling_report(model, init.reference, scene.initialization.pseudo_time_step)
            summary["diagnostics"] = rep.to_dict()
            print(rep.table(), file=sys.stderr if args.json else sys.stdout)
        if model.mesh_report is not None:
            summary["cleaning"] = model.mesh_report.cleaning.to_dict()
        if out is not None:
            summary["out"] = str(out)
            _write_outputs(out, summary, _init_writers(model, init, run, indicators))
    return summary


def _export_with_indicators(model: Any, ref: Any, d: Path, indicators: dict[str, np.ndarray]) -> list[Path]:
    """``model.export`` plus the error indicators as cell fields ``error_indicator_<quantity>``."""
    from .io.vtk import append_cell_data

    paths = model.export(ref, d)
    n = model.mdg.matrix.num_cells
    matrix = {f"error_indicator_{k}": v for k, v in indicators.items() if not k.startswith("fracture_")
              and np.size(v) == n}
    frac = {f"error_indicator_{k[len('fracture_'):]}": v for k, v in indicators.items() if k.startswith("fracture_")}
    for path in paths:
        data = matrix if path.name == "matrix.vtu" else frac if path.name == "fractures.vtu" else {}
        if data:
            append_cell_data(path, data)
    return paths


def _init_writers(model: Any, init: Any, run: Any,
                  indicators: dict[str, np.ndarray] | None = None) -> list[Callable[[Path], list[Path] | Path]]:
    from .io.plotting import network_bbox, plot_cell_field, plot_fracture_field, plot_history, plot_mesh

    f = model.fields(init.reference)
    mdg = model.mdg
    zoom = network_bbox(mdg.fracture.nodes, pad=0.15) if mdg.fracture.num_cells else None
    writers: list[Callable[[Path], list[Path] | Path]] = [
        lambda d: _export_with_indicators(model, init.reference, d, indicators or {}),
        lambda d: plot_history(init, d / "initializer.png"),
        lambda d: plot_mesh(mdg, d / "mesh.png"),
    ]
    if model.mesh_report is not None and getattr(model.mesh_report, "network", None) is not None:
        from .io.plotting import plot_network

        writers.append(lambda d: plot_network(model.mesh_report.network, d / "network.png", box=mdg.box))
    if "displacement" in f:
        u = np.linalg.norm(f["displacement"], axis=1)
        writers.append(lambda d: plot_cell_field(mdg, u, d / "displacement.png", label="|u0| [m]"))
        if zoom is not None:
            writers.append(lambda d: plot_cell_field(mdg, u, d / "displacement_zoom.png", label="|u0| [m]",
                                                     zoom_box=zoom))
    if "aperture_hydr" in f:
        writers.append(lambda d: plot_fracture_field(mdg, f["aperture_hydr"], d / "aperture.png",
                                                     label="hydraulic aperture [m]"))
    if "fracture_pressure" in f:
        writers.append(lambda d: plot_fracture_field(mdg, f["fracture_pressure"], d / "fracture_pressure.png",
                                                     label="fracture pressure [Pa]", cmap="plasma"))
    if "traction" in f:
        tn, tt = f["traction"][:, 1], f["traction"][:, 0]
        mu = np.broadcast_to(np.asarray(model.params.friction, dtype=float), tt.shape)  # may be per cell
        tend = np.where(mu > 0, np.abs(tt) / np.maximum(mu * np.abs(tn), 1e-300), 0.0)
        writers.append(lambda d: plot_fracture_field(mdg, np.minimum(tend, 1.0), d / "slip_tendency.png",
                                                     label="slip tendency |t_t| / (mu |t_n|)", cmap="cividis"))
    if run is not None:
        writers.append(lambda d: model.export(run.reference, d / "final", run.final.dx))
    return writers


@contextlib.contextmanager
def _iteration_display(enabled: bool, total: int) -> Iterator[Callable[[Any], None] | None]:
    """Initializer progress on stderr: iteration, increment, Newton iterations, open/stick/slip."""
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    progress = Progress(TextColumn("initializer"), BarColumn(), TextColumn("{task.description}"),
                        TimeElapsedColumn(), console=Console(stderr=True), transient=False)
    with progress:
        task = progress.add_task("starting", total=total)

        def on_iteration(h: Any) -> None:
            progress.update(task, advance=1, description=(
                f"it {h.iteration}: increment {h.increment_norm:.2e}, Newton {h.newton_iterations}, "
                f"open/stick/slip {h.open}/{h.stick}/{h.slip}"))

        yield on_iteration


def _print_init_block(summary: dict[str, Any]) -> None:
    print(f"initializer ({summary.get('method')}): {'converged' if summary['converged'] else 'NOT converged'}"
          f" — {summary['stop_reason']}")
    for it in summary["iterations"]:
        print(f"  it {it.get('iteration', '')}  increment {it['increment_norm']:.3e}  Newton {it['newton_iterations']}"
              f"  open/stick/slip {it['open']}/{it['stick']}/{it['slip']}  {it['seconds']:.2f} s")
    cs = summary.get("coarse_start")
    if cs:  # initialization.coarse_predictor
        print(f"  nested start (coarse_predictor {cs['factor']:g}): " + (
            f"failed, started plainly: {cs['failure']}" if cs["failure"] else
            f"{cs['matrix_cells']} coarse cells, Newton {cs['newton_iterations']}, {cs['seconds']:.2f} s (in it 1)"))
    fr = summary["fracture"]
    for key in ("aperture_mech", "aperture_hydr"):
        v = fr[key]
        if v["min"] is not None:
            print(f"  {key}: min {v['min']:.3e}  median {v['median']:.3e}  max {v['max']:.3e} m")
    print("dofs: " + ", ".join(f"{k} {v}" for k, v in summary["dofs"].items()))
    print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in summary["timings"].items()))
    if summary.get("run"):
        r = summary["run"]
        print(f"forward run: {r['steps']} steps to t = {r['end_time']:.4g} s, Newton {r['newton_iterations']}")
    if summary.get("files"):
        print(f"wrote {', '.join(summary['files'])} to {summary['out']}")


def _emit(summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        from .io.summary import dumps_summary

        print(dumps_summary(summary))
    elif "converged" in summary:
        _print_init_block(summary)
    else:
        _print_mesh_block(summary)


# --------------------------------------------------------------------------------------------
# subcommands
# --------------------------------------------------------------------------------------------
def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The scene overrides of ``--preset`` and ``--set`` (later ones win)."""
    preset = {"mesh.preset": args.preset} if getattr(args, "preset", None) else {}
    return {**preset, **parse_overrides(args.set)}


def _cmd_mesh(args: argparse.Namespace) -> int:
    scene = load_scene(args.scene, overrides=_overrides(args))
    _emit(_mesh_job(scene, args, {}), args.json)
    return 0


def _adapt_weights(items: Sequence[str] | None) -> dict[str, float]:
    """``--adapt-weight BLOCK=W`` (repeatable) as {block: weight}."""
    out: dict[str, float] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        try:
            w = float(value)
        except ValueError:
            w = float("nan")
        if not sep or not name.strip() or not (np.isfinite(w) and w >= 0):
            raise CLIError(f"--adapt-weight expects BLOCK=W with W a non-negative number, got {item!r}")
        out[name.strip()] = w
    return out


def _cmd_init_or_run(args: argparse.Namespace) -> int:
    if getattr(args, "adapt_weight", None) and not getattr(args, "adapt", False):
        raise CLIError("--adapt-weight needs --adapt")
    args.adapt_weights = _adapt_weights(getattr(args, "adapt_weight", None))
    if getattr(args, "target_error", None) is not None:
        if not getattr(args, "adapt", False):
            raise CLIError("--target-error needs --adapt")
        if not (args.target_error > 0 and np.isfinite(args.target_error)):
            raise CLIError(f"--target-error must be a positive number, got {args.target_error}")
    scene = load_scene(args.scene, overrides=_overrides(args))
    summary = _init_job(scene, args, {}, forward=args.command == "run")
    _emit(summary, args.json)
    return 0 if summary["converged"] else 1


def demo_scene(overrides: dict[str, Any] | None = None, *, synthetic: bool = False) -> tuple[Scene, str]:
    """The packaged Salt Cove scene at the demo resolution, and the network used
    (``"salt_cove"``, or ``"synthetic"`` when the data can be neither found nor downloaded, or
    when ``synthetic`` asks for the embedded network :func:`~refstate_dfm.data.synthetic_network`)."""
    resource = importlib.resources.files("refstate_dfm").joinpath("scenes/salt_cove.toml")
    text = resource.read_text(encoding="utf-8")
    merged = {**DEMO_OVERRIDES, **(overrides or {})}
    if not synthetic:
        try:
            return load_scene_text(text, base_dir=Path(str(resource)).parent, overrides=merged), "salt_cove"
        except DataError as e:
            print(f"{PROG}: Salt Cove network unavailable ({e}); using an embedded synthetic "
                  f"network instead", file=sys.stderr)
    return scene_from_dict(synthetic_salt_cove_tables(), overrides=merged), "synthetic"


def _cmd_demo(args: argparse.Namespace) -> int:
    overrides = _overrides(args)  # validate --set before any data lookup
    if args.preset:  # the preset's values replace the demo resolution; --set still wins
        from .presets import preset_overrides

        try:
            overrides = {**preset_overrides(args.preset), **overrides}
        except KeyError:
            pass  # an unknown name is reported by the scene parser (mesh.preset)
    _check_out(Path(args.out))
    scene, network = demo_scene(overrides)
    summary = _init_job(scene, args, {"demo": {"network": network, "stage": "init"}}, forward=False)
    _emit(summary, args.json)
    return 0 if summary["converged"] else 1


def _print_ensemble_block(summary: dict[str, Any]) -> None:
    where = f"scheduler {summary['scheduler']}" if summary.get("scheduler") else (
        f"{summary['workers']} worker(s)" if summary["workers"] else "this process")
    print(f"ensemble: {summary['samples']} samples, {summary['ok']} ok, {summary['failed']} failed "
          f"({summary['computed']} computed on {where}, {summary['cached']} from the cache) in "
          f"{summary['seconds']:.1f} s")
    for f in summary["failures"][:10]:
        why = f"{f['error_type']}: {f['error_message']}" if f["error_type"] else f["stop_reason"]
        print(f"  sample {f['sample']} failed: {why[:200]}")
    if len(summary["failures"]) > 10:
        print(f"  ... and {len(summary['failures']) - 10} more (summary.json)")
    outputs = summary.get("outputs", {})
    if outputs:
        width = max(len(k) for k in outputs)
        print(f"  {'output':<{width}}  {'mean':>11} {'std':>11} {'p05':>11} {'p95':>11}")
        for name, v in outputs.items():
            std = f"{v['std']:11.4g}" if v["std"] is not None else f"{'-':>11}"
            print(f"  {name:<{width}}  {v['mean']:11.4g} {std} {v['p05']:11.4g} {v['p95']:11.4g}")
    pd = summary.get("path_dependence")
    if pd:
        def fmt(x: Any) -> str:
            return "-" if x is None else f"{x:.3g}"

        print(f"path dependence (relative stress spread between path means): near {fmt(pd['spread_near'])}, "
              f"far {fmt(pd['spread_far'])}")
    if summary.get("files"):
        print(f"wrote {', '.join(summary['files'])} to {summary['out']}")


@contextlib.contextmanager
def _sample_display(enabled: bool) -> Iterator[Callable[[Any, int, int], None] | None]:
    """Ensemble progress on stderr: samples done, failures."""
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    progress = Progress(TextColumn("ensemble"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                        TextColumn("{task.description}"), TimeElapsedColumn(), console=Console(stderr=True))
    failed = [0]
    with progress:
        task = progress.add_task("", total=None)

        def on_sample(rec: Any, done: int, total: int) -> None:
            failed[0] += 0 if rec.ok else 1
            progress.update(task, completed=done, total=total,
                            description=f"{failed[0]} failed" if failed[0] else "")

        yield on_sample


def _cmd_ensemble(args: argparse.Namespace) -> int:
    from .ensemble import ensemble

    if args.workers is not None and args.scheduler is not None:
        raise CLIError("--workers and --scheduler are exclusive (a local cluster or an existing one)")
    if args.workers is not None and args.workers < 0:
        raise CLIError(f"--workers must be >= 0 (0: in this process, without Dask), got {args.workers}")
    if args.samples is not None and args.samples < 1:
        raise CLIError(f"--samples must be >= 1, got {args.samples}")
    scene = load_scene(args.scene, overrides=_overrides(args))
    if scene.ensemble is None:
        raise CLIError(f"{args.scene}: the scene has no [ensemble] table (samples, seed, sampler, "
                       f"[ensemble.parameters]; see refstate_dfm.ensemble.spec)")
    out = Path(args.out)
    _check_out(out)
    show = sys.stderr.isatty() and not args.json
    try:
        with _stdout_to_stderr(args.json), _sample_display(show) as on_sample:
            result = ensemble(scene, workers=args.workers, scheduler=args.scheduler, out=out, samples=args.samples,
                              progress=on_sample)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the finished samples are cached in {out / 'samples'}: run the same "
              f"command again to resume", file=sys.stderr)
        return 130
    summary = result.summary()
    if args.json:
        from .io.summary import dumps_summary

        print(dumps_summary(summary))
    else:
        _print_ensemble_block(summary)
    return 0 if not result.failures else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    parser = argparse.ArgumentParser(
        prog=PROG, description="Consistent reference-state initialization of fractured "
                               "poromechanics models (mixed-dimensional DFM).")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(p: argparse.ArgumentParser, out_default: str | None) -> None:
        p.add_argument("--out", metavar="DIR", default=out_default,
                       help="write VTU files, figures and summary.json here"
                            + (f" (default: {out_default})" if out_default else ""))
        p.add_argument("--json", action="store_true", help="print only the JSON summary on stdout")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scene key, e.g. --set mesh.h_fracture=2 (repeatable)")
        p.add_argument("--preset", metavar="NAME", default=None,
                       help="accuracy preset fast | balanced | accurate (mesh sizes and tolerances; "
                            "replaces the scene file's values, --set wins over it)")

    p = sub.add_parser("mesh", help="clean the network, mesh it and build the split grids",
                       description="Clean the fracture network, mesh with gmsh, build the split "
                                   "mixed-dimensional grid; print counts and quality.")
    p.add_argument("scene", metavar="SCENE", help="scene file (TOML)")
    common(p, None)
    p.set_defaults(func=_cmd_mesh)

    for name, short, long in (
            ("init", "mesh, discretize and run the initializer (X0)",
             "Mesh, discretize the scene's effects, reconstruct the reference state X0 (fixed point, "
             "paper Algorithm 1, or naive); write X0 as VTU, figures and summary.json."),
            ("run", "initializer, then the forward [simulation] schedule",
             "Initialize X0, then run the forward schedule of [simulation] (implicit Euler, "
             "optional injection) from it.")):
        p = sub.add_parser(name, help=short, description=long)
        p.add_argument("scene", metavar="SCENE", help="scene file (TOML)")
        p.add_argument("--diagnostics", action="store_true",
                       help="Jacobian scaling diagnostics at X0 (block magnitudes, condition estimates)")
        if name == "init":
            p.add_argument("--adapt", action="store_true",
                           help="solve, compute the error indicators, remesh once with sizes from them and "
                                "re-initialize (summary.json: the adapt block with both levels)")
            p.add_argument("--target-error", type=float, default=None, metavar="E",
                           help="with --adapt: the relative error estimate to aim for (default: half the "
                                "first level's estimate)")
            p.add_argument("--adapt-weight", action="append", default=None, metavar="BLOCK=W",
                           help="with --adapt: weight an indicator block (mechanics, fracture_mechanics, flow, "
                                "fracture_flow) in the size field, e.g. fracture_mechanics=10 to refine for the "
                                "contact tractions; repeatable")
        common(p, None)
        p.set_defaults(func=_cmd_init_or_run)

    p = sub.add_parser("demo", help="the Salt Cove initialization at a modest resolution",
                       description="Initialize the Salt Cove scene (h_fracture 2 m, h_far 50 m) and "
                                   "write figures and summary.json.")
    common(p, "out")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("ensemble", help="an ensemble of reference states: the scene's [ensemble] table on Dask",
                       description="Sample the scene's [ensemble] table (parameters, load paths), run every "
                                   "sample's initializer (and forward run) on Dask, and write ensemble.nc "
                                   "(xarray), statistics VTU, figures and summary.json. Finished samples are "
                                   "cached in OUT/samples: a rerun resumes. Exit 1 when a sample failed.")
    p.add_argument("scene", metavar="SCENE", help="scene file (TOML) with an [ensemble] table")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="Dask worker processes of a local cluster, one thread each (default: the cores; "
                        "0: in this process, without Dask)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://host:8786 (instead of --workers)")
    p.add_argument("--samples", type=int, default=None, metavar="N", help="override [ensemble] samples")
    common(p, "ensemble")
    p.set_defaults(func=_cmd_ensemble)

    from .studies import accuracy, robustness

    p = sub.add_parser("study", help="measured studies: accuracy vs cost, robustness of hard cases",
                       description="Run a study and write its tables and figures.")
    studies = p.add_subparsers(dest="study", required=True, metavar="STUDY")
    for module, short in ((accuracy, "what accuracy costs in time (error vs wall time, Pareto front)"),
                          (robustness, "the named hard cases: converged or failed by name")):
        name = module.__name__.rsplit(".", 1)[-1]
        q = studies.add_parser(name, help=short, description=(module.__doc__ or short).strip().splitlines()[0])
        module.add_arguments(q)
        q.set_defaults(func=module.main)
    return parser


def _one_line(error: BaseException) -> str:
    """The message of ``error`` on one line (its class name when it has none)."""
    return " ".join(str(error).split()) or type(error).__name__


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``refstate-dfm``; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except INPUT_ERRORS as e:
        print(f"{PROG}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except NumericalError as e:  # a solver failed: name the failure, no traceback
        print(f"{PROG}: error: {type(e).__name__}: {_one_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

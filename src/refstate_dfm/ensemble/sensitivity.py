"""Global sensitivity of ensemble outputs: Sobol' indices via SALib (first and total order).

The pipeline is ``saltelli_design`` -> run the model on every row of ``X`` -> ``sobol_indices``;
``convergence`` repeats the analysis on the first ``n`` base samples to check the indices
against the sample count. Everything numerical is SALib's; this module is glue (parameter
specs, failed samples, tables, datasets, figures).

**Design** (Saltelli 2002; Saltelli et al. 2010, CPC 181:259). Two independent matrices
``A`` and ``B`` of ``N`` base points each come from one scrambled Sobol' sequence in ``2D``
dimensions; ``AB_j`` is ``A`` with column ``j`` taken from ``B`` (and, for second order,
``BA_j`` is ``B`` with column ``j`` from ``A``). SALib stores them block-wise, one block per
base point ``i``::

    rows [A_i, AB_i1, ..., AB_iD, B_i]                   N (D + 2) model runs
    rows [A_i, AB_i1, ..., AB_iD, BA_i1, ..., BA_iD, B_i] N (2D + 2) runs (second order)

``N`` should be a power of 2 (balance of the Sobol' points; scipy warns otherwise).

**Estimators** (as in ``SALib.analyze.sobol``, outputs standardized first), with
``V = Var[f(A), f(B)]``::

    S1_j = mean( f(B) (f(AB_j) - f(A)) ) / V              Saltelli et al. 2010, Table 2 (b)
    ST_j = mean( (f(A) - f(AB_j))^2 ) / (2 V)             Jansen 1999 (Saltelli 2010, Table 2 (f))
    S2_jk = mean( f(BA_j) f(AB_k) - f(A) f(B) ) / V - S1_j - S1_k   Saltelli 2002

Confidence intervals are SALib's bootstrap over base points (``num_resamples`` resamples):
the half-width ``z_{(1+c)/2} * std`` of the resampled estimates. The bootstrap treats the base
points as i.i.d., so for scrambled Sobol' points it is conservative: the measured error of the
Ishigami indices falls faster than the interval (tests/test_sensitivity.py).

**Failed samples** (a non-finite output). Every term of the estimators combines rows of one
block, so a block with any failed run has no valid term; dropping the single failed row would
shift every later block (SALib reads the rows by stride) and imputing a value would invent a
model output. Policy ``on_failure="drop_blocks"`` (default) therefore drops the *whole* block
of each failed run and applies the same estimators to the ``N' < N`` complete blocks (a
``RuntimeWarning`` names the failed samples and dropped blocks; the result records them). That
is the same estimator with fewer base points: consistent when the failures do not depend on the
inputs; when they do (a region of the input space where the model does not run), the indices
describe the model where it runs, and the recorded failures are the diagnostic. The bootstrap
interval stays valid; the Sobol'-net balance of the base points is lost, so the error decays
more like plain Monte Carlo. ``on_failure="raise"`` raises naming the failed samples.

**Parameters** follow the ensemble spec: ``(low, high)`` or ``{distribution = "uniform", low,
high}``; ``{distribution = "normal", mean, std}``; ``{distribution = "lognormal", mean, sigma}``
(``mean``, ``sigma`` of ``ln x``, as ``numpy.random.Generator.lognormal`` and SALib's
``lognorm``); ``{distribution = "choice", values, weights?}``. A categorical ``choice`` enters
as a uniform variable ``u`` on [0, 1) binned into consecutive intervals of lengths ``weights``
(equal by default): level ``k`` is taken where ``c_{k-1} <= u < c_k``, ``c`` the cumulative
weights, so level ``k`` has probability ``w_k``. Its column of ``X`` holds the level *index*
``k`` (``design_records`` maps it to the value). Because the output depends on ``u`` only
through ``k``, the Sobol' indices of ``u`` are those of the categorical input.

References: Sobol' (2001) Math. Comput. Simul. 55:271; Saltelli (2002) CPC 145:280;
Saltelli, Annoni, Azzini, Campolongo, Ratto, Tarantola (2010) CPC 181:259; Jansen (1999)
CPC 117:35; Herman & Usher (2017) SALib, JOSS 2(9):97.
"""
from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from refstate_dfm.errors import InputError

__all__ = [
    "SensitivityError",
    "SobolResult",
    "SobolConvergence",
    "saltelli_design",
    "design_records",
    "sobol_indices",
    "convergence",
]

OnFailure = Literal["drop_blocks", "raise"]

# distribution -> (required keys, optional keys, SALib dist name)
_DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...], str]] = {
    "uniform": (("low", "high"), (), "unif"),
    "normal": (("mean", "std"), (), "norm"),
    "lognormal": (("mean", "sigma"), (), "lognorm"),
    "choice": (("values",), ("weights",), "unif"),
}


class SensitivityError(InputError):
    """Bad input to the sensitivity analysis (parameter spec, design, outputs, failed samples)."""


# ---------------------------------------------------------------------------------------------
# parameters and design


@dataclass(frozen=True)
class _Param:
    name: str
    distribution: str
    args: tuple[float, float]  # SALib bounds: (low, high) | (mean, std) | (ln-mean, ln-sigma)
    values: tuple[Any, ...] = ()  # choice levels
    cumulative: tuple[float, ...] = ()  # choice: cumulative weights, last = 1


def _spec_mapping(name: str, spec: Any) -> dict[str, Any]:
    if isinstance(spec, Mapping):
        return dict(spec)
    if isinstance(spec, Sequence) and not isinstance(spec, str) and len(spec) == 2:
        return {"distribution": "uniform", "low": spec[0], "high": spec[1]}
    dist = getattr(spec, "distribution", None)
    if isinstance(dist, str) and dist in _DISTRIBUTIONS:  # a spec object (e.g. a dataclass)
        req, opt, _ = _DISTRIBUTIONS[dist]
        out = {"distribution": dist}
        out.update({k: getattr(spec, k) for k in req + opt if getattr(spec, k, None) is not None})
        return out
    raise SensitivityError(
        f"parameter {name!r}: expected (low, high) or a table with 'distribution' "
        f"({', '.join(_DISTRIBUTIONS)}), got {spec!r}"
    )


def _parse_param(name: str, spec: Any) -> _Param:
    d = _spec_mapping(name, spec)
    dist = d.pop("distribution", None)
    if dist not in _DISTRIBUTIONS:
        known = ", ".join(_DISTRIBUTIONS)
        raise SensitivityError(f"parameter {name!r}: unknown distribution {dist!r} (known: {known})")
    req, opt, _ = _DISTRIBUTIONS[dist]
    missing = [k for k in req if k not in d]
    unknown = sorted(set(d) - set(req) - set(opt))
    if missing or unknown:
        parts = ([f"missing {', '.join(missing)}"] if missing else []) + (
            [f"unknown key(s) {', '.join(unknown)}"] if unknown else []
        )
        raise SensitivityError(f"parameter {name!r} ({dist}): {'; '.join(parts)}")
    if dist == "choice":
        values = tuple(d["values"])
        if len(values) < 2:
            raise SensitivityError(f"parameter {name!r} (choice): needs at least 2 values, got {len(values)}")
        w = np.ones(len(values)) if d.get("weights") is None else np.asarray(d["weights"], dtype=float)
        if w.shape != (len(values),) or np.any(~np.isfinite(w)) or np.any(w <= 0):
            raise SensitivityError(f"parameter {name!r} (choice): weights must be {len(values)} positive numbers")
        c = np.cumsum(w) / w.sum()
        c[-1] = 1.0
        return _Param(name, dist, (0.0, 1.0), values, tuple(float(x) for x in c))
    try:
        a, b = (float(d[k]) for k in req)
    except (TypeError, ValueError):
        raise SensitivityError(f"parameter {name!r} ({dist}): {req[0]} and {req[1]} must be numbers") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise SensitivityError(f"parameter {name!r} ({dist}): {req[0]} and {req[1]} must be finite")
    if dist == "uniform" and not a < b:
        raise SensitivityError(f"parameter {name!r} (uniform): low ({a}) must be < high ({b})")
    if dist != "uniform" and not b > 0:
        raise SensitivityError(f"parameter {name!r} ({dist}): {req[1]} must be > 0, got {b}")
    return _Param(name, dist, (a, b))


def _parse_params(parameters: Mapping[str, Any]) -> list[_Param]:
    if not isinstance(parameters, Mapping) or not parameters:
        raise SensitivityError("parameters: expected a non-empty mapping name -> distribution spec")
    return [_parse_param(str(k), v) for k, v in parameters.items()]


def _salib_problem(params: Sequence[_Param]) -> dict[str, Any]:
    return {
        "num_vars": len(params),
        "names": [p.name for p in params],
        "bounds": [list(p.args) for p in params],
        "dists": [_DISTRIBUTIONS[p.distribution][2] for p in params],
    }


def saltelli_design(
    parameters: Mapping[str, Any], n: int, seed: int, second_order: bool = False
) -> tuple[list[str], np.ndarray]:
    """Saltelli sample matrix for Sobol' analysis (``SALib.sample.sobol.sample``, scrambled).

    ``parameters`` maps each input name to ``(low, high)`` or a distribution spec (module
    docstring); ``n`` is the number of base points ``N`` (a power of 2). Returns the input names
    (in the mapping's order) and ``X`` of shape ``(N (D + 2), D)``, or ``(N (2D + 2), D)`` with
    ``second_order``; row ``r`` belongs to block ``r // (D + 2)``. A ``choice`` column holds
    the level index (``design_records`` gives the values).
    """
    from SALib.sample import sobol as salib_sample

    params = _parse_params(parameters)
    if int(n) != n or n < 2:
        raise SensitivityError(f"n (base samples) must be an integer >= 2, got {n!r}")
    problem = _salib_problem(params)
    X = salib_sample.sample(problem, int(n), calc_second_order=bool(second_order), seed=seed)
    for j, p in enumerate(params):
        if p.distribution == "choice":
            k = np.searchsorted(np.asarray(p.cumulative), X[:, j], side="right")
            X[:, j] = np.minimum(k, len(p.values) - 1)
    return [p.name for p in params], X


def design_records(parameters: Mapping[str, Any], names: Sequence[str], X: np.ndarray) -> list[dict[str, Any]]:
    """One ``{name: value}`` dict per row of ``X``, choice level indices replaced by their values."""
    params = {p.name: p for p in _parse_params(parameters)}
    if list(names) != list(params):
        raise SensitivityError(f"names {list(names)} do not match the parameters {list(params)}")
    X = np.asarray(X)
    cols: list[list[Any]] = []
    for j, name in enumerate(names):
        p = params[name]
        cols.append([p.values[int(k)] for k in X[:, j]] if p.distribution == "choice" else X[:, j].tolist())
    return [dict(zip(names, row)) for row in zip(*cols)]


# ---------------------------------------------------------------------------------------------
# analysis


def _block_size(D: int, second_order: bool) -> int:
    return 2 * D + 2 if second_order else D + 2


def _blocks_ok(X: np.ndarray, D: int, second_order: bool) -> bool:
    step = _block_size(D, second_order)
    if X.shape[0] % step or X.shape[0] == 0:
        return False
    blocks = X.reshape(-1, step, D)
    A, B = blocks[:, 0], blocks[:, -1]
    eye = np.eye(D, dtype=bool)[None]
    if not np.array_equal(blocks[:, 1 : D + 1], np.where(eye, B[:, None], A[:, None])):  # AB_j: A, column j of B
        return False
    return not second_order or np.array_equal(blocks[:, D + 1 : 2 * D + 1], np.where(eye, A[:, None], B[:, None]))


def _check_design(names: Sequence[str], X: np.ndarray, second_order: bool) -> int:
    """Validate the Saltelli block structure of X; return the number of blocks N."""
    D = len(names)
    if len(set(names)) != D or D == 0:
        raise SensitivityError(f"names must be distinct and non-empty, got {list(names)}")
    if X.ndim != 2 or X.shape[1] != D:
        raise SensitivityError(f"X must have shape (rows, {D}) for inputs {list(names)}, got {X.shape}")
    step = _block_size(D, second_order)
    if not _blocks_ok(X, D, second_order):
        layout = "[A, AB_1..AB_D, " + ("BA_1..BA_D, " if second_order else "") + "B]"
        hint = (
            f"; it was made with second_order={not second_order}"
            if _blocks_ok(X, D, not second_order)
            else "; make it with saltelli_design and keep the row order"
        )
        raise SensitivityError(
            f"X ({X.shape[0]} rows) is not a Saltelli design of blocks of {step} rows {layout} "
            f"(N ({'2D + 2' if second_order else 'D + 2'}) rows, D = {D}){hint}"
        )
    return X.shape[0] // step


def _outputs(Y: np.ndarray | Mapping[str, Any], rows: int) -> dict[str, np.ndarray]:
    if isinstance(Y, Mapping):
        out = {str(k): np.asarray(v, dtype=float) for k, v in Y.items()}
    else:
        Y = np.asarray(Y, dtype=float)
        if Y.ndim == 1:
            out = {"y": Y}
        elif Y.ndim == 2:
            out = {f"y{i}": Y[:, i] for i in range(Y.shape[1])}
        else:
            raise SensitivityError(f"Y must be 1-D (one output) or 2-D (rows, outputs), got shape {Y.shape}")
    if not out:
        raise SensitivityError("Y: no outputs given")
    for k, v in out.items():
        if v.shape != (rows,):
            raise SensitivityError(f"output {k!r} has shape {v.shape}; expected ({rows},), one value per row of X")
    return out


def _fmt_indices(idx: Sequence[int], limit: int = 20) -> str:
    idx = list(idx)
    s = ", ".join(map(str, idx[:limit]))
    return s + (f", ... ({len(idx)} in all)" if len(idx) > limit else "")


@dataclass
class SobolResult:
    """Sobol' indices of each output to each input, with bootstrap confidence half-widths.

    Arrays have shape ``(outputs, inputs)`` (``S2``: ``(outputs, inputs, inputs)``, upper
    triangle, NaN elsewhere). ``n_blocks`` is the number of complete base points used per
    output; ``failed_samples`` / ``dropped_blocks`` list, per output, the failed rows of ``X``
    and the blocks removed for them.
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray
    n_blocks: np.ndarray
    confidence: float = 0.95
    num_resamples: int = 100
    S2: np.ndarray | None = None
    S2_conf: np.ndarray | None = None
    failed_samples: dict[str, tuple[int, ...]] = field(default_factory=dict)
    dropped_blocks: dict[str, tuple[int, ...]] = field(default_factory=dict)

    def table(self, digits: int = 3) -> str:
        """Markdown table: one row per (output, input), ``S1 ± half-width`` and ``ST ± half-width``."""
        f = f"{{:.{digits}f}} ± {{:.{digits}f}}"
        lines = ["| output | input | S1 | ST |", "|---|---|---:|---:|"]
        for o, out in enumerate(self.outputs):
            for j, inp in enumerate(self.inputs):
                s1 = f.format(self.S1[o, j], self.S1_conf[o, j])
                st = f.format(self.ST[o, j], self.ST_conf[o, j])
                lines.append(f"| {out} | {inp} | {s1} | {st} |")
        D = len(self.inputs)
        lines.append("")
        lines.append(
            f"± : {100 * self.confidence:g} % bootstrap confidence half-width ({self.num_resamples} resamples); "
            f"D = {D} inputs, {D + 2} runs per base sample."
        )
        for o, out in enumerate(self.outputs):
            dropped = self.dropped_blocks.get(out, ())
            note = f"; {len(dropped)} block(s) dropped for failed samples" if dropped else ""
            lines.append(f"{out}: N = {int(self.n_blocks[o])} base samples{note}.")
        return "\n".join(lines)

    def to_dataset(self) -> Any:
        """``xarray.Dataset`` with ``S1``, ``S1_conf``, ``ST``, ``ST_conf`` on dims (output, input)."""
        import xarray as xr

        dims = ("output", "input")
        data = {
            "S1": (dims, self.S1, {"long_name": "first-order Sobol' index"}),
            "S1_conf": (dims, self.S1_conf, {"long_name": "S1 confidence half-width"}),
            "ST": (dims, self.ST, {"long_name": "total-order Sobol' index"}),
            "ST_conf": (dims, self.ST_conf, {"long_name": "ST confidence half-width"}),
            "n_blocks": (("output",), self.n_blocks, {"long_name": "complete base samples used"}),
            "n_dropped_blocks": (
                ("output",),
                np.array([len(self.dropped_blocks.get(o, ())) for o in self.outputs]),
                {"long_name": "base samples dropped for failed runs"},
            ),
        }
        coords: dict[str, Any] = {"output": list(self.outputs), "input": list(self.inputs)}
        if self.S2 is not None:
            d2 = ("output", "input", "input_2")
            data["S2"] = (d2, self.S2, {"long_name": "second-order Sobol' index"})
            data["S2_conf"] = (d2, self.S2_conf, {"long_name": "S2 confidence half-width"})
            coords["input_2"] = list(self.inputs)
        attrs = {
            "method": "Sobol' indices, SALib.analyze.sobol (Saltelli 2010 S1, Jansen ST)",
            "confidence": self.confidence,
            "num_resamples": self.num_resamples,
        }
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def bar_chart(self, path: str | os.PathLike[str], title: str | None = None) -> Path:
        """Bar chart of S1 and ST per input (one panel per output) with confidence error bars (Agg)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        n_out, D = len(self.outputs), len(self.inputs)
        fig = Figure(figsize=(max(4.0, 1.0 + 0.9 * D), 2.8 * n_out + 0.4), layout="constrained")
        axes = fig.subplots(n_out, 1, squeeze=False)[:, 0]
        x = np.arange(D)
        w = 0.38
        for o, ax in enumerate(axes):
            ax.bar(x - w / 2, self.S1[o], w, yerr=self.S1_conf[o], capsize=3, label="first order $S_1$")
            ax.bar(x + w / 2, self.ST[o], w, yerr=self.ST_conf[o], capsize=3, label="total order $S_T$")
            ax.axhline(0.0, color="0.3", lw=0.8)
            ax.set_xticks(x, list(self.inputs), rotation=20 if D > 3 else 0)
            ax.set_ylabel("Sobol' index")
            ax.set_title(f"{self.outputs[o]} (N = {int(self.n_blocks[o])})", fontsize=10)
            ax.legend(fontsize=8, loc="best")
        if title:
            fig.suptitle(title)
        path = Path(path)
        FigureCanvasAgg(fig)
        fig.savefig(path, dpi=130)
        return path


def _analyze_one(
    problem: dict[str, Any], y: np.ndarray, second_order: bool, confidence: float, num_resamples: int, seed: int
) -> dict[str, np.ndarray]:
    from SALib.analyze import sobol as salib_analyze

    # A Generator (not an int) so that seed=0 is honoured too (SALib tests ``if seed:``).
    return salib_analyze.analyze(
        problem,
        y,
        calc_second_order=second_order,
        num_resamples=num_resamples,
        conf_level=confidence,
        seed=np.random.default_rng(seed),
    )


def sobol_indices(
    names: Sequence[str],
    X: np.ndarray,
    Y: np.ndarray | Mapping[str, Any],
    *,
    second_order: bool = False,
    confidence: float = 0.95,
    num_resamples: int = 100,
    seed: int = 0,
    on_failure: OnFailure = "drop_blocks",
) -> SobolResult:
    """First- and total-order (optionally second-order) Sobol' indices (``SALib.analyze.sobol``).

    ``X`` is the design from ``saltelli_design`` (its block structure is checked); ``Y`` holds
    one value per row of ``X``: an array (1-D, or 2-D with one column per output) or a mapping
    ``output name -> array``. Non-finite outputs are failed samples, handled by ``on_failure``
    (module docstring). ``seed`` fixes the bootstrap resampling of the confidence intervals.
    """
    if on_failure not in ("drop_blocks", "raise"):
        raise SensitivityError(f"on_failure must be 'drop_blocks' or 'raise', got {on_failure!r}")
    if not 0 < confidence < 1:
        raise SensitivityError(f"confidence must be in (0, 1), got {confidence}")
    names = [str(n) for n in names]
    X = np.asarray(X, dtype=float)
    N = _check_design(names, X, second_order)
    outputs = _outputs(Y, X.shape[0])
    D = len(names)
    step = _block_size(D, second_order)
    problem = {"num_vars": D, "names": names, "bounds": [[0.0, 1.0]] * D}

    keys = ["S1", "S1_conf", "ST", "ST_conf"] + (["S2", "S2_conf"] if second_order else [])
    res: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    n_blocks, failed, dropped = [], {}, {}
    for out, y in outputs.items():
        bad = np.flatnonzero(~np.isfinite(y))
        if bad.size:
            bad_blocks = np.unique(bad // step)
            if on_failure == "raise":
                raise SensitivityError(
                    f"output {out!r}: {bad.size} failed sample(s) (non-finite output) at rows "
                    f"{_fmt_indices(bad)} of X; Sobol' estimators need every run of a block "
                    f"(blocks {_fmt_indices(bad_blocks)}); rerun them or use on_failure='drop_blocks'"
                )
            keep = np.setdiff1d(np.arange(N), bad_blocks)
            if keep.size < 2:
                raise SensitivityError(
                    f"output {out!r}: only {keep.size} of {N} blocks complete after dropping failed samples"
                )
            warnings.warn(
                f"output {out!r}: {bad.size} failed sample(s) at rows {_fmt_indices(bad)}; dropping "
                f"{bad_blocks.size} of {N} Saltelli blocks ({_fmt_indices(bad_blocks)}), indices use "
                f"N = {keep.size} base samples",
                RuntimeWarning,
                stacklevel=2,
            )
            y = y.reshape(N, step)[keep].ravel()
            failed[out] = tuple(int(i) for i in bad)
            dropped[out] = tuple(int(i) for i in bad_blocks)
        n_blocks.append(y.size // step)
        if np.ptp(y) == 0.0:  # zero variance: the indices V_j / V are 0 / 0
            warnings.warn(
                f"output {out!r} is constant over the design; its Sobol' indices are undefined (NaN)",
                RuntimeWarning,
                stacklevel=2,
            )
            S = {k: np.full((D, D) if k.startswith("S2") else D, np.nan) for k in keys}
        else:
            S = _analyze_one(problem, y, second_order, confidence, num_resamples, seed)
        for k in keys:
            res[k].append(np.asarray(S[k], dtype=float))
    arr = {k: np.stack(v) for k, v in res.items()}
    return SobolResult(
        inputs=tuple(names),
        outputs=tuple(outputs),
        S1=arr["S1"],
        S1_conf=arr["S1_conf"],
        ST=arr["ST"],
        ST_conf=arr["ST_conf"],
        n_blocks=np.array(n_blocks),
        confidence=confidence,
        num_resamples=num_resamples,
        S2=arr.get("S2"),
        S2_conf=arr.get("S2_conf"),
        failed_samples=failed,
        dropped_blocks=dropped,
    )


# ---------------------------------------------------------------------------------------------
# convergence with the sample count


@dataclass
class SobolConvergence:
    """Sobol' indices recomputed on the first ``n`` base samples, for each ``n`` in ``ns``."""

    ns: tuple[int, ...]
    results: tuple[SobolResult, ...]

    def to_dataset(self) -> Any:
        """``xarray.Dataset`` of the indices on dims (n, output, input); ``n`` = base samples taken."""
        import xarray as xr

        ds = xr.concat([r.to_dataset() for r in self.results], dim="n", data_vars="all", coords="minimal")
        return ds.assign_coords(n=list(self.ns))

    def table(self, digits: int = 3) -> str:
        """Markdown table per output: one row per ``n`` with ``S1`` / ``ST`` (± half-width) per input."""
        first = self.results[0]
        f = f"{{:.{digits}f}} ± {{:.{digits}f}}"
        head = "| n | runs | " + " | ".join(f"S1 {i} | ST {i}" for i in first.inputs) + " |"
        rule = "|---:|---:|" + "---:|---:|" * len(first.inputs)
        step = len(first.inputs) + 2 if first.S2 is None else 2 * len(first.inputs) + 2
        blocks = []
        for o, out in enumerate(first.outputs):
            lines = [f"**{out}**", "", head, rule]
            for n, r in zip(self.ns, self.results):
                cells = []
                for j in range(len(r.inputs)):
                    cells += [f.format(r.S1[o, j], r.S1_conf[o, j]), f.format(r.ST[o, j], r.ST_conf[o, j])]
                used = int(r.n_blocks[o])
                label = str(n) if used == n else f"{n} ({used} complete)"
                lines.append(f"| {label} | {used * step} | " + " | ".join(cells) + " |")
            blocks.append("\n".join(lines))
        return "\n\n".join(blocks)


def convergence(
    names: Sequence[str],
    X: np.ndarray,
    Y: np.ndarray | Mapping[str, Any],
    ns: Sequence[int],
    *,
    second_order: bool = False,
    confidence: float = 0.95,
    num_resamples: int = 100,
    seed: int = 0,
    on_failure: OnFailure = "drop_blocks",
) -> SobolConvergence:
    """Indices vs sample count: ``sobol_indices`` on the first ``n`` blocks of the design, per ``n``.

    The first ``n`` points of a scrambled Sobol' sequence are themselves a balanced design when
    ``n`` is a power of 2, so each prefix is a valid Saltelli design with ``n`` base samples.
    """
    names = [str(n) for n in names]
    X = np.asarray(X, dtype=float)
    N = _check_design(names, X, second_order)
    outputs = _outputs(Y, X.shape[0])
    step = _block_size(len(names), second_order)
    ns_sorted = sorted({int(n) for n in ns})
    if not ns_sorted or ns_sorted[0] < 2 or ns_sorted[-1] > N:
        raise SensitivityError(f"ns must be sample counts in [2, {N}] (base samples in the design), got {list(ns)}")
    results = []
    for n in ns_sorted:
        rows = n * step
        results.append(
            sobol_indices(
                names,
                X[:rows],
                {k: v[:rows] for k, v in outputs.items()},
                second_order=second_order,
                confidence=confidence,
                num_resamples=num_resamples,
                seed=seed,
                on_failure=on_failure,
            )
        )
    return SobolConvergence(tuple(ns_sorted), tuple(results))

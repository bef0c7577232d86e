"""Scaling diagnostics of the Newton Jacobian: block magnitudes and 1-norm condition estimates.

``scaling_report(model, reference, dt)`` assembles the Jacobian ``J`` of ``G(dX; 0, X0)`` at a
state and reports, per (equation block, unknown block), the largest absolute entry, and for each
diagonal block and the whole matrix an estimate of the 1-norm condition number
``kappa_1 = |A|_1 |A^-1|_1``, both for the raw ``J`` and for the matrix Newton actually solves,
``R J D^-1`` (``Model.newton_scaling``: unknowns nondimensionalized by ``D``, rows equilibrated by
``R``). ``|A^-1|_1`` comes from SuperLU factors and Higham's block 1-norm estimator
(``scipy.sparse.linalg.onenormest``, a lower bound, in practice within a factor ~3 and usually
exact); blocks of at most ``DENSE_MAX`` rows use ``numpy.linalg.cond(A, 1)``.

Warnings: a condition (estimate) above ``COND_WARN`` = 1e12 (about 1e-4 relative accuracy left in
double precision), or nonzero block magnitudes spanning more than ``SPAN_WARN`` = 1e10. A
*singular* diagonal block is listed in ``singular_blocks`` instead: constraint blocks are singular
by construction (the rigid-mode multipliers' zero block of the saddle point; ``lambda`` in the
contact rows of closed, sticking cells, whose rows constrain the jump only); a singular whole
Jacobian is a warning.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

DENSE_MAX = 200
COND_WARN = 1e12
SPAN_WARN = 1e10


def condition_1(a: sps.spmatrix | np.ndarray) -> float:
    """1-norm condition number (exact for small matrices, else estimated); inf if singular."""
    a = sps.csc_matrix(a, dtype=float)
    n = a.shape[0]
    if a.shape[0] != a.shape[1] or n == 0:
        raise ValueError(f"condition of a non-square or empty matrix {a.shape}")
    if n <= DENSE_MAX:
        with np.errstate(all="ignore"):
            c = float(np.linalg.cond(a.toarray(), 1))
        return c if np.isfinite(c) else float("inf")
    norm_a = float(abs(a).sum(axis=0).max())
    try:
        lu = spla.splu(a, permc_spec="COLAMD")
    except RuntimeError:  # exactly singular
        return float("inf")
    inv = spla.LinearOperator((n, n), matvec=lu.solve, rmatvec=lambda b: lu.solve(b, trans="T"),
                              matmat=lu.solve, rmatmat=lambda b: lu.solve(b, trans="T"), dtype=float)
    with np.errstate(all="ignore"):
        est = float(spla.onenormest(inv)) * norm_a
    return est if np.isfinite(est) else float("inf")


@dataclass
class BlockEntry:
    equation: str
    unknown: str
    max_abs_raw: float
    max_abs_scaled: float


@dataclass
class ScalingReport:
    """Per-block magnitudes, condition estimates (raw / scaled) and warnings."""

    blocks: list[BlockEntry] = field(default_factory=list)
    condition: dict[str, tuple[float, float]] = field(default_factory=dict)  # diagonal block -> (raw, scaled)
    condition_total: tuple[float, float] = (0.0, 0.0)
    span: tuple[float, float] = (0.0, 0.0)  # max / min nonzero block magnitude (raw, scaled)
    warnings: list[str] = field(default_factory=list)
    singular_blocks: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"blocks": [vars(b).copy() for b in self.blocks],
                "condition": {k: {"raw": v[0], "scaled": v[1]} for k, v in self.condition.items()},
                "condition_total": {"raw": self.condition_total[0], "scaled": self.condition_total[1]},
                "span": {"raw": self.span[0], "scaled": self.span[1]}, "warnings": list(self.warnings),
                "singular_blocks": list(self.singular_blocks)}

    def table(self) -> str:
        """Plain-text table: block magnitudes, then the condition estimates, then warnings."""
        lines = [f"{'equation':<20} {'unknown':<8} {'max|J| raw':>11} {'scaled':>11}"]
        lines += [f"{b.equation:<20} {b.unknown:<8} {b.max_abs_raw:>11.3e} {b.max_abs_scaled:>11.3e}"
                  for b in self.blocks]
        lines.append(f"{'diagonal block':<29} {'cond_1 raw':>11} {'scaled':>11}")
        for k, (raw, sc) in list(self.condition.items()) + [("whole Jacobian", self.condition_total)]:
            lines.append(f"{k:<29} {raw:>11.3e} {sc:>11.3e}")
        lines.append(f"{'block magnitude span':<29} {self.span[0]:>11.3e} {self.span[1]:>11.3e}")
        if self.singular_blocks:
            lines.append("singular diagonal blocks (constraint blocks): " + ", ".join(self.singular_blocks))
        lines += [f"warning: {w}" for w in self.warnings] or ["no scaling warnings"]
        return "\n".join(lines)


def _diagonal_groups(equations, unknowns) -> list[tuple[list[str], str]]:
    """Pair consecutive equation blocks with each unknown block of the same total size
    (momentum-u, force_balance-u_m, contact_normal+contact_tangential-lambda, ...)."""
    out, eq, i = [], list(zip(equations.names, equations.sizes)), 0
    for name, size in zip(unknowns.names, unknowns.sizes):
        group, total = [], 0
        while i < len(eq) and total < size:
            group.append(eq[i][0])
            total += eq[i][1]
            i += 1
        if total != size:
            return out  # layouts not aligned beyond this point: report what pairs cleanly
        out.append((group, name))
    return out


def scaling_report(model, reference, dt: float, dx: np.ndarray | None = None, params=None) -> ScalingReport:
    """Scaling diagnostics of the Jacobian of ``model`` at ``reference`` + ``dx`` (see module doc).

    ``dx`` defaults to the Newton start point from rest (``model.initial_guess``), the matrix the
    first Newton iteration of a pseudo time step ``dt`` factorizes.
    """
    zero = np.zeros(model.unknowns.total)
    x = model.initial_guess(zero, reference) if dx is None else np.asarray(dx, dtype=float)
    _, jac = model.assemble(x, zero, reference, dt, params)
    jac = sps.csr_matrix(jac)
    d, rs = model.newton_scaling(x, zero, reference, dt, params)
    scaled = (sps.diags(rs) @ jac @ sps.diags(1.0 / d)).tocsr()
    E, U = model.equations, model.unknowns
    rep = ScalingReport()
    mags = ([], [])
    for en in E.names:
        rsl = E.slice(en)
        for un in U.names:
            csl = U.slice(un)
            vals = []
            for m in (jac, scaled):
                blk = m[rsl, csl]
                vals.append(float(abs(blk).max()) if blk.nnz else 0.0)
            if vals[0] > 0 or vals[1] > 0:
                rep.blocks.append(BlockEntry(en, un, vals[0], vals[1]))
                for k in (0, 1):
                    if vals[k] > 0:
                        mags[k].append(vals[k])
    for group, un in _diagonal_groups(E, U):
        rows = np.concatenate([np.arange(E.slice(g).start, E.slice(g).stop) for g in group])
        csl = U.slice(un)
        key = f"{'+'.join(group)} / {un}"
        rep.condition[key] = (condition_1(jac[rows][:, csl]), condition_1(scaled[rows][:, csl]))
    rep.condition_total = (condition_1(jac), condition_1(scaled))
    rep.span = tuple(max(m) / min(m) if m else 0.0 for m in mags)
    rep.singular_blocks = [k for k, c in rep.condition.items() if not np.isfinite(c[0]) and not np.isfinite(c[1])]
    for k, label in ((0, "raw"), (1, "scaled")):
        for key, c in list(rep.condition.items()) + [("whole Jacobian", rep.condition_total)]:
            if key in rep.singular_blocks:
                continue
            if c[k] > COND_WARN:
                rep.warnings.append(f"{label}: condition of {key} ~ {c[k]:.2e} > {COND_WARN:.0e}")
        if rep.span[k] > SPAN_WARN:
            lo = min((b for b in rep.blocks if (b.max_abs_raw, b.max_abs_scaled)[k] > 0),
                     key=lambda b: (b.max_abs_raw, b.max_abs_scaled)[k])
            hi = max(rep.blocks, key=lambda b: (b.max_abs_raw, b.max_abs_scaled)[k])
            rep.warnings.append(f"{label}: block magnitudes span {rep.span[k]:.2e} > {SPAN_WARN:.0e} "
                                f"(largest {hi.equation}/{hi.unknown}, smallest {lo.equation}/{lo.unknown})")
    return rep

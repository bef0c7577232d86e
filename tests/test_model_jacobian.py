"""Finite-difference check of the full Jacobian of G(dX; dX_prev, X0) of the model.

Small fractured poromechanics scene (an X of two fractures with one intersection, ~250
unknowns): mechanics + contact + friction + dilation + flow + gravity + compressible fluid,
Biot coupling, matrix flow by MPFA and by TPFA. The state is built by hand (like
``tests/test_contact_patch.py::test_full_jacobian_matches_finite_differences``) so that every
fracture cell sits in a chosen regime, the cells cycling open / stick / slip, with every kink
well away:

* apertures a_mech = a_mech,0 + [u - u0]_n in [0.7, 1.3] a_mech,0 > 0 (no max(., 0) kink);
* |[u - u0]_t| >= 2e-5 m (the dilation |.| kink), slip increments with |c slip| <= 0.1;
* open: t_n = +0.5 t_char (b = 0, open branch of both laws by a margin of > 0.5);
  stick: t_n = -2, |tau| <= 0.2 < b = 1; slip: t_n = -1, |tau| >= 1.9 > b = 0.5;
* random pressures (1 MPa +- 0.3 MPa in the matrix and the fractures, Dirichlet 2 and 1 MPa
  left and right): Darcy fluxes in both directions on matrix faces, fracture faces and the
  interface, none within 1e-4 of zero relative to its typical size (upwinding is decided by
  the sign of the flux, which the FD steps never flip).

Scaling of the check (why rtol = 1e-6 is the right tolerance): the raw rows have very
different units (mass balances in kg/s with entries ~1e-12 per Pa, momentum per metre), so
the check runs on the nondimensional system the Newton solver sees,
``y = D x`` (``Model.increment_scale``: displacements in u_char, pressures in t_char, ...)
and rows equilibrated by ``1 / max_j |J_ij D_j^-1|``: every row's largest entry is 1 and every
unknown is O(1). With central differences of step h = 1e-7 (the default eps; |y| <= 1
mostly) the truncation error is h^2 |G'''| / 6 ~ 1e-14 and the round-off error is
~ u_machine |G_terms| / h ~ 1e-9 |G_terms|, where G_terms are the largest terms summed in a
row before cancellation (accumulations rho phi |K| / dt before the difference of the two time
levels, face forces before the divergence): up to ~10 in scaled units here (the scaled
residual itself reaches 8), i.e. ~1e-8 per evaluation and a few 1e-8 for the difference. So a
correct Jacobian agrees to atol = 1e-7 on the unit row scale (rtol = 1e-6 per entry), and a
wrong term larger than 1e-7 of its row's largest entry is caught (measured agreement:
max |AD - FD| ~ 3e-8). The measured maximum differences are printed per
(equation, unknown) block and recorded in docs/model.md.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.sparse as sps

from refstate_dfm.ad import AdArray, assert_system_jacobian
from refstate_dfm.equations.flow import fracture_darcy_flux, fracture_transmissivity, matrix_darcy_flux
from refstate_dfm.model import build
from refstate_dfm.scene import load_scene_text

SCENE = """
[domain]
box = [0.0, 0.0, 1.0, 1.0]
[fractures]
segments = [[0.2, 0.3, 0.8, 0.65], [0.58, 0.15, 0.42, 0.85]]
[mesh]
h_fracture = 0.25
h_far = 0.5
[effects]
mechanics = true
flow = true
contact = true
friction = true
dilation = true
gravity = true
fluid_compressibility = true
[rock]
shear_modulus = 1.0e9
lame_lambda = 1.0e9
biot_alpha = 0.8
permeability = 1.0e-15
[fracture]
friction = 0.5
dilation_angle = 0.1
reference_aperture = 1.0e-4
residual_aperture = 1.0e-4
normal_permeability = 1.0e-19
[fluid]
compressibility = 1.0e-8
[loads]
lithostatic = false
hydrostatic = false
stress = [-1.0e6, -2.0e6, 0.0]
[boundary]
mechanics = "traction"
flow = "no_flow"
[boundary.left]
flow = { pressure = 2.0e6 }
[boundary.right]
flow = { pressure = 1.0e6 }
[solver]
discretization = "%s"
"""
#: tolerances of the check (module docstring): rtol per entry; atol on the unit row scale
RTOL, ATOL = 1e-6, 1e-7
DT = 1.0  # s: accumulation and Darcy terms of the mass balances are of similar size
OPEN, STICK, SLIP = 0, 1, 2


def _state(m, seed: int = 3):
    """(dx, dx_prev, ref): fracture cells cycle open / stick / slip; see the module docstring."""
    rng = np.random.default_rng(seed)
    U = m.unknowns
    itf, fr = m.mdg.interface, m.mdg.fracture
    nfc = fr.num_cells
    p = m.params
    regime = np.arange(nfc) % 3
    # total traction (nondimensional, local frame)
    lam = np.zeros((nfc, 2))
    lam[regime == OPEN] = np.column_stack([0.1 * rng.uniform(-1, 1, nfc), np.full(nfc, 0.5)])[regime == OPEN]
    lam[regime == STICK] = np.column_stack([0.1 * rng.uniform(-1, 1, nfc), np.full(nfc, -2.0)])[regime == STICK]
    lam[regime == SLIP] = np.column_stack([2.0 * rng.choice([-1.0, 1.0], nfc), np.full(nfc, -1.0)])[regime == SLIP]
    # jumps of the increments over X0 (dX) and of the previous increments (dX_prev)
    jump = np.column_stack([rng.choice([-1.0, 1.0], nfc) * rng.uniform(2e-5, 6e-5, nfc),
                            rng.uniform(-0.3, 0.3, nfc) * p.reference_aperture])
    slip = 0.1 / p.c * rng.uniform(-1, 1, nfc)
    jump_prev = jump - np.column_stack([slip, np.zeros(nfc)])
    rot = fr.rotations()

    def u_m_with(j):
        u = rng.normal(scale=1e-4, size=(itf.num_cells, 2))
        k = np.arange(nfc)
        u[nfc + k] = u[k] + np.einsum("kji,kj->ki", rot, j)  # side 2 = side 1 + R^T [u]
        return u.ravel()

    nc = m.mdg.matrix.num_cells
    parts = {"u": rng.normal(scale=1e-4, size=2 * nc), "u_m": u_m_with(jump),
             "p": rng.normal(scale=3e5, size=nc), "p_f": rng.normal(scale=3e5, size=nfc),
             "v_m": 0.3 * rng.normal(size=itf.num_cells) / m.increment_scale()[U.slice("v_m")],
             "lambda": 0.5 * lam.ravel(), "rigid": rng.normal(size=U.size("rigid"))}
    prev = {k: 0.3 * v for k, v in parts.items()}
    prev["u_m"] = u_m_with(jump_prev)
    prev["p"] = parts["p"] + rng.normal(scale=1e4, size=nc)
    ref_vals = {k: np.zeros(s) for k, s in zip(U.names, U.sizes)}
    ref_vals.update({"u": rng.normal(scale=1e-3, size=2 * nc), "u_m": rng.normal(scale=1e-3, size=2 * itf.num_cells),
                     "p": np.full(nc, 1.0e6), "p_f": np.full(nfc, 1.0e6), "lambda": 0.5 * lam.ravel()})
    ref = m.zero_reference().updated(ref_vals)
    dx, dx_prev = U.join(parts), U.join(prev)
    # the construction gives what it says
    np.testing.assert_allclose((m.operators["mechanics"].jump @ parts["u_m"]).reshape(-1, 2), jump, atol=1e-15)
    return dx, dx_prev, ref, regime


def _margins(m, dx, dx_prev, ref, regime) -> dict:
    """Distances from every kink of the state (all must be well positive)."""
    U, p = m.unknowns, m.params
    d, dp = U.split(dx), U.split(dx_prev)
    J = (m.operators["mechanics"].jump @ d["u_m"]).reshape(-1, 2)
    Jp = (m.operators["mechanics"].jump @ dp["u_m"]).reshape(-1, 2)
    lam = (d["lambda"] + ref.values["lambda"]).reshape(-1, 2)
    a_mech = J[:, 1] + p.reference_aperture
    gap = np.tan(p.dilation_angle) * np.abs(J[:, 0])
    normal = -lam[:, 1] - p.c * (a_mech - gap)  # > 0 closed branch, < 0 open branch
    tau = lam[:, 0] + p.c * (J[:, 0] - Jp[:, 0])
    b = np.maximum(-p.friction * lam[:, 1], 0.0)
    X = m.state_values(ref, dx)
    fops, fl = m.operators["flow"], m.fluid
    q = matrix_darcy_flux(fops, fl, AdArray(X["p"]), AdArray(X["v_m"]), bc_values=m.flow_bc.values).val
    active = ~(fops.neumann | fops.wall)
    a_h = np.maximum(a_mech, 0) + p.residual_aperture
    qf = np.asarray(fracture_darcy_flux(fops, fl, X["p_f"], fracture_transmissivity(a_h),
                                        fracture_bc_values=m.fracture_bc))
    vm = X["v_m"]
    return {
        "a_mech/a0 min": a_mech.min() / p.reference_aperture,
        "|jump_t| min": np.abs(J[:, 0]).min(),
        "normal branch margin": np.abs(normal).min(),
        "normal closed where expected": bool(np.all((normal > 0) == (regime != OPEN))),
        "stick margin b-|tau|": (b - np.abs(tau))[regime == STICK].min(),
        "slip margin |tau|-b": (np.abs(tau) - b)[regime == SLIP].min(),
        "|tau| min (slip)": np.abs(tau[regime == SLIP]).min(),
        "matrix q signs": (int(np.sum(q[active] > 0)), int(np.sum(q[active] < 0))),
        "matrix min|q|/median": np.abs(q[active]).min() / np.median(np.abs(q[active])),
        "fracture q signs": (int(np.sum(qf > 0)), int(np.sum(qf < 0))),
        "fracture min|q|/median": np.abs(qf).min() / np.median(np.abs(qf)),
        "v_m signs": (int(np.sum(vm > 0)), int(np.sum(vm < 0))),
        "v_m min|v|/median": np.abs(vm).min() / np.median(np.abs(vm)),
    }


class _MutatedFluid:
    """The model's fluid with d rho / d p multiplied by ``factor`` (values unchanged)."""

    def __init__(self, fluid, factor: float) -> None:
        self.fluid, self.factor = fluid, factor

    def __getattr__(self, name):
        return getattr(self.fluid, name)

    def density(self, p, T=None):
        rho = self.fluid.density(p, T)
        if isinstance(p, AdArray):
            c = self.fluid.compressibility * self.factor
            return p.apply(rho.val, c * rho.val)
        return rho

    def mobility(self, p, T=None):
        return self.density(p, T) * (1.0 / self.fluid.viscosity)


def _block_report(m, jac: np.ndarray, fd: np.ndarray) -> list[tuple[str, str, float, float]]:
    """(equation block, unknown block, max |AD - FD|, max |AD|) in the scaled system."""
    out = []
    for e in m.equations.names:
        rs = m.equations.slice(e)
        for u in m.unknowns.names:
            cs = m.unknowns.slice(u)
            a, f = jac[rs, cs], fd[rs, cs]
            out.append((e, u, float(np.abs(a - f).max()), float(np.abs(a).max())))
    return out


@pytest.mark.parametrize("method", ["mpfa", "tpfa"])
def test_full_jacobian_matches_finite_differences(method: str) -> None:
    m = build(load_scene_text(SCENE % method))
    dx, dx_prev, ref, regime = _state(m)
    states = m.contact_states(dx, dx_prev, ref)
    np.testing.assert_array_equal(states, regime)  # the classifier agrees with the construction
    mg = _margins(m, dx, dx_prev, ref, regime)
    assert mg["a_mech/a0 min"] > 0.5 and mg["|jump_t| min"] >= 2e-5 and mg["normal closed where expected"]
    assert mg["normal branch margin"] > 0.1 and mg["stick margin b-|tau|"] > 0.5 and mg["slip margin |tau|-b"] > 0.5
    for k in ("matrix q signs", "fracture q signs", "v_m signs"):
        assert min(mg[k]) >= 2, k  # flows both ways
    for k in ("matrix min|q|/median", "fracture min|q|/median", "v_m min|v|/median"):
        assert mg[k] > 1e-4, k

    # the nondimensional system that Newton solves (see the module docstring)
    d = m.increment_scale()
    r_asm, jac_asm = m.assemble(dx, dx_prev, ref, DT)
    rs = 1.0 / abs(jac_asm @ sps.diags(1.0 / d)).max(axis=1).toarray().ravel()
    calls: list[np.ndarray] = []

    def fun(y):
        """R G(D^-1 y) and R J D^-1 from ``Model.assemble`` on the first call (the point of the
        check); the checker only reads the residual of the perturbed points, so those calls stack
        the residual blocks of ``Model.residual`` without the Jacobian (the same values, ~30 %
        cheaper)."""
        if not calls:
            r, j = m.assemble(y / d, dx_prev, ref, DT)
            calls.append(rs * r)
            return rs * r, sps.diags(rs) @ j @ sps.diags(1.0 / d)
        eqs = m.residual(y / d, dx_prev, ref, DT)
        r = np.concatenate([eqs[k].val for k in m.equations.names])
        calls.append(rs * r)
        return rs * r, None

    eqs = m.residual(dx, dx_prev, ref, DT)
    np.testing.assert_array_equal(np.concatenate([eqs[k].val for k in m.equations.names]), r_asm)

    y = d * dx
    t0 = time.perf_counter()
    try:
        worst = assert_system_jacobian(fun, y, rtol=RTOL, atol=ATOL)
        failure = None
    except AssertionError as e:
        worst, failure = float("nan"), e
    seconds = time.perf_counter() - t0
    # rebuild the FD Jacobian from the evaluations the checker made (x, then +h, -h per column)
    jac = (sps.diags(rs) @ jac_asm @ sps.diags(1.0 / d)).toarray()
    n = y.size
    h = 1e-7 * np.maximum(1.0, np.abs(y))
    if len(calls) >= 2 * n + 1:
        fd = np.column_stack([(calls[1 + 2 * i] - calls[2 + 2 * i]) / (2 * h[i]) for i in range(n)])
        report = _block_report(m, jac, fd)
    else:  # the checker stopped early: recompute for the report
        report = []
    print(f"\n[{method}] {m.dofs()} ; {m.mdg.fracture.num_cells} fracture cells (open/stick/slip "
          f"{np.bincount(states, minlength=3)}), 1 intersection; FD check {seconds:.1f} s")
    print("  kink margins: " + ", ".join(f"{k} {v:.2g}" if isinstance(v, float) else f"{k} {v}"
                                        for k, v in mg.items()))
    print(f"  scaled residual max {np.abs(calls[0]).max():.2e}; "
          f"max |AD - FD| = {worst:.2e} (atol {ATOL:g}, rtol {RTOL:g})")
    nonzero = [r for r in report if r[3] > 0]
    for e, u, diff, amax in sorted(nonzero, key=lambda r: -r[2])[:8]:
        print(f"    {e:>18} / {u:<6} max|AD-FD| {diff:.1e}  max|J| {amax:.1e}")
    if failure is not None:
        bad = [r for r in report if r[2] > ATOL + RTOL * r[3]]
        raise AssertionError(f"{failure}; blocks with mismatches (eq, unknown, max diff, max |J|): {bad}")
    # control: the same FD Jacobian exposes a 0.1 % error in d rho / d p (compressibility)
    if method == "mpfa":
        mutated = _MutatedFluid(m.fluid, 1.001)
        real, m.fluid = m.fluid, mutated
        try:
            jm = (sps.diags(rs) @ m.assemble(dx, dx_prev, ref, DT)[1] @ sps.diags(1.0 / d)).toarray()
        finally:
            m.fluid = real
        caught = [(e, u) for e, u, diff, amax in _block_report(m, jm, fd) if diff > ATOL + RTOL * amax]
        print(f"  control (d rho/dp x 1.001): mismatching blocks {caught}")
        assert ("matrix_mass", "p") in caught and ("fracture_mass", "p_f") in caught
    # every block the physics couples is exercised (nonzero in the scaled Jacobian)
    coupled = {(e, u) for e, u, _, amax in report if amax > 1e-6}
    for pair in [("momentum", "p"), ("force_balance", "p_f"), ("matrix_mass", "u"), ("matrix_mass", "u_m"),
                 ("fracture_mass", "u_m"), ("interface_flux", "u_m"), ("contact_normal", "u_m"),
                 ("contact_tangential", "lambda"), ("matrix_mass", "v_m"), ("fracture_mass", "v_m"),
                 ("interface_flux", "p"), ("interface_flux", "p_f")]:
        assert pair in coupled, pair

"""The benchmark's baseline: generic sparse regression (PySINDy, polynomial library) on the
same residuals.

For each free DOF the residual dynamics are regressed on a polynomial of the measured state:
with the measured displacements and velocities x = [q, q'] (RVDTs, zero-phase 30 Hz
smoothing, differentiated) and the equation-error residual acceleration r (measured
acceleration minus the nominal model's at the measured state, :mod:`.locate`), SINDy fits

    d/dt [q, q'] = [q', f_nominal] + Theta(x) xi,    Theta: polynomial of degree 3

with sequentially thresholded least squares (STLSQ, columns normalized, ridge 1e-6); the
threshold is chosen from a grid by the BIC of the fit-part residual, as an automatic user
would.  The term with the largest contribution names the physics, by the map
:data:`TERM_PHYSICS` (q -> stiffness_error, q' -> damping_error, q^3 -> cubic stiffness,
q'^3 -> quadratic damping, ...); no term selected is ``none``.  The held-out improvement is
the whitened output chi^2 drop on the held-out part when the identified force acts on the
plant (through the linearised plant's force response, :func:`.locate._response_to_force`).
"""
from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from . import locate as L

if TYPE_CHECKING:
    from . import model as M
    from .fit import Problem

DEGREE = 3
THRESHOLDS = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


def _term_physics(term: str, dof_names: dict) -> str:
    """Physics named by a polynomial term ('x1', 'x0^3', 'x0 x1^2'; x0 = displacement of the
    first free DOF, x1 its velocity, ...): ``<effect>@<equation>``."""
    powers: dict[str, int] = {}
    p: Any                           # the power's text while parsing, then the power
    for f in term.split():
        v, p = (f.split("^") + ["1"])[:2]
        powers[v] = powers.get(v, 0) + int(p)
    if len(powers) != 1:
        return "coupling_term"
    (v, p), = powers.items()
    dof, kind = dof_names[v]
    if kind == "displacement":
        return {1: f"stiffness_error@{dof}", 3: f"{dof}_cubic_stiffness@{dof}"}.get(p, f"even_stiffness@{dof}")
    return {1: f"damping_error@{dof}", 3: f"{dof}_quadratic_damping@{dof}"}.get(p, f"even_damping@{dof}")


TERM_PHYSICS = "q -> stiffness_error, q' -> damping_error, q^3 -> <dof>_cubic_stiffness, q'^3 -> quadratic damping"


def sindy_baseline(problem: Problem, spec: M.ModelSpec | None = None) -> dict:
    """Run the baseline on a :class:`.fit.Problem` (nominal model ``spec``)."""
    import pysindy as ps

    spec = spec or problem.spec0
    st = L.measured_state(problem)
    seg_all = problem.segments["all"]
    ev = problem.evaluate(spec, "all")
    ee = L._equation_error(problem, spec, ev, seg_all)
    dofs = [d for d in ("plunge", "pitch") if d in st and d in ee]
    if not dofs:
        return {"named": "none", "terms": {}, "d_held": 0.0, "note": "no accelerometer channel"}
    inertia = {"plunge": spec.rp.m, "pitch": spec.rp.J_e}
    cols, dcols, dof_names = [], [], {}
    for i, d in enumerate(dofs):
        x, v = st[d]["x"], st[d]["v"]
        r = ee[d]["force"] / inertia[d]
        cols += [x, v]
        dcols += [v, r]
        dof_names[f"x{2 * i}"] = (d, "displacement")
        dof_names[f"x{2 * i + 1}"] = (d, "velocity")
    X = np.stack(cols, axis=1)
    Xd = np.stack(dcols, axis=1)
    ks = problem.segments["fit"].k1
    t = np.arange(problem.n) * problem.dt
    best: tuple | None = None
    for thr in THRESHOLDS:
        model = ps.SINDy(feature_library=ps.PolynomialLibrary(degree=DEGREE),
                         optimizer=ps.STLSQ(threshold=thr, alpha=1e-6, normalize_columns=True))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model.fit(X[:ks], t=t[:ks], x_dot=Xd[:ks])
        coef = model.coefficients()
        feats = model.get_feature_names()
        theta = model.feature_library.transform(X)
        theta = np.asarray(theta)
        bic = 0.0
        k_tot = 0
        for i, _d in enumerate(dofs):
            row = coef[2 * i + 1]
            res = Xd[:ks, 2 * i + 1] - theta[:ks] @ row
            k = int(np.count_nonzero(row))
            k_tot += k
            # the smoothed residual is correlated: effective samples ~ 2 * 30 Hz * T
            n_eff = 2 * L.SMOOTH_HZ * ks * problem.dt
            bic += n_eff * math.log(max(np.mean(res ** 2), 1e-300)) + k * math.log(n_eff)
        if best is None or bic < best[0]:
            best = (bic, thr, coef, feats, theta, k_tot)
    assert best is not None          # THRESHOLDS is not empty
    _, thr, coef, feats, theta, _ = best
    terms = {}
    contrib = {}
    force = {}
    for i, d in enumerate(dofs):
        row = coef[2 * i + 1]
        f = theta @ row * inertia[d]
        force[d] = f
        for j, c in enumerate(row):
            if c != 0 and feats[j] != "1":
                terms[f"{d}:{feats[j]}"] = float(c)
                contrib[(d, feats[j])] = float(np.std(theta[:ks, j] * c * inertia[d])) / max(ee[d]["noise_rms"], 1e-300)
    named = "none"
    if contrib:
        (d, term), _ = max(contrib.items(), key=lambda kv: kv[1])
        named = _term_physics(term, dof_names)
    # held-out effect of the identified force on the outputs
    seg = problem.segments["held"]
    base = problem.evaluate(spec, "held", beta=problem.evaluate(spec, "fit").beta)
    dy = {c: np.zeros(problem.n) for c in problem.channels}
    for _i, d in enumerate(dofs):
        resp = L._response_to_force(problem, seg_all, force[d] - np.mean(force[d][:ks]), 0 if d == "plunge" else 1)
        for c in problem.channels:
            dy[c] += resp[c]
    resid = {c: base.resid[c] - dy[c][seg.k0:seg.k1] for c in problem.channels}
    z = seg.whitener(resid)
    d_held = base.chi2 - float(z @ z)
    nr_before = problem.nrmse(base, "held")
    nr_after = {c: float(np.sqrt(np.mean(resid[c] ** 2)) / max(np.std(problem.y[c][seg.k0:seg.k1]), 1e-300))
                for c in problem.channels}
    return {"named": named, "terms": terms, "threshold": thr, "d_held": d_held,
            "heldout_nrmse_before": nr_before, "heldout_nrmse_after": nr_after}

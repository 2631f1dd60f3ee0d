"""Linear stability: structural modes, the seed's perturbation system, a closed-form flutter
boundary, step invariance of the crossings and the p-k cross-check."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from conftest import CONFIG
from store_rig.commands.flutter import load_analysis_config, rig_for
from store_rig.model import plant
from store_rig.stability import flutter, pk


@pytest.fixture(scope="module")
def cfg():
    return load_analysis_config(str(CONFIG / "rig_flutter.yaml"))


def structural_roots(lam):
    """The four roots of a wind-off system that are not the idle aerodynamic states."""
    return np.sort_complex(lam[np.abs(lam) > 1e-6])


@pytest.mark.parametrize("model", ["unsteady", "quasi_steady"])
def test_zero_airspeed_uncoupled_modes_are_f_h_f_phi_zeta(cfg, model):
    rp = rig_for(cfg, model, 0.0).with_(x_m=0.0)
    lam, _, frac, _, _ = flutter.eigen(rp, 0.0)
    got = structural_roots(lam)
    want = []
    for f, z in ((rp.f_h, rp.zeta_h), (rp.f_phi, rp.zeta_phi)):
        w = 2 * math.pi * f
        want += [complex(-z * w, s * w * math.sqrt(1 - z * z)) for s in (1, -1)]
    np.testing.assert_allclose(got, np.sort_complex(np.array(want)), rtol=1e-7)
    # f_h = 1.5 Hz, f_phi = 2.0 Hz of seed Sec. IV
    assert abs(got.imag.max() / (2 * math.pi) - 2.0 * math.sqrt(1 - rp.zeta_phi ** 2)) < 1e-6
    # eigenvectors: the plunge root is pure plunge, the pitch root pure pitch
    sel = np.abs(lam) > 1e-6
    for l, fr in zip(lam[sel], frac[sel]):
        expected = 1.0 if abs(abs(l.imag) - 2 * math.pi * rp.f_h) < 0.5 else 0.0
        assert fr == pytest.approx(expected, abs=1e-9)


def test_zero_airspeed_coupling_through_x_m(cfg):
    rp = rig_for(cfg, "quasi_steady", 0.0).with_(zeta_h=0.0, zeta_phi=0.0)
    assert rp.x_m == -0.06
    m, je, mx = rp.m, rp.J_e, rp.m_m * rp.x_m * rp.l
    # det(K - w^2 M) = 0: (m J_e - mx^2) w^4 - (m K_phi + J_e K_h) w^2 + K_h K_phi = 0
    a, b, c = m * je - mx * mx, -(m * rp.K_phi + je * rp.K_h), rp.K_h * rp.K_phi
    w2 = np.sort([(-b - math.sqrt(b * b - 4 * a * c)) / (2 * a), (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)])
    lam, _, frac, _, _ = flutter.eigen(rp, 0.0)
    got = np.sort(np.abs(structural_roots(lam).imag))[::2]
    np.testing.assert_allclose(got, np.sqrt(w2), rtol=1e-7)
    # the coupling separates the frequencies: plunge lower, pitch higher than uncoupled
    assert got[0] < 2 * math.pi * rp.f_h < 2 * math.pi * rp.f_phi < got[1]
    # mode shapes: phi/h = -(K_h - w^2 m) / (w^2 mx) from the first row of (K - w^2 M) X = 0
    _, vecs, *_ = flutter.eigen(rp, 0.0)
    for w in got:
        k = int(np.argmin(np.abs(lam - 1j * w)))
        ratio = vecs[plant.X_PHI, k] / vecs[plant.X_H, k]
        assert ratio.real == pytest.approx(-(rp.K_h - w * w * m) / (w * w * mx), rel=1e-6)
        assert abs(ratio.imag) < 1e-8 * abs(ratio)
    # with damping, the coupled roots solve det(M s^2 + C s + K) = 0
    rpd = rig_for(cfg, "unsteady", 0.0)
    M, C, K = flutter.structural_matrices(rpd)
    lam, *_ = flutter.eigen(rpd, 0.0)
    for s in structural_roots(lam):
        assert abs(np.linalg.det(M * s * s + C * s + K)) < 1e-9 * abs(np.linalg.det(M * s * s))


def seed_perturbation_matrix(rp, u):
    """Seed 000 Eqs. (19)-(23) in state form, built here independently of the plant code.

    States [h, h', phi, phi', C_L1, C_L2, C_L2', C_M1, C_M2, C_M2'] (perturbations), SI.
    """
    x_eq = plant.static_equilibrium(rp, u)
    ab = rp.theta0 + x_eq[plant.X_PHI]
    t = rp.l / u
    qs = 0.5 * rp.rho * u * u * math.pi * rp.R0 ** 2
    co = {}
    for z, a, lam, dl, s, st in (("L", rp.a_L, rp.lambda_L, rp.delta_L, rp.s_L, rp.stall_L),
                                 ("M", rp.a_M, rp.lambda_M, rp.delta_M, rp.s_M, rp.stall_M)):
        x = abs(ab) - st.alpha_s
        dc = st.k_stall * x * x * math.copysign(1, ab) if x > 0 else 0.0
        slope = 2 * st.k_stall * x if x > 0 else 0.0
        co[z] = dict(a=a, lam=lam, dl=dl, s=s, slope=slope, w=st.w[0] + st.w[1] * dc * dc,
                     d=st.d[0] + st.d[1] * dc * dc, e=st.e[0] + st.e[1] * dc * dc)
    n = 10
    H, HD, P, PD, L1, L2, L2D, M1, M2, M2D = range(n)
    e = np.eye(n)
    mx = rp.m_m * rp.x_m * rp.l
    # (m + qS0 s_L t/u) h'' - mx phi'' = -C_h h' - K_h h - qS0 (C_L1 + C_L2 + s_L t phi')
    # (-mx - qS0 l s_M t/u) h'' + J phi'' = -C_phi phi' - K_phi phi + qS0 l (C_M1 + C_M2 + s_M t phi')
    Ma = np.array([[rp.m + qs * co["L"]["s"] * t / u, -mx],
                   [-mx - qs * rp.l * co["M"]["s"] * t / u, rp.J_e]])
    R = np.vstack([
        -2 * rp.zeta_h * 2 * math.pi * rp.f_h * rp.m * e[HD] - rp.m * (2 * math.pi * rp.f_h) ** 2 * e[H]
        - qs * (e[L1] + e[L2] + co["L"]["s"] * t * e[PD]),
        -2 * rp.zeta_phi * 2 * math.pi * rp.f_phi * rp.J_e * e[PD] - rp.J_e * (2 * math.pi * rp.f_phi) ** 2 * e[P]
        + qs * rp.l * (e[M1] + e[M2] + co["M"]["s"] * t * e[PD])])
    acc = np.linalg.solve(Ma, R)
    alpha = e[P] + e[HD] / u
    alpha_d = e[PD] + acc[0] / u
    A = np.zeros((n, n))
    A[H], A[HD], A[P], A[PD] = e[HD], acc[0], e[PD], acc[1]
    for z, i1 in (("L", L1), ("M", M1)):
        c = co[z]
        A[i1] = (c["lam"] * c["a"] * alpha + t * c["dl"] * alpha_d - c["lam"] * e[i1]) / t
        A[i1 + 1] = e[i1 + 2]
        A[i1 + 2] = (-c["w"] * c["slope"] * (alpha + c["e"] * t * alpha_d) - c["d"] * t * e[i1 + 2]
                     - c["w"] * e[i1 + 1]) / (t * t)
    return A


@pytest.mark.parametrize("theta0,u", [(0.0, 20.0), (0.0, 45.0), (-5.0, 30.0), (10.0, 25.0), (12.5, 40.0)])
def test_plant_jacobian_is_the_seed_perturbation_system(cfg, theta0, u):
    rp = rig_for(cfg, "unsteady", theta0)
    J, x_eq, idx = flutter.state_matrix(rp, u)
    A = seed_perturbation_matrix(rp, u)
    ab = math.degrees(rp.theta0 + x_eq[plant.X_PHI])
    if theta0 >= 10:
        assert abs(ab) > math.degrees(rp.stall_L.alpha_s)   # stalled equilibrium: Eq. (23) active
    # central differences of the plant: relative 1e-6, plus round-off relative to the row
    tol = 1e-6 * np.abs(A) + 1e-9 * np.abs(A).max(axis=1, keepdims=True)
    assert np.all(np.abs(J - A) <= tol)
    # quasi-steady: the 4 structural states with the static slope dC_z0/d alpha
    Jq, _, idq = flutter.state_matrix(rp.with_(aero_model="quasi_steady"), u)
    assert idq == [plant.X_H, plant.X_HD, plant.X_PHI, plant.X_PD] and Jq.shape == (4, 4)


def routh_hurwitz_flutter(rp):
    """Quasi-steady, linear (theta0 = 0): the quartic det(D(s)) and its Hurwitz boundary.

    D11 = m s^2 + (C_h + qS0 a_L/u) s + K_h, D12 = -mx s^2 + qS0 a_L,
    D21 = -mx s^2 - qS0 l a_M s/u,          D22 = J s^2 + C_phi s + K_phi - qS0 l a_M.
    Flutter where a3 a2 a1 - a4 a1^2 - a0 a3^2 = 0, at omega^2 = a1 / a3.
    """
    m, je, mx = rp.m, rp.J_e, rp.m_m * rp.x_m * rp.l
    wh, wp = 2 * math.pi * rp.f_h, 2 * math.pi * rp.f_phi
    kh, kp, ch, cp = m * wh ** 2, je * wp ** 2, 2 * rp.zeta_h * wh * m, 2 * rp.zeta_phi * wp * je
    s0 = math.pi * rp.R0 ** 2

    def coeffs(u):
        q = 0.5 * rp.rho * u * u
        A, B = q * s0 * rp.a_L, q * s0 * rp.l * rp.a_M / u
        c1, k2 = ch + q * s0 * rp.a_L / u, kp - q * s0 * rp.l * rp.a_M
        return (m * je - mx * mx, m * cp + c1 * je - mx * B, m * k2 + c1 * cp + kh * je + A * mx,
                c1 * k2 + kh * cp + A * B, kh * k2)

    def hurwitz(u):
        a4, a3, a2, a1, a0 = coeffs(u)
        return a3 * a2 * a1 - a4 * a1 * a1 - a0 * a3 * a3

    grid = np.arange(1.0, 68.0, 1.0)
    vals = [hurwitz(u) for u in grid]
    i = next(k for k in range(len(grid) - 1) if vals[k] > 0 >= vals[k + 1])
    uf = brentq(hurwitz, grid[i], grid[i + 1], xtol=1e-12)
    a4, a3, a2, a1, a0 = coeffs(uf)
    return uf, math.sqrt(a1 / a3)


@pytest.mark.parametrize("x_m", [-0.06, -0.1])
def test_quasi_steady_flutter_matches_routh_hurwitz(cfg, x_m):
    rp = rig_for(cfg, "quasi_steady", 0.0).with_(x_m=x_m)
    uf, wf = routh_hurwitz_flutter(rp)
    sw = flutter.eigen_sweep(rp, np.arange(1.0, 68.0, 0.5))
    c = sw.flutter_speed()
    assert c is not None and c.kind == "flutter" and c.direction == "unstable"
    assert c.u == pytest.approx(uf, abs=1e-5)
    assert c.omega == pytest.approx(wf, abs=1e-5)
    assert c.mode == "plunge"       # seed: the quasi-steady flutter is plunge-dominated


def _summary(sw):
    return [(c.kind, c.direction, c.mode, c.u, c.omega) for c in sw.crossings]


@pytest.mark.parametrize("model,theta0", [("unsteady", -5.0), ("unsteady", 10.0), ("quasi_steady", 0.0),
                                          ("quasi_steady", 10.0)])
def test_crossing_speeds_do_not_depend_on_the_step(cfg, model, theta0):
    rp = rig_for(cfg, model, theta0)
    ref = None
    for step in (1.0, 0.5, 0.2):
        got = _summary(flutter.eigen_sweep(rp, np.arange(2.0, 67.0 + 1e-9, step)))
        assert got, "no crossing found"
        if ref is None:
            ref = got
            continue
        assert [g[:3] for g in got] == [r[:3] for r in ref]
        for g, r in zip(got, ref):
            assert g[3] == pytest.approx(r[3], abs=1e-6)
            assert g[4] == pytest.approx(r[4], abs=1e-6)


@pytest.mark.parametrize("model,theta0", [("unsteady", -5.0), ("unsteady", 0.0), ("unsteady", 10.0),
                                          ("quasi_steady", -5.0), ("quasi_steady", 10.0)])
def test_pk_agrees_with_state_space_on_the_imaginary_axis(cfg, model, theta0):
    rp = rig_for(cfg, model, theta0)
    sw = flutter.eigen_sweep(rp, np.arange(2.0, 66.0, 0.5))
    checks = pk.cross_check(rp, sw)
    assert checks, "no flutter crossing to cross-check"
    for c in checks:
        assert abs(c.du) < 1e-5, c
        assert abs(c.domega) < 1e-5, c


def test_pk_off_the_axis_exact_for_quasi_steady_approximate_for_unsteady(cfg):
    """Quasi-steady forces are linear in s: the p-k continuation is exact at every speed.
    Unsteady: the lag makes the imaginary-axis continuation approximate off the axis, the
    more so the more damped the mode (seed 002); the exact Laplace-domain determinant still
    vanishes at the state-space roots."""
    for u in (15.0, 25.0):
        rp = rig_for(cfg, "quasi_steady", 0.0)
        lam, *_ = flutter.eigen(rp, u)
        for root in _structural(lam, rp):
            assert abs(pk.pk_root(rp, u, root) - root) < 1e-9
            assert pk.characteristic_residual(rp, u, root) < 1e-9
        rp = rig_for(cfg, "unsteady", 0.0)
        lam, *_ = flutter.eigen(rp, u)
        plunge, pitch = _structural(lam, rp)
        for root in (plunge, pitch):
            assert pk.characteristic_residual(rp, u, root) < 1e-6
            for cont in ("a", "b"):
                r = pk.pk_root(rp, u, root, cont)
                assert abs(r.imag - root.imag) < 0.01 * root.imag
                if root is pitch:     # heavily damped: p-k damping off by more than 4 %
                    assert abs(r.real - root.real) > 0.04 * abs(root.real)
                else:                 # lightly damped: close to the exact root
                    assert abs(r - root) < 1e-3


def _structural(lam, rp):
    """State-space roots nearest the in-vacuo (plunge, pitch) frequencies, upper half plane."""
    w, _, ip = flutter.invacuo_modes(rp)
    lam = lam[lam.imag > 0]
    order = [ip, 1 - ip]
    return [lam[np.argmin(np.abs(lam - 1j * w[j]))] for j in order]


def test_theta0_sweep_and_figures(cfg, tmp_path):
    res = []
    for model in ("unsteady", "quasi_steady"):
        res.append(flutter.flutter_vs_theta0(rig_for(cfg, model, 0.0), [-5.0, 0.0, 10.0],
                                             np.arange(2.0, 66.0, 1.0)))
    uf = {r.aero_model: r.first_unstable() for r in res}
    assert np.all(np.isfinite(uf["unsteady"])) and np.all(np.isfinite(uf["quasi_steady"]))
    # in the linear range (|alpha_bar| < alpha_s) the flutter speed does not depend on theta0
    assert uf["unsteady"][0] == pytest.approx(uf["unsteady"][1], abs=1e-6)
    sws = [flutter.eigen_sweep(rig_for(cfg, m, -5.0), np.arange(1.0, 66.0, 0.5)) for m in ("unsteady", "quasi_steady")]
    for name, fn in (("vg.png", flutter.plot_vg_vf), ("rl.png", flutter.plot_root_locus)):
        fn(sws, str(tmp_path / name))
        assert (tmp_path / name).stat().st_size > 10000
    flutter.plot_flutter_theta0(res, str(tmp_path / "fig9.png"))
    assert (tmp_path / "fig9.png").stat().st_size > 10000


def test_cli_flutter_json_and_bad_input(tmp_path, capsys):
    import json

    from store_rig.cli import main

    rc = main(["flutter", str(CONFIG / "rig_flutter.yaml"), "--theta0", "-5", "--u", "2:60:1", "--json",
               "--out", str(tmp_path / "out")])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    first = {c["model"]: c["crossings"][0] for c in doc["cases"]}
    assert set(first) == {"unsteady", "quasi_steady"}
    assert all(c["direction"] == "unstable" and c["kind"] == "flutter" for c in first.values())
    assert (tmp_path / "out" / "flutter.json").is_file()
    assert any(p.name.startswith("vg_vf_") for p in (tmp_path / "out").iterdir())
    assert main(["flutter", str(tmp_path / "missing.yaml")]) == 2
    assert "no such configuration file" in capsys.readouterr().err
    assert main(["flutter", str(CONFIG / "rig_flutter.yaml"), "--u", "5:1:1"]) == 2
    assert "--u" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    import re

    bad.write_text(re.sub(r"alpha_s_deg: [0-9.]+", "alpha_s_deg: 2.0", (CONFIG / "rig_flutter.yaml").read_text(), count=1))
    assert main(["flutter", str(bad)]) == 2
    assert "alpha_s_deg" in capsys.readouterr().err

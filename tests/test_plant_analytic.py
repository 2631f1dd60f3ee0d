"""The plant against analytic results (rig-model.md Eqs. 1-2, 7-10; no ROS).

- free decay in each locked DOF at u = 0: natural frequency within 0.5 % and damping ratio
  within 2 % of the configured f_h, zeta_h / f_phi, zeta_phi (fit of a damped cosine; a
  logarithmic decrement as a second, independent estimate);
- static deflection under a constant gust, plunge-only: K_h h = -q S0 a0 alpha with
  alpha = theta0 + alpha_G, for the unsteady and the quasi-steady aerodynamics;
- energy with damping off: structure only (u = 0) the mechanical energy stays constant to
  RK4's own accuracy; with airspeed the change of mechanical energy equals the work of the
  aerodynamic forces, integral of (-L h' + M_e phi') dt.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson
from scipy.optimize import curve_fit

from conftest import CONFIG
from store_rig.model.config import load_run
from store_rig.model.params import rig_params
from store_rig.model.pipeline import initial_state
from store_rig.model.plant import OUTPUT_FIELDS, Plant, static_equilibrium

FS = 800.0
DT = 1.0 / FS
COL = {name: i for i, name in enumerate(OUTPUT_FIELDS)}


def _cfg(run: dict, rig_over: dict | None = None, runfile: str = "identification_lift.yaml") -> dict:
    over = {"run": run}
    if rig_over:
        over["rig"] = rig_over
    return load_run(str(CONFIG / "runs" / runfile), over)


def _free(cfg: dict, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    rp = rig_params(cfg)
    n = int(seconds * FS)
    plant = Plant(rp, DT, cfg["plant"]["substeps"], initial_state(cfg, rp))
    rows = plant.step_block(np.zeros(n), np.zeros(n), np.full(n, cfg["run"]["airspeed"]))
    return np.arange(n) * DT, rows


def _damped(t, a, sigma, wd, ph, c):
    return a * np.exp(-sigma * t) * np.cos(wd * t + ph) + c


def _fit_decay(t, x):
    """(f_n Hz, zeta) of x(t) = A exp(-sigma t) cos(w_d t + ph) + c by least squares."""
    crossings = np.flatnonzero(np.diff(np.signbit(x - x.mean())))
    wd0 = math.pi * (len(crossings) - 1) / (t[crossings[-1]] - t[crossings[0]])
    p, _ = curve_fit(_damped, t, x, p0=[x[0], 0.1, wd0, 0.0, 0.0], maxfev=20000)
    sigma, wd = p[1], abs(p[2])
    wn = math.hypot(wd, sigma)
    return wn / (2 * math.pi), sigma / wn


def _log_decrement(t, x):
    """(f_n Hz, zeta) from successive positive peaks: delta = ln(x_i / x_{i+1})."""
    pk = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (x[1:-1] > 0)) + 1
    # parabolic refinement of the peak times and values
    y0, y1, y2 = x[pk - 1], x[pk], x[pk + 1]
    off = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    tp = t[pk] + off * DT
    xp = y1 - 0.25 * (y0 - y2) * off
    delta = np.mean(np.diff(np.log(xp)))
    wd = 2 * math.pi / np.mean(np.diff(tp))
    zeta = -delta / math.sqrt(4 * math.pi ** 2 + delta ** 2)
    return math.sqrt(1 - zeta ** 2) ** -1 * wd / (2 * math.pi), zeta


@pytest.mark.parametrize("dof, field, f_key, z_key, perturbation", [
    ("plunge_only", "h", "f_h", "zeta_h", {"h": 0.004}),
    ("pitch_only", "phi", "f_phi", "zeta_phi", {"phi_deg": 2.0}),
])
def test_free_decay_frequency_and_damping(dof, field, f_key, z_key, perturbation):
    cfg = _cfg({"dof_mode": dof, "airspeed": 0.0, "initial_perturbation": perturbation})
    st = cfg["rig"]["published"]["structure"]
    t, rows = _free(cfg, 20.0)
    x = rows[:, COL[field]]
    other = rows[:, COL["phi" if field == "h" else "h"]]
    assert np.all(other == 0.0), "the locked DOF moved"
    for f_n, zeta in (_fit_decay(t, x), _log_decrement(t, x)):
        assert f_n == pytest.approx(st[f_key], rel=0.005), f"{f_key}: {f_n:.5f} Hz vs {st[f_key]} Hz"
        assert zeta == pytest.approx(st[z_key], rel=0.02), f"{z_key}: {zeta:.6f} vs {st[z_key]}"


@pytest.mark.parametrize("aero_model", ["unsteady", "quasi_steady"])
@pytest.mark.parametrize("theta0_deg", [0.0, 2.0])
def test_static_deflection_under_constant_gust(aero_model, theta0_deg):
    u, alpha_g = 25.7, math.radians(1.0)
    cfg = _cfg({"dof_mode": "plunge_only", "airspeed": u, "aero_model": aero_model, "theta0_deg": theta0_deg})
    rp = rig_params(cfg)
    n = int(60.0 * FS)
    plant = Plant(rp, DT, 1, static_equilibrium(rp, u))
    rows = plant.step_block(np.full(n, alpha_g), np.zeros(n), np.full(n, u))
    h_end = rows[-int(5 * FS):, COL["h"]].mean()
    alpha = rp.theta0 + alpha_g
    h_theory = -rp.q(u) * rp.S0 * rp.a_L * alpha / rp.K_h
    assert h_end == pytest.approx(h_theory, rel=1e-4), f"h = {h_end:.6e} m, K_h h = -q S0 a0 alpha gives {h_theory:.6e} m"
    # the response really moved there: it started at the gust-free equilibrium
    gust_part = -rp.q(u) * rp.S0 * rp.a_L * alpha_g / rp.K_h
    assert h_end - rows[0, COL["h"]] == pytest.approx(gust_part, rel=1e-3)


def _energy(rp, rows):
    """Mechanical energy: T = (m h'^2 - 2 m_m X_m h' phi' + J_e phi'^2)/2, V = (K_h h^2 + K_phi phi^2)/2."""
    h, hd = rows[:, COL["h"]], rows[:, COL["h_dot"]]
    phi, pd = rows[:, COL["phi"]], rows[:, COL["phi_dot"]]
    mx = rp.m_m * rp.X_m
    return 0.5 * (rp.m * hd ** 2 - 2 * mx * hd * pd + rp.J_e * pd ** 2) + 0.5 * (rp.K_h * h ** 2 + rp.K_phi * phi ** 2)


def test_energy_constant_without_damping_or_air():
    cfg = _cfg({"dof_mode": "coupled", "airspeed": 0.0,
                "initial_perturbation": {"h": 0.004, "phi_deg": 2.0}},
               {"published": {"structure": {"zeta_h": 0.0, "zeta_phi": 0.0, "x_m": -0.06}}})  # inertial coupling
    rp = rig_params(cfg)
    assert rp.X_m != 0
    seconds = 30.0
    t, rows = _free(cfg, seconds)
    e = _energy(rp, rows)
    drift = np.max(np.abs(e - e[0])) / e[0]
    # RK4 on an undamped oscillator loses |R(i w h)|^2 - 1 ~ (w h)^6 / 72 of the energy per step
    w_max = max(np.abs(np.linalg.eigvals(
        np.linalg.solve([[rp.m, -rp.m_m * rp.X_m], [-rp.m_m * rp.X_m, rp.J_e]], np.diag([rp.K_h, rp.K_phi])))) ** 0.5)
    bound = len(t) * (w_max * DT) ** 6 / 72
    assert drift <= 2 * bound + 1e-12, f"energy drift {drift:.3e} > RK4 bound {2 * bound:.3e}"
    # both DOF really exchanged energy (coupling active), so the check is not trivial
    assert np.ptp(0.5 * rp.K_h * rows[:, COL["h"]] ** 2) > 0.1 * e[0]
    # and the same check fails with damping on
    cfg_d = _cfg({"dof_mode": "coupled", "airspeed": 0.0, "initial_perturbation": {"h": 0.004, "phi_deg": 2.0}})
    rp_d = rig_params(cfg_d)
    e_d = _energy(rp_d, _free(cfg_d, seconds)[1])
    assert abs(e_d[-1] - e_d[0]) / e_d[0] > 1e3 * 2 * bound


@pytest.mark.parametrize("dof", ["plunge_only", "coupled"])
def test_energy_change_equals_aerodynamic_work(dof):
    cfg = _cfg({"dof_mode": dof, "airspeed": 25.7, "initial_perturbation": {"h": 0.002, "phi_deg": 0.5}},
               {"published": {"structure": {"zeta_h": 0.0, "zeta_phi": 0.0}}})
    # a smooth gust (harmonic + 2-omega part): the sampled power is then smooth enough for
    # Simpson's rule at 800 Hz; broadband turbulence would make the quadrature, not the
    # model, the larger error
    cfg["gust"].update(turbulence_deg=0.0, wander_amplitude=0.0, wander_phase_deg=0.0)
    from store_rig.model.pipeline import blocks, build_rig

    rig = build_rig(cfg)
    rp = rig.rp
    parts = list(blocks(rig, n_samples=int(10 * FS)))
    rows = np.concatenate([np.column_stack([b.state[f] for f in OUTPUT_FIELDS]) for b in parts])
    u = rows[:, COL["airspeed"]]
    q = 0.5 * rp.rho * u ** 2
    lift = q * rp.S0 * rows[:, COL["c_l"]]
    moment = q * rp.S0 * rp.l * rows[:, COL["c_m"]]
    power = -lift * rows[:, COL["h_dot"]] + moment * rows[:, COL["phi_dot"]]
    work = cumulative_simpson(power, dx=DT, initial=0.0)
    e = _energy(rp, rows)
    de = e - e[0]
    scale = np.max(np.abs(de))
    assert scale > 1e-4 * e[0], "the gust did no work: the test would be empty"
    err = np.max(np.abs(de - work)) / scale
    assert err < 5e-5, f"energy change and aerodynamic work differ by {err:.2e} of max |dE|"


def test_ramp_airspeed_from_conditions_follows_the_tunnel_schedule():
    """What a RunConditions receiver reconstructs (airspeed at the stamp, target, rate) is the
    tunnel's own sample-by-sample path, up and down, held at the target."""
    from store_rig.model.airspeed import AirspeedSchedule, ramp_airspeed

    dt = 1.0 / 800.0
    sched = AirspeedSchedule(22.0, dt, [{"t": 1.0, "target": 29.0, "rate": 0.5},
                                        {"t": 20.0, "target": 20.0, "rate": 2.0}])
    u = sched.block(800 * 30)
    up, down = 800, 800 * 20
    for k_ref, target, rate, end in ((up, 29.0, 0.5, down), (down, 20.0, 2.0, u.size)):
        r = ramp_airspeed(u[k_ref], k_ref, target, rate, dt, k_ref, end - k_ref)
        assert np.max(np.abs(r - u[k_ref:end])) < 1e-9
    assert np.all(ramp_airspeed(25.0, 100, 25.0, 0.5, dt, 0, 10) == 25.0)
    assert np.all(ramp_airspeed(25.0, 100, 29.0, 0.0, dt, 0, 10) == 25.0)


def test_conditions_airspeed_keeps_the_ramp_path_when_the_ramp_ends_mid_block():
    """The message that ends a ramp is stamped at the start of the block in which the target
    is reached; the samples of that block before the target keep their ramp values."""
    from store_rig.model.airspeed import AirspeedSchedule, ConditionsAirspeed

    fs, n = 800.0, 40
    sched = AirspeedSchedule(26.0, 1.0 / fs, [{"t": 0.5, "target": 25.9775, "rate": 2.0}])
    u = sched.block(n * 40)
    k_start = 400
    k_end = int(np.argmax(u == 25.9775))          # reached 9 samples into a block
    assert k_end % n != 0
    tunnel = ConditionsAirspeed(26.0, fs)
    tunnel.update(u[k_start], int(k_start * 1e9 / fs), 25.9775, 2.0)
    b0 = k_end - k_end % n
    tunnel.update(25.9775, int(b0 * 1e9 / fs), 25.9775, 0.0)   # arrives before that block is used
    got = np.broadcast_to(tunnel.block(b0, n, 0), (n,))
    assert np.max(np.abs(got - u[b0:b0 + n])) < 1e-9
    tunnel.update(24.0, int((b0 + 2 * n) * 1e9 / fs), 24.0, 0.0)    # a step elsewhere: taken as given
    assert tunnel.block(b0 + 2 * n, n, 0) == 24.0

"""The emulated rig without ROS: gust -> plant -> sensors, block by block.

The nodes hold one stage each (:class:`~store_rig.model.gust.GustGenerator`,
:class:`~store_rig.model.plant.Plant`, :class:`~store_rig.model.sensors.SensorBank`); this module builds
the same stages from a configuration and chains them in-process, so an offline run gives
the numbers the node suite publishes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .airspeed import AirspeedSchedule
from .config import ConfigError
from .gust import GustGenerator
from .params import RigParams, rig_params
from .plant import OUTPUT_FIELDS, RK4_LIMIT, X_H, X_HD, X_PD, X_PHI, Plant, stability_margin, static_equilibrium
from .sensors import SensorBank


def check_time_step(cfg: dict, rp: RigParams) -> None:
    """Refuse a sample rate / substep count for which RK4 is not safely stable.

    Raises :class:`ConfigError` naming ``run.sample_rate`` with the largest |lambda| h found
    over the run's airspeeds and the substep count that would do.
    """
    dt = 1.0 / cfg["run"]["sample_rate"]
    sub = cfg["plant"]["substeps"]
    speeds = {cfg["run"]["airspeed"]} | {float(s["target"]) for s in cfg["run"]["airspeed_schedule"]}
    worst, where = stability_margin(rp, sorted(speeds), dt, sub)
    if worst > RK4_LIMIT:
        need = math.ceil(sub * worst / RK4_LIMIT)
        raise ConfigError(
            "run.sample_rate",
            f"time step {dt / sub:.3g} s is too large for a stable RK4 integration at u = {where:g} m/s "
            f"(|lambda| h = {worst:.2f} > {RK4_LIMIT}); raise run.sample_rate or set plant.substeps >= {need}",
            cfg.get("source", {}).get("run_file"))


def initial_state(cfg: dict, rp: RigParams) -> np.ndarray:
    """Static equilibrium at the initial airspeed plus the configured perturbation."""
    x = static_equilibrium(rp, cfg["run"]["airspeed"])
    ip = cfg["run"]["initial_perturbation"]
    if rp.dof_mode != "pitch_only":
        x[X_H] += ip["h"]
        x[X_HD] += ip["h_dot"]
    if rp.dof_mode != "plunge_only":
        x[X_PHI] += math.radians(ip["phi_deg"])
        x[X_PD] += ip["phi_dot"]
    return x


@dataclass
class Rig:
    """The stages of one run, built from a validated configuration."""

    cfg: dict
    rp: RigParams
    dt: float
    gust: GustGenerator
    airspeed: AirspeedSchedule
    plant: Plant
    sensors: SensorBank

    @property
    def n_samples(self) -> int:
        return int(round(self.cfg["run"]["duration"] / self.dt))


def build_rig(cfg: dict, check: bool = True) -> Rig:
    """All stages for ``cfg``; with ``check`` the time step is verified first."""
    rp = rig_params(cfg)
    x_eq = static_equilibrium(rp, cfg["run"]["airspeed"])
    rp = rp.with_(phi_stop_center=float(x_eq[X_PHI]))
    if check:
        check_time_step(cfg, rp)
    dt = 1.0 / cfg["run"]["sample_rate"]
    seed = cfg["run"]["seed"]
    return Rig(
        cfg=cfg, rp=rp, dt=dt,
        gust=GustGenerator(cfg["gust"], dt, seed),
        airspeed=AirspeedSchedule(cfg["run"]["airspeed"], dt, cfg["run"]["airspeed_schedule"]),
        plant=Plant(rp, dt, cfg["plant"]["substeps"], initial_state(cfg, rp)),
        sensors=SensorBank(cfg["sensors"], dt, seed, rp.probe_gain, rp.rho),
    )


def rows_to_dict(rows: np.ndarray, alpha_g: np.ndarray) -> dict:
    """Plant output rows as ``{field: array}`` plus the gust input ``alpha_g``."""
    d = {name: rows[:, i] for i, name in enumerate(OUTPUT_FIELDS)}
    d["alpha_g"] = np.asarray(alpha_g)
    return d


@dataclass
class Block:
    """One block of the run: sample indices [k0, k0 + n)."""

    index: int
    k0: int
    gust: dict
    state: dict
    sensors: dict


def blocks(rig: Rig, n_samples: int | None = None, block_size: int | None = None) -> Iterator[Block]:
    """Run the chain, yielding one :class:`Block` per ``block_size`` samples."""
    total = rig.n_samples if n_samples is None else n_samples
    bs = block_size or rig.cfg["run"]["block_size"]
    k0 = 0
    i = 0
    while k0 < total:
        n = min(bs, total - k0)
        g = rig.gust.block(n)
        u = rig.airspeed.block(n)
        rows = rig.plant.step_block(g["alpha_g"], g["alpha_g_dot"], u)
        st = rows_to_dict(rows, g["alpha_g"])
        yield Block(i, k0, g, st, rig.sensors.process(st))
        k0 += n
        i += 1


def simulate_run(cfg: dict, n_samples: int | None = None) -> dict:
    """Whole run in memory: ``{"t", "gust": {...}, "state": {...}, "sensors": {...}}`` arrays."""
    rig = build_rig(cfg)
    parts = list(blocks(rig, n_samples))
    cat = lambda key, sub: {k: np.concatenate([getattr(b, key)[k] for b in parts]) for k in sub}
    gust_keys = ("t", "alpha_g", "alpha_g_dot")
    return {
        "t": np.concatenate([b.gust["t"] for b in parts]),
        "gust": cat("gust", gust_keys),
        "state": cat("state", list(parts[0].state)),
        "sensors": cat("sensors", list(parts[0].sensors)),
        "rig": rig,
    }

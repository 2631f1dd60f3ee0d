"""A recording as the mismatch tool sees it: calibrated sensor channels plus run conditions.

Nothing else of a run reaches the tool: not the plant state, not the configuration the
recording was made with.  A :class:`Recording` comes from a bag (:func:`.bagio.read_recording`), from an
in-memory offline run (:func:`from_run`) or from an imported CSV (via a bag).

Channels (SI, see :data:`store_rig.model.sensors.CHANNELS`): ``rvdt_plunge`` h (m),
``rvdt_pitch`` phi (rad), ``accel_plunge`` h'' (m/s^2), ``accel_pitch`` phi'' (rad/s^2),
``gust_probe`` Delta p (Pa).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from ..errors import UserError

DOF_CHANNELS = {
    "plunge_only": ("rvdt_plunge", "accel_plunge"),
    "pitch_only": ("rvdt_pitch", "accel_pitch"),
    "coupled": ("rvdt_plunge", "rvdt_pitch", "accel_plunge", "accel_pitch"),
}
LOCKED_CHANNELS = {
    "plunge_only": ("rvdt_pitch", "accel_pitch"),
    "pitch_only": ("rvdt_plunge", "accel_plunge"),
    "coupled": (),
}
PROBE = "gust_probe"
PLUNGE_CHANNELS_ALL = ("rvdt_plunge", "accel_plunge")
PITCH_CHANNELS_ALL = ("rvdt_pitch", "accel_pitch")


@dataclass
class Recording:
    """Sensor samples of one run.

    Attributes
    ----------
    dt : float
        Sample period, s.
    channels : dict
        ``{channel: samples}`` in the channel's SI unit, all of the same length.
    conditions : dict
        What the recording says about the run: any of ``airspeed`` (m/s), ``theta0`` (rad),
        ``dof_mode``, ``air_density`` (kg/m^3).  Checked against the model, never used to
        change it.
    declared_noise : dict
        ``{channel: noise_std}`` as declared by the DAQ (sensor messages), if known.
    source : str
        Where the data came from (for messages).
    airspeed : ndarray or None
        Airspeed per sample (m/s) when it changes during the run (steps, ramps), as the
        conditions topic records it; None for a run at constant airspeed.
    """

    dt: float
    channels: dict
    conditions: dict = field(default_factory=dict)
    declared_noise: dict = field(default_factory=dict)
    source: str = "recording"
    t0: float = 0.0
    airspeed: np.ndarray | None = None

    def __post_init__(self):
        lens = {k: len(v) for k, v in self.channels.items()}
        if not lens:
            raise UserError(f"{self.source}: no sensor channels recorded")
        if len(set(lens.values())) != 1:
            raise UserError(f"{self.source}: channels have different lengths {lens}")
        for k, v in self.channels.items():
            v = np.asarray(v, dtype=float)
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                raise UserError(f"{self.source}: channel {k} has {bad.size} non-finite samples "
                                f"(first at sample {bad[0]})")
            self.channels[k] = v
        if self.airspeed is not None and len(self.airspeed) != self.n:
            raise UserError(f"{self.source}: airspeed series has {len(self.airspeed)} samples, "
                            f"the channels {self.n}")

    @property
    def n(self) -> int:
        return len(next(iter(self.channels.values())))

    @property
    def t(self) -> np.ndarray:
        return self.t0 + np.arange(self.n) * self.dt

    @property
    def duration(self) -> float:
        return self.n * self.dt

    def require(self, names: Iterable[str]) -> None:
        missing = [c for c in names if c not in self.channels]
        if missing:
            raise UserError(f"{self.source}: channel(s) {', '.join(missing)} not recorded; "
                            f"recorded: {', '.join(sorted(self.channels))}")

    def segment(self, k0: int, k1: int) -> "Recording":
        return Recording(self.dt, {k: v[k0:k1].copy() for k, v in self.channels.items()},
                         dict(self.conditions), dict(self.declared_noise), self.source,
                         self.t0 + k0 * self.dt,
                         None if self.airspeed is None else self.airspeed[k0:k1].copy())


def from_run(run: dict, conditions: dict | None = None, source: str = "offline run") -> Recording:
    """The sensor part of :func:`store_rig.model.pipeline.simulate_run` output (state is dropped)."""
    rig = run.get("rig")
    dt = float(rig.dt) if rig is not None else float(run["t"][1] - run["t"][0])
    cond = dict(conditions or {})
    if rig is not None and not cond:
        c = rig.cfg["run"]
        cond = {"airspeed": c["airspeed"], "theta0": math.radians(c["theta0_deg"]),
                "dof_mode": c["dof_mode"]}
    noise = {}
    if rig is not None:
        noise = {n: ch.noise_std for n, ch in rig.sensors.channels.items()}
    return Recording(dt, {k: np.array(v, dtype=float) for k, v in run["sensors"].items()}, cond,
                     noise, source)

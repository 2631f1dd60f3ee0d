"""Flutter test campaign (seed 003's procedure) as a ROS-free state machine.

Seed 003 Sec. IV.C: with the model at its initial angle theta0, the dynamic pressure is
raised gradually until a divergent flutter condition is reached; mechanical stops limit the
oscillation to +-10 deg about the equilibrium, and as soon as they are reached the pressure
is decreased rapidly to regain a stable condition.  Here:

* theta0 and the DOF mode belong to the run (the plant is built with them); the campaign
  checks them (:meth:`Campaign.check_conditions`) and the offline runner sets them;
* the airspeed starts at ``u_start`` and is held ``start_hold`` s, then either ramps at the
  constant ``rate`` (``mode = "ramp"``) or climbs in steps of ``step`` m/s at ``rate``, each
  held ``hold`` s (``mode = "steps"``, the sub-critical steps from which the flutter speed
  is predicted, :mod:`store_rig.monitor.flutter_margin`), never above ``u_max``;
* when the LCO detector (:mod:`store_rig.monitor.lco`) reports one of ``alarm_classes`` (growing,
  limit cycle, quasi-periodic, chaotic, diverged -- the last includes reaching the stops)
  on ``alarm_reports`` consecutive reports, the airspeed is backed off to ``backoff_to``
  at ``backoff_rate`` (fast), held ``recover_hold`` s, and the campaign ends;
* reaching ``u_max`` without an alarm also ends it (backed off the same way).

Every transition is an :class:`Event` (time, state, airspeed, what triggered it); the
commands are ``(target m/s, rate m/s^2)`` pairs as :class:`store_rig_msgs.msg.AirspeedCommand`
carries them.  :func:`run_offline` runs the whole campaign on the offline chain
(:func:`store_rig.model.pipeline.blocks`), with the airspeed commands applied from the next block
as the ``store_plant`` node applies them.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Iterable

import numpy as np

from ..model.config import ConfigError
from .flutter_margin import FlutterPrediction, MarginMonitor
from .lco.classes import ALARM_CLASSES, CLASSES, CycleReport
from .lco.detector import LcoDetector

STATES = ("idle", "start_hold", "climb", "hold", "backoff", "recover", "done")


@dataclass
class CampaignSettings:
    """Settings of one campaign (units in the comments)."""

    theta0_deg: float = 10.0          # deg, initial pitch angle of the run
    dof_mode: str = "coupled"         # plunge_only, pitch_only, coupled
    aero_model: str = "unsteady"      # of the run (checked, not changed)
    mode: str = "steps"               # "steps" or "ramp"
    u_start: float = 16.0             # m/s
    u_max: float = 34.0               # m/s, never exceeded
    step: float = 1.5                 # m/s, steps mode
    hold: float = 240.0               # s per step, steps mode
    rate: float = 0.05                # m/s^2, ramp rate (and between steps)
    start_hold: float = 60.0          # s at u_start
    backoff_to: float = 15.0          # m/s
    backoff_rate: float = 2.0         # m/s^2
    recover_hold: float = 60.0        # s after the back-off
    alarm_reports: int = 1            # consecutive alarm reports that trigger the back-off
    alarm_classes: tuple = ALARM_CLASSES
    stops_deg: float = 10.0           # deg, amplitude stops about the equilibrium

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first bad field."""
        if self.mode not in ("steps", "ramp"):
            raise ConfigError("campaign.mode", f"must be 'steps' or 'ramp', got {self.mode!r}")
        if self.dof_mode not in ("plunge_only", "pitch_only", "coupled"):
            raise ConfigError("campaign.dof_mode", f"must be plunge_only, pitch_only or coupled, got {self.dof_mode!r}")
        if self.aero_model not in ("unsteady", "quasi_steady"):
            raise ConfigError("campaign.aero_model", f"must be unsteady or quasi_steady, got {self.aero_model!r}")
        for name in ("u_start", "u_max", "step", "hold", "rate", "start_hold", "backoff_to", "backoff_rate",
                     "recover_hold", "stops_deg", "theta0_deg"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ConfigError(f"campaign.{name}", f"must be a finite number, got {v!r}")
        for name in ("step", "hold", "rate", "backoff_rate", "stops_deg"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"campaign.{name}", f"must be > 0, got {getattr(self, name)!r}")
        for name in ("start_hold", "recover_hold", "backoff_to"):
            if getattr(self, name) < 0:
                raise ConfigError(f"campaign.{name}", f"must be >= 0, got {getattr(self, name)!r}")
        if not 0 < self.u_start < self.u_max <= 80:
            raise ConfigError("campaign.u_max", f"need 0 < u_start ({self.u_start}) < u_max ({self.u_max}) <= 80 m/s")
        if self.backoff_to > self.u_start:
            raise ConfigError("campaign.backoff_to", f"{self.backoff_to} m/s is above u_start {self.u_start} m/s")
        if not isinstance(self.alarm_reports, int) or self.alarm_reports < 1:
            raise ConfigError("campaign.alarm_reports", f"must be an integer >= 1, got {self.alarm_reports!r}")
        bad = [c for c in self.alarm_classes if c not in CLASSES]
        if bad or not self.alarm_classes:
            raise ConfigError("campaign.alarm_classes", f"unknown or empty: {bad} (known: {', '.join(CLASSES)})")

    @classmethod
    def from_dict(cls, d: dict | None) -> "CampaignSettings":
        d = dict(d or {})
        names = {f.name for f in fields(cls)}
        for k in d:
            if k not in names:
                raise ConfigError(f"campaign.{k}", f"unknown key (known: {', '.join(sorted(names))})")
        if "alarm_classes" in d:
            d["alarm_classes"] = tuple(d["alarm_classes"])
        s = cls(**d)
        s.validate()
        return s


@dataclass
class Event:
    """One transition of the campaign."""

    t: float                # s, run time
    state: str              # state entered
    airspeed: float         # m/s at the transition
    target: float           # m/s, commanded target (NaN: no command)
    rate: float             # m/s^2 of the command
    why: str


class Campaign:
    """The state machine: feed it time, airspeed and detector reports; it returns commands."""

    def __init__(self, settings: CampaignSettings):
        settings.validate()
        self.s = settings
        self.state = "idle"
        self.events: list[Event] = []
        self.t_state = 0.0
        self.target = math.nan
        self.alarm: CycleReport | None = None
        self._alarm_run = 0
        self.prediction = FlutterPrediction()
        self.u_alarm = math.nan

    @property
    def done(self) -> bool:
        return self.state == "done"

    def check_conditions(self, theta0: float, dof_mode: str, aero_model: str | None = None) -> None:
        """Refuse a run whose theta0 (rad) or DOF mode differs from the campaign's."""
        if abs(math.degrees(theta0) - self.s.theta0_deg) > 1e-6:
            raise ConfigError("campaign.theta0_deg", f"{self.s.theta0_deg} deg, but the run has theta0 = "
                                                      f"{math.degrees(theta0):g} deg")
        if dof_mode != self.s.dof_mode:
            raise ConfigError("campaign.dof_mode", f"{self.s.dof_mode}, but the run is {dof_mode}")
        if aero_model is not None and aero_model != self.s.aero_model:
            raise ConfigError("campaign.aero_model", f"{self.s.aero_model}, but the run uses {aero_model}")

    def _go(self, t: float, state: str, u: float, why: str, target: float = math.nan, rate: float = 0.0):
        self.state = state
        self.t_state = t
        cmd = None
        if math.isfinite(target):
            self.target = float(target)
            cmd = (float(target), float(rate))
        self.events.append(Event(float(t), state, float(u), float(target), float(rate), why))
        return cmd

    def start(self, t: float, u: float) -> list[tuple[float, float]]:
        """Begin: command u_start (as a step when the tunnel is below it)."""
        cmd = self._go(t, "start_hold", u, f"campaign starts at {self.s.u_start:g} m/s",
                       self.s.u_start, self.s.rate)
        return [cmd]

    def update(self, t: float, u: float, reports: Iterable[CycleReport] = (),
               prediction: FlutterPrediction | None = None) -> list:
        """Advance to time ``t`` (s) with the current airspeed ``u`` (m/s) and new reports.

        Returns the airspeed commands to send now (possibly none).
        """
        s = self.s
        if prediction is not None:
            self.prediction = prediction
        cmds = []
        if self.state in ("start_hold", "climb", "hold"):
            for r in reports:
                if r.classification in s.alarm_classes:
                    self._alarm_run += 1
                    if self._alarm_run >= s.alarm_reports and self.alarm is None:
                        self.alarm = r
                        self.u_alarm = float(u)
                else:
                    self._alarm_run = 0
            if self.alarm is not None:
                r = self.alarm
                cmds.append(self._go(t, "backoff", u, f"{r.classification} at t = {r.t:.2f} s, u = {u:.3f} m/s "
                                     f"(amplitude {math.degrees(r.amplitude_peak):.3g} deg): {r.reason}",
                                     s.backoff_to, s.backoff_rate))
                return cmds
        if self.state == "start_hold":
            if abs(u - s.u_start) < 1e-9 and t - self.t_state >= s.start_hold:
                cmds.append(self._climb(t, u))
        elif self.state == "climb":
            if abs(u - self.target) < 1e-9:
                if s.mode == "ramp" or self.target >= s.u_max:
                    cmds.append(self._go(t, "backoff", u, f"u_max = {s.u_max:g} m/s reached without an alarm",
                                         s.backoff_to, s.backoff_rate))
                else:
                    self._go(t, "hold", u, f"holding {u:.3f} m/s for {s.hold:g} s")
        elif self.state == "hold":
            if t - self.t_state >= s.hold:
                cmds.append(self._climb(t, u))
        elif self.state == "backoff":
            if abs(u - self.target) < 1e-9:
                self._go(t, "recover", u, f"backed off to {u:.3f} m/s; holding {s.recover_hold:g} s")
        elif self.state == "recover":
            if t - self.t_state >= s.recover_hold:
                self._go(t, "done", u, "campaign complete")
        return [c for c in cmds if c is not None]

    def _climb(self, t: float, u: float):
        s = self.s
        if s.mode == "ramp":
            return self._go(t, "climb", u, f"ramp to {s.u_max:g} m/s at {s.rate:g} m/s^2", s.u_max, s.rate)
        nxt = min(s.u_max, u + s.step)
        return self._go(t, "climb", u, f"step to {nxt:.3f} m/s at {s.rate:g} m/s^2", nxt, s.rate)

    def summary(self) -> dict:
        return {"state": self.state, "alarm": None if self.alarm is None else self.alarm.to_dict(),
                "u_alarm": self.u_alarm, "events": [asdict(e) for e in self.events],
                "prediction": self.prediction.to_dict()}


# -- offline run ----------------------------------------------------------------------------
@dataclass
class CampaignResult:
    """Everything an offline campaign produced."""

    settings: CampaignSettings
    events: list
    reports: list                 # CycleReport, all of them
    predictions: list             # (t, FlutterPrediction) after each identified step
    steps: list                   # StepModes
    t: np.ndarray                 # s, decimated history
    airspeed: np.ndarray          # m/s
    pitch: np.ndarray             # rad, rvdt_pitch
    u_alarm: float
    alarm: CycleReport | None
    simulated: float              # s
    state: str


def campaign_overrides(s: CampaignSettings) -> dict:
    """Run-file overrides that put the plant in the campaign's condition (theta0, DOF, stops)."""
    return {"run": {"theta0_deg": float(s.theta0_deg), "dof_mode": s.dof_mode, "aero_model": s.aero_model,
                    "airspeed": float(s.u_start), "airspeed_schedule": []},
            "rig": {"extra_physics": {"amplitude_stops_deg": float(s.stops_deg)}}}


def run_offline(cfg: dict, settings: CampaignSettings, detector_kw: dict | None = None,
                margin_kw: dict | None = None, record_rate: float = 20.0, progress: bool = False) -> CampaignResult:
    """Run the campaign on the offline chain gust -> plant -> sensors (``cfg`` validated).

    The detector sees ``rvdt_pitch`` with the airspeed of each sample; the margin monitor
    sees ``rvdt_pitch`` and ``rvdt_plunge``.  The run stops when the campaign is done or at
    ``run.duration``.  ``detector_kw`` are :class:`store_rig.monitor.lco.LcoThresholds` fields
    (``stop_amplitude`` defaults to the campaign's stops).
    """
    from ..model.pipeline import blocks, build_rig

    settings.validate()
    camp = Campaign(settings)
    rig = build_rig(cfg)
    camp.check_conditions(rig.rp.theta0, rig.rp.dof_mode, rig.rp.aero_model)
    dt = rig.dt
    kw = {"stop_amplitude": math.radians(settings.stops_deg)}
    kw.update(detector_kw or {})
    det = LcoDetector(dt, "rvdt_pitch", **kw)
    mon = MarginMonitor(dt, rho=rig.rp.rho, **(margin_kw or {}))
    for target, rate in camp.start(0.0, rig.airspeed.u):
        rig.airspeed.command(target, rate)
    reports, preds, steps = [], [], []
    dec = max(1, int(round(1.0 / (record_rate * dt))))
    ht, hu, hp = [], [], []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=rig.n_samples, unit="sample", desc="campaign", leave=False)
    t_end = 0.0
    for b in blocks(rig):
        n = b.sensors["rvdt_pitch"].size
        u = b.state["airspeed"]
        t0 = b.k0 * dt
        # the gust probe as the measured excitation, as the lco_detector node takes it
        reps = det.update(b.sensors["rvdt_pitch"], t0, u, b.sensors.get("gust_probe"))
        reports += reps
        st = mon.update(np.column_stack([b.sensors["rvdt_pitch"], b.sensors["rvdt_plunge"]]), u)
        t_end = (b.k0 + n - 1) * dt
        if st is not None:
            steps.append(st)
            preds.append((t_end, mon.prediction))
        for target, rate in camp.update(t_end, float(u[-1]), reps, mon.prediction):
            rig.airspeed.command(target, rate)
        sel = slice((-b.k0) % dec, None, dec)
        ht.append((b.k0 + np.arange(n)[sel]) * dt)
        hu.append(u[sel])
        hp.append(b.sensors["rvdt_pitch"][sel])
        if bar is not None:
            bar.update(n)
        if camp.done:
            break
    if bar is not None:
        bar.close()
    cat = lambda a: np.concatenate(a) if a else np.zeros(0)
    return CampaignResult(settings=settings, events=camp.events, reports=reports, predictions=preds,
                          steps=steps, t=cat(ht), airspeed=cat(hu), pitch=cat(hp), u_alarm=camp.u_alarm,
                          alarm=camp.alarm, simulated=t_end, state=camp.state)


def plot_campaign(res: CampaignResult, path: str, title: str = "") -> None:
    """Airspeed, pitch and LCO status against time, with the predicted flutter speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    ax[0].plot(res.t, res.airspeed, lw=1.0, label="airspeed")
    for tp, p in res.predictions:
        if math.isfinite(p.u_zw):
            lo = max(0.0, p.u_zw - p.u_zw_p05) if math.isfinite(p.u_zw_p05) else 0.0
            hi = max(0.0, p.u_zw_p95 - p.u_zw) if math.isfinite(p.u_zw_p95) else 0.0
            ax[0].errorbar([tp], [p.u_zw], yerr=[[lo], [hi]],
                           fmt="o", color="C3", ms=4, label="ZW prediction (5-95 %)" if tp == res.predictions[0][0] else None)
    if math.isfinite(res.u_alarm):
        ax[0].axhline(res.u_alarm, color="k", ls="--", lw=0.7, label=f"alarm at {res.u_alarm:.2f} m/s")
    ax[0].set_ylabel("u, m/s")
    ax[0].legend(fontsize=7)
    ax[1].plot(res.t, np.degrees(res.pitch), lw=0.4)
    ax[1].axhline(np.degrees(np.median(res.pitch[: max(1, len(res.pitch) // 20)])) + res.settings.stops_deg,
                  color="r", lw=0.6, ls=":")
    ax[1].set_ylabel("rvdt_pitch, deg")
    codes = [CLASSES.index(r.classification) for r in res.reports]
    ax[2].step([r.t for r in res.reports], codes, where="post", lw=0.8)
    ax[2].set_yticks(range(len(CLASSES)))
    ax[2].set_yticklabels(CLASSES, fontsize=7)
    ax[2].set_xlabel("t, s")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(title or f"campaign, theta0 = {res.settings.theta0_deg:g} deg, {res.settings.mode}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

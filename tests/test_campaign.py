"""Flutter test campaign (seed 003's procedure): the state machine and offline runs on the plant."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.model.config import ConfigError, load_run
from store_rig.model.params import rig_params
from store_rig.monitor.campaign import Campaign, CampaignSettings, campaign_overrides, plot_campaign, run_offline
from store_rig.monitor.lco.classes import CycleReport
from store_rig.stability import flutter

RAMP = str(CONFIG / "runs/flutter_ramp_theta10.yaml")


def _rep(t, cls, amp=0.01):
    return CycleReport(t=t, classification=cls, amplitude_peak=amp, amplitude_rms=amp / 2, frequencies=np.array([1.5]),
                       growth_rate=0.0, onset_time=t, poincare=np.zeros((0, 2)), airspeed=math.nan, reason=cls)


def _drive(camp, u0, dt=0.5, t_end=2000.0, alarm_at=None):
    """Advance the machine with a tunnel that follows the commands exactly (ramp at rate)."""
    u, target, rate = u0, u0, 0.0
    t = 0.0
    cmds_all = []
    for c in camp.start(t, u):
        target, rate = c
        cmds_all.append((t, c))
    while t < t_end and not camp.done:
        t += dt
        step = rate * dt if rate > 0 else abs(target - u)
        u = target if abs(target - u) <= step else u + math.copysign(step, target - u)
        reps = [_rep(t, "growing" if alarm_at is not None and u >= alarm_at else "decaying")]
        for c in camp.update(t, u, reps):
            target, rate = c
            cmds_all.append((t, c))
    return cmds_all, u


def test_steps_until_an_alarm_then_back_off():
    s = CampaignSettings(mode="steps", u_start=16.0, u_max=34.0, step=2.0, hold=30.0, rate=0.5, start_hold=10.0,
                         backoff_to=12.0, backoff_rate=4.0, recover_hold=20.0)
    camp = Campaign(s)
    cmds, u = _drive(camp, 16.0, alarm_at=23.0)
    states = [e.state for e in camp.events]
    assert states[:4] == ["start_hold", "climb", "hold", "climb"]
    assert states[-3:] == ["backoff", "recover", "done"]
    targets = [c[1][0] for c in cmds]
    assert targets[:5] == [16.0, 18.0, 20.0, 22.0, 24.0]
    assert targets[-1] == 12.0 and cmds[-1][1][1] == 4.0        # fast back-off
    assert 23.0 <= camp.u_alarm < 24.0
    assert camp.alarm.classification == "growing"
    assert u == 12.0
    hold = [e for e in camp.events if e.state == "hold"]
    # each hold lasts `hold` s before the next climb
    nxt = [e for e in camp.events if e.state == "climb" and e.t > hold[0].t][0]
    assert nxt.t - hold[0].t == pytest.approx(30.0, abs=0.5)


def test_ramp_to_u_max_without_alarm_and_alarm_classes():
    s = CampaignSettings(mode="ramp", u_start=20.0, u_max=22.0, rate=0.5, start_hold=1.0, backoff_to=15.0,
                         recover_hold=1.0)
    camp = Campaign(s)
    _drive(camp, 20.0)
    assert camp.done and camp.alarm is None
    assert "u_max = 22 m/s reached" in [e for e in camp.events if e.state == "backoff"][0].why
    # an alarm class outside the configured set does not stop the campaign
    s2 = CampaignSettings(mode="ramp", u_start=20.0, u_max=22.0, rate=0.5, start_hold=1.0, backoff_to=15.0,
                          recover_hold=1.0, alarm_classes=("diverged",))
    camp2 = Campaign(s2)
    _drive(camp2, 20.0, alarm_at=21.0)            # reports "growing" from 21 m/s
    assert camp2.alarm is None and camp2.done
    # two consecutive alarm reports needed
    s3 = CampaignSettings(mode="ramp", u_start=20.0, u_max=30.0, rate=0.5, start_hold=100.0, backoff_to=15.0,
                          recover_hold=1.0, alarm_reports=2)
    camp3 = Campaign(s3)
    camp3.start(0.0, 20.0)
    assert camp3.update(2.0, 20.0, [_rep(2.0, "limit_cycle"), _rep(2.1, "unknown")]) == []
    assert camp3.alarm is None
    cmds = camp3.update(3.0, 20.0, [_rep(2.5, "limit_cycle"), _rep(2.9, "limit_cycle")])
    assert cmds == [(15.0, 2.0)] and camp3.state == "backoff"


def test_bad_settings_name_the_key():
    with pytest.raises(ConfigError, match="campaign.mode"):
        CampaignSettings(mode="sweep").validate()
    with pytest.raises(ConfigError, match="campaign.u_max"):
        CampaignSettings(u_start=30.0, u_max=20.0).validate()
    with pytest.raises(ConfigError, match="campaign.rate"):
        CampaignSettings(rate=0.0).validate()
    with pytest.raises(ConfigError, match="campaign.alarm_classes"):
        CampaignSettings(alarm_classes=("flutter",)).validate()
    with pytest.raises(ConfigError, match="campaign.speed"):
        CampaignSettings.from_dict({"speed": 3})
    with pytest.raises(ConfigError, match="campaign.backoff_to"):
        CampaignSettings(backoff_to=40.0).validate()
    camp = Campaign(CampaignSettings(theta0_deg=10.0))
    with pytest.raises(ConfigError, match="campaign.theta0_deg"):
        camp.check_conditions(math.radians(5.0), "coupled")
    with pytest.raises(ConfigError, match="campaign.dof_mode"):
        camp.check_conditions(math.radians(10.0), "pitch_only")


def _uf():
    rp = rig_params(load_run(RAMP))
    sw = flutter.eigen_sweep(rp, np.arange(15.0, 40.0, 0.5))
    return min(c.u for c in flutter.find_crossings(rp, sw) if c.direction == "unstable" and c.kind == "flutter")


def test_offline_ramp_campaign_backs_off_at_the_flutter_onset(tmp_path):
    uf = _uf()
    s = CampaignSettings(mode="ramp", theta0_deg=10.0, u_start=uf - 2.0, u_max=uf + 5.0, rate=0.02, start_hold=30.0,
                         backoff_to=uf - 7.0, backoff_rate=2.0, recover_hold=40.0, stops_deg=10.0)
    ov = campaign_overrides(s)
    ov["run"]["duration"] = 900.0
    ov["run"]["initial_perturbation"] = {"h": 0.002}
    cfg = load_run(RAMP, ov)
    res = run_offline(cfg, s)
    assert res.state == "done", [e.why for e in res.events]
    states = [e.state for e in res.events]
    assert states == ["start_hold", "climb", "backoff", "recover", "done"]
    # the alarm comes after the linear flutter speed and before the stops end the test
    assert uf - 0.25 <= res.u_alarm <= uf + 3.0, (uf, res.u_alarm)
    assert res.alarm.classification in ("growing", "limit_cycle", "diverged")
    back = res.events[2]
    k = np.searchsorted(res.t, back.t)
    # after the back-off command the airspeed falls at the back-off rate to backoff_to
    assert res.airspeed[-1] == pytest.approx(s.backoff_to)
    t_reach = res.events[3].t
    assert t_reach - back.t == pytest.approx((res.u_alarm - s.backoff_to) / s.backoff_rate, abs=0.5)
    # the motion never went through the stops (contact only) and dies out after the back-off
    phi = res.pitch - np.median(res.pitch[: int(20 * 20)])
    assert np.max(np.abs(phi)) < math.radians(11.0)
    late = phi[res.t > res.events[-1].t - 20.0]
    assert np.max(np.abs(late - late.mean())) < 0.25 * max(np.max(np.abs(phi[k:])), 1e-9)
    # deterministic: the same run gives the same events
    res2 = run_offline(load_run(RAMP, ov), s)
    assert [(e.t, e.state, e.airspeed) for e in res2.events] == [(e.t, e.state, e.airspeed) for e in res.events]
    plot_campaign(res, str(tmp_path / "campaign.png"))
    assert (tmp_path / "campaign.png").stat().st_size > 10_000


def test_offline_campaign_refuses_a_run_in_another_condition():
    s = CampaignSettings(theta0_deg=5.0)
    cfg = load_run(RAMP)                      # theta0 = 10 deg
    with pytest.raises(ConfigError, match="theta0"):
        run_offline(cfg, s)

"""``sensor_emulator``: the rig's transducers as a DAQ would record them (seed 000 Sec. II).

From each :class:`store_rig_msgs.msg.PlantState` block on ``store_plant/state`` it computes
the samples of its channels with :class:`store_rig.model.sensors.SensorBank`
(y = Q(gain F(x(t - delay)) + offset + n); RVDT plunge h in m, RVDT pitch phi in rad,
accelerometers h'' in m/s^2 and phi'' in rad/s^2 through their analog low-pass, the two-tube
gust probe Delta p = probe_gain q alpha_G in Pa through its pneumatic lag) and publishes one
:class:`store_rig_msgs.msg.SensorSamples` per channel on ``sensors/<channel>`` (in the node's
namespace), with the stamp of the state block.  A state block behind the stream, or a second
plant publishing, is another run's data: ERROR on /diagnostics, the block ignored (in
lockstep the run fails).

Parameter ``channels`` (read-only) selects the channels, so one instance can run per
transducer (``-r __node:=rvdt_pitch -p channels:="[rvdt_pitch]"``); every channel draws its
noise from its own seeded stream, so the split changes no number.
"""
from __future__ import annotations

from store_rig_msgs.msg import PlantState, SensorSamples

from ..model.config import ConfigError
from ..model.sensors import CHANNELS, SensorBank
from ..ros import topics
from ..ros.crosstalk import InputGuard
from ..ros.lockstep import ParticipantGate
from . import common
from .common import Diagnostics, RigNode, StreamPublisher


class SensorEmulatorNode(RigNode):
    EVENTS_EXECUTOR_OK = True

    def __init__(self, name: str = "sensor_emulator", **kwargs):
        super().__init__(name, **kwargs)
        sc = self.cfg["sensors"]
        enabled = [c for c in topics.SENSOR_CHANNELS if sc[c]["enabled"]]
        chosen = common.declare_string_array(self, "channels", enabled or ["rvdt_plunge"],
                                             f"transducers to emulate, of {list(topics.SENSOR_CHANNELS)}")
        for c in chosen:
            if c not in CHANNELS:
                raise ConfigError("channels", f"unknown channel {c!r} (known: {', '.join(CHANNELS)})")
        if len(set(chosen)) != len(chosen):
            raise ConfigError("channels", f"channel listed twice in {chosen}")
        rp = self.rig.rp
        # the same SensorBank the offline pipeline uses, restricted to the chosen channels
        self.bank = SensorBank(sc, self.dt, self.cfg["run"]["seed"], rp.probe_gain, rp.rho, channels=chosen)
        self.pubs = {c: StreamPublisher(self, SensorSamples, topics.sensor_topic(c), self.stream_qos) for c in chosen}
        self.k = 0
        self.blocks = 0
        self.gaps = 0
        self.state_sub = self.create_subscription(PlantState, topics.PLANT_STATE, self._on_state, self.reader_qos, raw=True)
        self.lockstep = ParticipantGate(self, [self.state_sub])   # ready once it hears the plant
        self.guard = InputGuard(self, self.run_id)
        self.guard.watch(self.state_sub)
        self.diag = Diagnostics(self, self._status, guard=self.guard)
        self.get_logger().info(f"channels: {', '.join(chosen)}")

    def _on_state(self, data: bytes) -> None:
        if self.finished:
            return
        msg = common.deserialize(PlantState, data)
        k0 = int(msg["first_sample"])
        if k0 != self.k:
            if k0 < self.k:
                self.guard.out_of_sequence(self.state_sub.topic_name, k0, self.k)
            if self.deterministic:
                self.fail(f"state block at sample {k0}, expected {self.k} in lockstep mode")
                return
            if k0 < self.k:
                return
            self.gaps += 1   # real time: the filters continue across the gap
        out = self.bank.process(msg)
        stamp_ns = msg["header"][0]
        for c, y in out.items():
            ch = self.bank.channels[c]
            self.pubs[c].publish(common.sensor_cdr(c, ch.unit, y, k0, self.dt, stamp_ns, ch.noise_std, ch.q))
        self.k = k0 + msg["h"].size
        self.blocks += 1
        self.lockstep.done(self.blocks)

    def poll(self) -> float | None:
        ready = self.lockstep.ready(self.blocks > 0)
        held = [p for p in self.pubs.values() if not p.flush()]
        return 0.05 if held or not ready else None

    def _status(self):
        values = {"blocks": self.blocks, "sample": self.k, "gaps": self.gaps}
        if self.gaps:
            return Diagnostics.WARN, f"{self.gaps} state blocks lost", values
        return Diagnostics.OK, "sampling" if self.blocks else "waiting for state", values


def main(args: list[str] | None = None) -> int:
    import sys

    sys.exit(common.run_node(SensorEmulatorNode, "sensor_emulator", args))


if __name__ == "__main__":
    main()

"""The runner behind ``store-rig launch``: validate a run file, start the node suite, watch it,
stop it in order.

1. :func:`plan_run` loads and checks the configuration (schema, RK4 stability of the time
   step, sensor filters) *before* anything starts: a bad file raises
   :class:`~store_rig.model.config.ConfigError` naming the key and no process is launched.
2. :func:`launch` starts one process per node (``python -m store_rig.nodes.<node> --ros-args
   -r __ns:=<namespace> -r /clock:=<namespace>/clock --params-file <run folder>/params.yaml``)
   in its own session, the recorder first and the
   time master last, or with ``composed`` all nodes in this process on one executor.  The
   ``live_view`` runs in the ``sensor_emulator``'s process (``python -m
   store_rig.nodes.container sensor_emulator live_view ...``), unless ``live_process``.
   Every run has a run id (run name, host, pid, start time) and a namespace (``--namespace``,
   default ``/<run id>``): its topics, its /clock and its lockstep live there, so any number
   of runs share one ROS domain without touching each other's data (:mod:`store_rig.ros.names`).
   Besides plant, sensor emulator and gust generator the suite holds, each switched on or
   off, the live ``online_identifier`` and ``lco_detector`` (on by default in ``store-rig
   launch`` and the launch file) and the ``campaign`` (off by default; its settings follow
   the run: theta0, DOF mode, aerodynamics, the run's airspeed as u_start).  The lockstep
   participants the master waits for are the nodes started here but the campaign (plus any
   ``extra_participants``), so a sim-time run cannot lose a block.
3. It prints what runs (node, pid, state), shows the run's progress (sim seconds done) and
   stops: at the end of the run (sim time: the master has published every block and every
   participant acknowledged it; real time: the master has published the run's duration), on
   Ctrl-C / SIGTERM, or when a node fails.  A node of the run that reports ERROR on
   /diagnostics (another run's data on its inputs, a recorder that cannot write) is named at
   the end and the run exits 1.  Stopping sends SIGINT to the suite, the recorder
   last so its bag is closed after everything it could receive, and escalates to SIGTERM /
   SIGKILL only after a timeout.

Child output goes to ``<run folder>/<node>.log`` (a hosted node's to its host's:
:meth:`RunPlan.log_path`; the run folder is printed); ROS variables
(ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE = LOCALHOST unless set) pass to the children.
"""
from __future__ import annotations

import ctypes
import importlib.util
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TextIO, cast

import yaml

from ..errors import UserError
from ..ros import names
from ..ros.host import STACK_SIGNAL, discovery_on_this_host

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Sequence
    from types import FrameType

    import rclpy
    from rclpy.executors import Executor
    from tqdm import tqdm

MASTER = "gust_generator"
#: the node modules of the suite, in start order (recorder first, time master last)
SUITE = ("store_plant", "sensor_emulator")
#: the live nodes a run may add, in start order: identification, LCO detection (participants)
#: and the flutter campaign, which drives the airspeed and may end before the run
IDENTIFIER, DETECTOR, CAMPAIGN = "online_identifier", "lco_detector", "campaign"
#: the Foxglove WebSocket view of the run: a participant that holds the start until it listens
#: and acknowledges every block at once (a viewer never slows the run)
LIVE_VIEW = "live_view"
#: the node whose process runs the live view (``live_process``: none): it publishes the sensor
#: streams and receives the gust and plant-state streams, all the view forwards
LIVE_VIEW_HOST = "sensor_emulator"
#: the executable of a process that runs several nodes
CONTAINER_MODULE = "store_rig.nodes.container"
RECORDER = "recorder"
STOP_TIMEOUT_S = 10.0
RECORDER_STOP_TIMEOUT_S = 60.0
STARTUP_TIMEOUT_S = 180.0
REALTIME_GRACE_S = 0.5   # let the last real-time blocks travel before stopping
EFFECTIVE_RUN_FILE = "run.yaml"


@dataclass
class NodeSpec:
    """One node of a run: executable module and its ROS parameters."""

    name: str
    module: str
    params: dict
    role: str            # "master", "participant", "recorder" or "companion" (may exit 0 before the run ends)
    host: str = ""       # another node of the run whose process also runs this one ("": a process of its own)


@dataclass
class RunPlan:
    run_file: str
    cfg: dict
    overrides: dict
    record: bool
    bag: str | None
    composed: bool
    nodes: list[NodeSpec]
    participants: list[str]       # fully qualified node names
    run_dir: Path
    n_blocks: int
    namespace: str = "/"
    run_id: str = ""

    def fq(self, node: str) -> str:
        """Fully qualified name of ``node`` of this run."""
        return names.join(self.namespace, node)

    def processes(self) -> list[tuple[NodeSpec, list[NodeSpec]]]:
        """The run's processes in start order: (its node, the nodes it hosts beside it)."""
        return [(n, [h for h in self.nodes if h.host == n.name]) for n in self.nodes if not n.host]

    def log_path(self, node: str) -> Path:
        """The log file of ``node``'s process (``<run folder>/<node or its host>.log``)."""
        spec = next(n for n in self.nodes if n.name == node)
        return self.run_dir / f"{spec.host or spec.name}.log"

    @property
    def ros_args(self) -> list[str]:
        """Arguments after ``--ros-args`` that put a process's nodes into the run's namespace
        with the run's own /clock."""
        if self.namespace == "/":
            return []
        return ["-r", f"__ns:={self.namespace}", "-r", f"{names.CLOCK}:={self.fq('clock')}"]

    @property
    def deterministic(self) -> bool:
        return self.cfg["run"]["mode"] == "sim_time"

    @property
    def duration(self) -> float:
        return self.cfg["run"]["duration"]


@dataclass
class RunResult:
    exit_code: int
    completed: bool
    interrupted: bool
    wall_s: float
    run_wall_s: float | None       # first block to end of run
    blocks_done: int
    bag: str | None
    run_dir: Path
    exit_codes: dict = field(default_factory=dict)


def recorder_available() -> bool:
    return importlib.util.find_spec(f"store_rig.nodes.{RECORDER}") is not None


def _default_run_dir(name: str, stamp: str) -> Path:
    base = os.environ.get("ROS_LOG_DIR")
    root = Path(base).parent if base else Path.home() / ".ros"
    return root / "runs" / f"{name}_{stamp}"


def plan_run(run_file: str, *, duration: float | None = None, mode: str | None = None,
             record: bool | None = None, bag: str | None = None, composed: bool = False,
             extra_participants: Iterable[str] = (), timing_log: str | None = None, run_dir: str | None = None,
             realtime_priority: int = 0, identifier: bool = False, detector: bool = False,
             campaign: bool = False, namespace: str | None = None, live: bool = False,
             live_host: str | None = None, live_port: int | None = None, live_process: bool = False) -> RunPlan:
    """Validate ``run_file`` (a path or an installed run's name, with the command-line
    overrides) and lay out the run: the suite plus the live nodes switched on (here off by
    default, so a caller such as the demo or a benchmark names them; ``store-rig launch``
    and the launch file switch the identifier and the detector on).

    ``namespace``: the run's ROS namespace (None: ``/<run id>``, unique on the domain);
    ``extra_participants``: node names in it, or fully qualified; ``live``: the ``live_view``
    node, a Foxglove WebSocket server on ``live_host``:``live_port`` (None: 127.0.0.1:8765),
    run in the ``sensor_emulator``'s process (:mod:`store_rig.nodes.container`: every stream it
    forwards is published or received there, so serving the run costs no delivery to one
    more process), or with ``live_process`` in a process of its own.

    Raises :class:`ConfigError` (a key of the file is wrong) or :class:`UserError` (a
    command-line choice cannot be honoured); nothing has been started then.
    """
    from ..model.run_files import resolve_run_file
    from ..nodes.common import load_rig, n_blocks

    run_file = resolve_run_file(run_file, "run file")
    overrides: dict = {}
    if duration is not None:
        if not duration > 0:
            raise UserError(f"--duration must be > 0 s, got {duration}")
        overrides.setdefault("run", {})["duration"] = float(duration)
    if mode is not None:
        overrides.setdefault("run", {})["mode"] = mode
    cfg, rig = load_rig(run_file, overrides)
    run = cfg["run"]
    record = run["record"] if record is None else record
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    bag_dir = None
    if record:
        if not recorder_available():
            raise UserError("recording needs the recorder node (store_rig.nodes.recorder), which is not "
                            "installed; run with --no-record")
        bag_dir = bag or run["bag"] or os.path.join("bags", f"{run['name']}_{stamp}")
        bag_dir = os.path.abspath(bag_dir)
        if os.path.exists(bag_dir):
            raise UserError(f"bag {bag_dir} exists already; choose another --bag (nothing is overwritten)")
    sim = run["mode"] == "sim_time"
    run_id = names.new_run_id(run["name"])
    ns = names.namespace(namespace) if namespace is not None else "/" + run_id
    common = {"run_config": os.path.abspath(run_file), "overrides": yaml.safe_dump(overrides) if overrides else "",
              "use_sim_time": sim, "run_id": run_id}
    rd = Path(run_dir) if run_dir else _default_run_dir(run["name"], stamp)
    nodes: list[NodeSpec] = []
    if record:
        rec = dict(common, bag=bag_dir)
        results = result_topics(cfg, identifier, detector)
        if results:                       # (an empty list has no type in a parameters file)
            rec["start_topics"] = results
        nodes.append(NodeSpec(RECORDER, f"store_rig.nodes.{RECORDER}", rec, "recorder"))
    for name in SUITE + tuple(n for n, on in ((IDENTIFIER, identifier), (DETECTOR, detector)) if on):
        nodes.append(NodeSpec(name, f"store_rig.nodes.{name}", dict(common), "participant"))
    if campaign:
        nodes.append(NodeSpec(CAMPAIGN, f"store_rig.nodes.{CAMPAIGN}",
                              dict(common, settings=yaml.safe_dump(campaign_settings(cfg))), "companion"))
    if live:
        view = dict(common, **({"host": live_host} if live_host else {}),
                    **({"port": int(live_port)} if live_port is not None else {}))
        nodes.append(NodeSpec(LIVE_VIEW, f"store_rig.nodes.{LIVE_VIEW}", view, "participant",
                              host="" if live_process or composed else LIVE_VIEW_HOST))
    participants = [p if p.startswith("/") else names.join(ns, p)
                    for p in [n.name for n in nodes if n.role != "companion"] + list(extra_participants)]
    master = dict(common, lockstep_participants=participants, exit_on_complete=True)
    if timing_log:
        master["timing_log"] = os.path.abspath(timing_log)
    if realtime_priority:
        if not 0 < realtime_priority < 100:
            raise UserError(f"--realtime-priority must be within 1..99, got {realtime_priority}")
        master["realtime_priority"] = int(realtime_priority)
    nodes.append(NodeSpec(MASTER, f"store_rig.nodes.{MASTER}", master, "master"))
    return RunPlan(os.path.abspath(run_file), cfg, overrides, bool(record), bag_dir, composed, nodes,
                   participants, rd, n_blocks(cfg, rig.n_samples), ns, run_id)


def result_topics(cfg: dict, identifier: bool, detector: bool) -> list[str]:
    """The topics (relative) the live nodes switched on publish their results on: the recorder
    subscribes to them before it lets the run start, as these volatile topics lose whatever is
    published before a reader matched (the identifier publishes only for a one-DOF run)."""
    from ..ident.force_coefficients import COEFFICIENT_FOR_DOF

    coefficient = COEFFICIENT_FOR_DOF.get(cfg["run"]["dof_mode"])
    out = [{"L": names.IDENT_LIFT, "M": names.IDENT_MOMENT}[coefficient]] if identifier and coefficient else []
    return out + ([names.LCO_STATUS] if detector else [])


def campaign_settings(cfg: dict) -> dict:
    """The campaign's settings for a run: its condition (theta0, DOF mode, aerodynamics) and
    its airspeed as the start; the procedure's other settings keep their defaults
    (:class:`store_rig.monitor.campaign.CampaignSettings`, checked here so a bad one stops the launch)."""
    from ..monitor.campaign import CampaignSettings

    run = cfg["run"]
    d = {"theta0_deg": float(run["theta0_deg"]), "dof_mode": run["dof_mode"], "aero_model": run["aero_model"],
         "u_start": float(run["airspeed"])}
    CampaignSettings.from_dict(d)
    return d


def write_params(plan: RunPlan) -> Path:
    """The ROS parameters file of the run (one section per node), as ``ros2 run`` takes it."""
    plan.run_dir.mkdir(parents=True, exist_ok=True)
    doc = {plan.fq(n.name): {"ros__parameters": n.params} for n in plan.nodes}
    path = plan.run_dir / "params.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    eff = {k: v for k, v in plan.cfg.items() if k != "source"}
    (plan.run_dir / EFFECTIVE_RUN_FILE).write_text(
        f"# effective run configuration of {plan.run_file}\n# (rig file inlined, command-line overrides applied)\n"
        + yaml.safe_dump(eff, sort_keys=False), encoding="utf-8")
    return path


# -- child processes -----------------------------------------------------------------------
_prctl: Callable[..., int] | None
try:    # resolved before any fork: the child only makes the call
    _prctl = ctypes.CDLL("libc.so.6", use_errno=True).prctl
except OSError:
    _prctl = None


def _child_setup() -> None:
    """In the child before exec: SIGINT when the runner dies (PR_SET_PDEATHSIG), so no node
    outlives a killed runner.  The child also runs in a session of its own (a terminal
    Ctrl-C reaches only the runner, which stops the suite in order)."""
    if _prctl is not None:
        _prctl(1, signal.SIGINT)


def child_env() -> dict:
    env = dict(os.environ)
    discovery_on_this_host(env)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Child:
    """The process of node ``spec``, and of the nodes ``hosted`` beside it (then the
    :mod:`store_rig.nodes.container` of them all)."""

    def __init__(self, spec: NodeSpec, params_file: Path, run_dir: Path, ros_args: Sequence[str] = (),
                 hosted: Sequence[NodeSpec] = ()) -> None:
        self.spec = spec
        self.names = [spec.name] + [h.name for h in hosted]
        self.log_path = run_dir / f"{spec.name}.log"
        self._log = open(self.log_path, "wb")
        program = ["-m", CONTAINER_MODULE, *self.names] if hosted else ["-m", spec.module]
        cmd = [sys.executable, *program, "--ros-args", *ros_args, "--params-file", str(params_file)]
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=child_env(), start_new_session=True, preexec_fn=_child_setup)
        self.state = "starting"
        self.signalled = False

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self) -> int | None:
        rc = self.proc.poll()
        if rc is not None and not self.state.startswith(("exited", "failed", "stopped")):
            if rc in (0, -2, 130) and self.signalled:
                self.state = "stopped"
            else:
                self.state = "exited 0" if rc == 0 else f"failed ({rc})"
            self._log.close()
        return rc

    def signal(self, sig: int) -> None:
        self.signalled = True
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass

    def tail(self, lines: int = 15) -> str:
        try:
            text = self.log_path.read_text(encoding="utf-8", errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join("    " + s for s in text[-lines:])


def stop_children(children: list[Child], out: TextIO = sys.stderr) -> None:
    """SIGINT to all but the recorder, then to the recorder; escalate after timeouts."""
    first = [c for c in children if c.spec.role != "recorder"]
    last = [c for c in children if c.spec.role == "recorder"]
    for group, timeout in ((first, STOP_TIMEOUT_S), (last, RECORDER_STOP_TIMEOUT_S)):
        for c in group:
            c.signal(signal.SIGINT)
        _wait(group, timeout, out)


def _wait(group: list[Child], timeout: float, out: TextIO) -> None:
    end = time.monotonic() + timeout
    for sig, grace in ((None, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if sig is not None:
            alive = [c for c in group if c.proc.poll() is None]
            if sig == signal.SIGKILL and alive:
                # the node ignored SIGINT and SIGTERM: have it write where it is to its log first
                for c in alive:
                    c.signal(STACK_SIGNAL)
                time.sleep(0.5)
            for c in alive:
                extra = f" (its threads' stacks are in {c.log_path})" if sig == signal.SIGKILL else ""
                print(f"store-rig launch: {c.spec.name} (pid {c.pid}) did not stop; sending {sig.name}{extra}", file=out)
                c.signal(sig)
            end = time.monotonic() + grace
        while time.monotonic() < end and any(c.proc.poll() is None for c in group):
            time.sleep(0.05)
        if all(c.proc.poll() is not None for c in group):
            break
    for c in group:
        c.poll()


def _rows(children: list[Child]) -> Iterable[tuple[str, int, str]]:
    """(node, pid, state) of every node of ``children``; a hosted node's state names its host."""
    for c in children:
        yield c.spec.name, c.pid, c.state
        for n in c.names[1:]:
            yield n, c.pid, f"{c.state} (in {c.spec.name}'s process)"


def format_table(rows: Iterable[tuple[object, object, object]]) -> str:
    """``rows`` of (node, pid, state) as an aligned table."""
    rows = [("node", "pid", "state")] + [(str(a), str(b), str(c)) for a, b, c in rows]
    w = [max(len(r[i]) for r in rows) for i in range(3)]
    return "\n".join("  " + "  ".join(r[i].ljust(w[i]) for i in range(3)).rstrip() for r in rows)


# -- progress --------------------------------------------------------------------------------
def _make_monitor(plan: RunPlan, context: rclpy.Context | None = None) -> Any:
    """A small node that follows the run: lockstep acks (sim time) or gust blocks (real time)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.node import Node
    from rclpy.serialization import deserialize_message
    from store_rig_msgs.msg import GustState, LockstepAck

    from ..ros import topics

    started = {plan.fq(n.name) for n in plan.nodes}      # the nodes this runner started

    class RunMonitor(Node):
        def __init__(self):
            super().__init__("store_rig_runner", context=context, start_parameter_services=False,
                             namespace=plan.namespace)
            self.acks: dict[str, int] = {}
            self.gust_blocks = 0
            self.master_status: dict[str, str] = {}
            self.errors: dict[str, str] = {}     # node started here -> its latest ERROR status
            self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._diag, topics.RELIABLE)
            self.reader = None
            if plan.deterministic:
                # every participant acknowledges every block: taken in batches when the
                # progress is asked for, not one executor callback each (800 a second and
                # more at 20x real time; they took about a third of a core from the run)
                from ..nodes.common import ACK_QOS
                from ..ros.batch_reader import BatchReader

                self.reader = BatchReader(self)
                self.ack_sub = self.reader.subscribe(LockstepAck, topics.LOCKSTEP_ACK, ACK_QOS)
            else:
                from ..nodes.common import reader_qos

                self.create_subscription(GustState, topics.GUST, self._gust, reader_qos(False))

        def _diag(self, m: DiagnosticArray) -> None:
            for st in m.status:
                if st.name == plan.fq(MASTER):
                    self.master_status = {kv.key: kv.value for kv in st.values}
                if st.level == DiagnosticStatus.ERROR and st.name.split(":")[0] in started:
                    self.errors[st.name] = st.message

        def master_run_wall(self) -> float | None:
            """Wall time from the first block to the end of the run, as the master measured it."""
            v = self.master_status.get("run_wall_s")
            return float(v) if v else None

        def _ack(self, m: LockstepAck) -> None:
            self.acks[m.node] = max(self.acks.get(m.node, 0), int(m.blocks_done))

        def _gust(self, m: GustState) -> None:
            self.gust_blocks = max(self.gust_blocks, int(m.first_sample) // plan.cfg["run"]["block_size"] + 1)

        def blocks_done(self) -> int:
            if not plan.deterministic:
                return self.gust_blocks
            assert self.reader is not None      # made in sim time
            for data in self.reader.take(self.ack_sub):
                self._ack(deserialize_message(data, LockstepAck))
            vals = [self.acks.get(p) for p in plan.participants]
            return min(cast("list[int]", vals)) if vals and all(v is not None for v in vals) else 0

        def seen(self) -> set[str]:
            return {("/" + ns.strip("/") + "/" + n).replace("//", "/") for n, ns in self.get_node_names_and_namespaces()}

        def destroy_node(self) -> None:
            if self.reader is not None:
                self.reader.destroy()
            super().destroy_node()

    return RunMonitor()


class _Progress:
    def __init__(self, plan: RunPlan, enabled: bool):
        self.plan = plan
        self.bar: tqdm | None = None
        self.enabled = enabled
        self.done = 0

    def update(self, blocks: int) -> None:
        if not self.enabled or blocks <= self.done:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=round(self.plan.duration, 3), unit="s", desc=f"{self.plan.cfg['run']['name']} (sim s)",
                            dynamic_ncols=True, leave=True, file=sys.stderr,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
        bs = self.plan.cfg["run"]["block_size"]
        dt = 1.0 / self.plan.cfg["run"]["sample_rate"]
        # update() repaints at most every mininterval (30 s when stderr is not a terminal)
        self.bar.update(round(min(blocks * bs * dt, self.plan.duration), 6) - self.bar.n)
        self.done = blocks

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _Interrupt(Exception):
    pass


def _on_sigterm(signum: int, frame: FrameType | None) -> NoReturn:
    raise _Interrupt()


def _stop_signals() -> tuple:
    """SIGTERM raises :class:`_Interrupt` and SIGINT KeyboardInterrupt, also when this
    process started with SIGINT ignored (Python then leaves it ignored: a run started as a
    background job of a script, ``store-rig launch run.yaml &``, could not be stopped by
    ``kill -INT``).
    Returns the previous handlers for :func:`_restore_signals`."""
    return signal.signal(signal.SIGTERM, _on_sigterm), signal.signal(signal.SIGINT, signal.default_int_handler)


def _restore_signals(old: tuple) -> None:
    signal.signal(signal.SIGTERM, old[0])
    signal.signal(signal.SIGINT, old[1])


# -- launch ----------------------------------------------------------------------------------
def launch(plan: RunPlan, *, progress: bool = True, out: TextIO = sys.stdout) -> RunResult:
    """Run ``plan`` to its end (or Ctrl-C); returns a :class:`RunResult`.  First removes the
    Fast DDS shared-memory files that killed processes left in /dev/shm (:mod:`store_rig.ros.shm`)."""
    from ..ros.shm import clean_stale

    n, size = clean_stale()
    if n:
        print(f"store-rig launch: removed {n} shared-memory files ({size / 1e6:.1f} MB) of killed DDS "
              "processes from /dev/shm", file=out)
    if plan.composed:
        return _launch_composed(plan, progress=progress, out=out)
    return _launch_processes(plan, progress=progress, out=out)


def _header(plan: RunPlan) -> str:
    run = plan.cfg["run"]
    return (f"store-rig launch: {run['name']} ({run['mode']}, {plan.duration:g} s, {plan.n_blocks} blocks of "
            f"{run['block_size']} samples at {run['sample_rate']:g} Hz, ROS_DOMAIN_ID="
            f"{os.environ.get('ROS_DOMAIN_ID', '0')}, namespace {plan.namespace}, run id {plan.run_id})")


def _report_errors(errors: dict, out: TextIO) -> bool:
    """Print the ERROR statuses the run's nodes reported; True if there were any."""
    for name, message in sorted(errors.items()):
        print(f"store-rig launch: {name} reported ERROR: {message}", file=out)
    return bool(errors)


@dataclass
class _Watch:
    """What watching the run's processes found: whether the master completed, the first
    failure (a Child that stopped, or a message), and when the blocks began and ended."""

    completed: bool = False
    failure: Child | str | None = None
    t_run0: float | None = None
    t_end: float | None = None


def _watch(plan: RunPlan, children: list[Child], monitor: Any, ex: Executor, prog: _Progress, out: TextIO,
           t_start: float, w: _Watch) -> None:
    """Spin the monitor until the master exits 0, a process fails, or the run does not start
    within STARTUP_TIMEOUT_S; the table of processes is printed once all are running."""
    shown = False
    master = next(c for c in children if c.spec.role == "master")
    while True:
        ex.spin_once(timeout_sec=0.1)
        if any(c.state == "starting" for c in children):     # a graph query, only until all are up
            seen = monitor.seen()
            for c in children:
                if c.poll() is None and c.state == "starting" and {plan.fq(n) for n in c.names} <= seen:
                    c.state = "running"
        if not shown and all(c.state != "starting" for c in children):
            print(format_table(_rows(children)), file=out)
            print(f"  logs and parameters: {plan.run_dir}", file=out)
            if plan.bag:
                print(f"  recording to: {plan.bag}", file=out)
            out.flush()
            shown = True
        blocks = monitor.blocks_done()
        if blocks and w.t_run0 is None:
            w.t_run0 = time.monotonic()
        if blocks >= plan.n_blocks and w.t_end is None:
            w.t_end = time.monotonic()
        prog.update(blocks)
        bad = [c for c in children if c.proc.poll() not in (None, 0)
               or (c is not master and c.spec.role != "companion" and c.proc.poll() == 0)]
        if bad:
            w.failure = bad[0]
            return
        if master.proc.poll() == 0:
            w.t_end = w.t_end or time.monotonic()
            deadline = time.monotonic() + (REALTIME_GRACE_S if not plan.deterministic else 0.2)
            while time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
            prog.update(plan.n_blocks if plan.deterministic else monitor.blocks_done())
            w.completed = True
            return
        if w.t_run0 is None and time.monotonic() - t_start > STARTUP_TIMEOUT_S:
            missing = [c.spec.name for c in children if c.state == "starting"]
            w.failure = f"the run did not start within {STARTUP_TIMEOUT_S:g} s" + (
                f" (not seen: {', '.join(missing)})" if missing else "") + \
                f"; the {MASTER} log ({master.log_path}) ends:\n" + master.tail()
            return


def _print_failure(failure: Child | str) -> None:
    if isinstance(failure, Child):
        print(f"store-rig launch: {failure.spec.name} {failure.state}; its log ({failure.log_path}) ends:",
              file=sys.stderr)
        print(failure.tail(), file=sys.stderr)
    else:
        print(f"store-rig launch: {failure}", file=sys.stderr)


def _complete_line(plan: RunPlan, wall: float, run_wall: float | None, tag: str = "") -> str:
    """The closing line of a completed run: samples, wall time, speed against real time."""
    msg = f"store-rig launch: run complete{tag}, {plan.duration:g} s of samples, {wall:.1f} s wall"
    if run_wall:
        msg += f" ({run_wall:.2f} s from the first block, {plan.duration / run_wall:.1f}x real time)"
    return msg


def _launch_processes(plan: RunPlan, progress: bool, out: TextIO) -> RunResult:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    params = write_params(plan)
    print(_header(plan), file=out)
    t_start = time.monotonic()
    children: list[Child] = []
    old_signals = _stop_signals()
    interrupted = False
    w = _Watch()
    prog = _Progress(plan, progress)
    monitor = ex = None
    context = None
    try:
        for spec, hosted in plan.processes():
            children.append(Child(spec, params, plan.run_dir, plan.ros_args, hosted))
        context = rclpy.Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        monitor = _make_monitor(plan, context)
        ex = SingleThreadedExecutor(context=context)
        ex.add_node(monitor)
        _watch(plan, children, monitor, ex, prog, out, t_start, w)
    except (KeyboardInterrupt, _Interrupt):
        interrupted = True
    finally:
        prog.close()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            stop_children(children)
        finally:
            _restore_signals(old_signals)
            if monitor is not None:
                blocks = monitor.blocks_done()
                master_wall = monitor.master_run_wall()
                errors = dict(monitor.errors)
                monitor.destroy_node()
            else:
                blocks, master_wall, errors = 0, None, {}
            if ex is not None:        # before the context: a collected executor would use it
                ex.shutdown()
            if context is not None:
                rclpy.try_shutdown(context=context)
    codes = {n: c.proc.returncode for c in children for n in c.names}
    if w.failure is not None:
        _print_failure(w.failure)
    print(format_table(_rows(children)), file=out)
    bad_stop = [n for n, rc in codes.items() if rc not in (0, -2, 130)]
    reported = _report_errors(errors, sys.stderr)
    if interrupted:
        code = 130
        print("store-rig launch: interrupted; suite stopped", file=out)
    elif w.failure is not None or bad_stop or not w.completed or reported:
        code = 1
    else:
        code = 0
    wall = time.monotonic() - t_start
    # the master's own measurement; the monitor's view (acks seen) only as a fallback
    t_run0, t_end = w.t_run0, w.t_end
    run_wall = master_wall or ((t_end - t_run0) if (t_end and t_run0 and t_end - t_run0 > 0.05) else None)
    if w.completed and code == 0:
        print(_complete_line(plan, wall, run_wall), file=out)
    return RunResult(code, w.completed, interrupted, wall, run_wall, blocks, plan.bag, plan.run_dir, codes)


def _spin_composed(ex: Executor, ends_run: list, monitor: Any, prog: _Progress) -> float | None:
    """Spin until the nodes of ``ends_run`` are done (common.poll_and_spin); when the first
    block was acknowledged (monotonic s), or None."""
    import rclpy

    from ..nodes.common import poll_and_spin

    t_run0 = None
    while rclpy.ok():
        if poll_and_spin(ex, ends_run):
            break
        blocks = monitor.blocks_done()
        if blocks and t_run0 is None:
            t_run0 = time.monotonic()
        prog.update(blocks)
    return t_run0


def _launch_composed(plan: RunPlan, progress: bool, out: TextIO) -> RunResult:
    """All nodes in this process on one executor (common.make_executor), the loop of common.spin."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from ..model.config import ConfigError
    from ..nodes.container import node_classes

    classes = node_classes()
    missing = [n.name for n in plan.nodes if n.name not in classes]
    if missing:
        raise UserError(f"--composed cannot host {', '.join(missing)} (no node class found)")
    write_params(plan)
    print(_header(plan) + " [composed]", file=out)
    t_start = time.monotonic()
    old_signals = _stop_signals()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    interrupted = completed = False
    prog = _Progress(plan, progress)
    t_run0 = t_end = None
    monitor = ex = None
    try:
        cli = ["--ros-args", *plan.ros_args] if plan.ros_args else None
        for spec in plan.nodes:
            ov = [Parameter(k, value=v) for k, v in spec.params.items()]
            nodes.append(classes[spec.name](parameter_overrides=ov, cli_args=cli))
        monitor = _make_monitor(plan)
        from ..nodes.common import events_executor_ok, make_executor

        ex = make_executor(events_executor_ok(nodes))
        for n in nodes + [monitor]:
            ex.add_node(n)
        print(format_table((s.name, os.getpid(), "running") for s in plan.nodes), file=out)
        master = nodes[-1]
        # a companion (the campaign) may finish before the run: it does not end the loop
        t_run0 = _spin_composed(ex, [n for spec, n in zip(plan.nodes, nodes) if spec.role != "companion"],
                                monitor, prog)
        completed = master.finished and master.exit_code == 0
        failed = [n for n in nodes if getattr(n, "exit_code", 0)]
        t_end = time.monotonic()
        if completed and not plan.deterministic:
            end = time.monotonic() + REALTIME_GRACE_S
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
        prog.update(plan.n_blocks)
    except (KeyboardInterrupt, _Interrupt):
        interrupted = True
        failed = []
    except ConfigError:
        raise
    finally:
        prog.close()
        blocks = monitor.blocks_done() if monitor is not None else 0
        errors = dict(monitor.errors) if monitor is not None else {}
        if nodes and getattr(nodes[-1], "t_last", None) is not None:
            t_run0, t_end = nodes[-1].t_first, nodes[-1].t_last
        # recorder last: destroy the others first
        for n in sorted(nodes, key=lambda n: n.get_name() == RECORDER):
            close = getattr(n, "close", None)
            if close:
                close()
            n.destroy_node()
        if monitor is not None:
            monitor.destroy_node()
        if ex is not None:
            ex.shutdown()
        rclpy.try_shutdown()
        _restore_signals(old_signals)
    reported = _report_errors(errors, sys.stderr)
    code = 130 if interrupted else (0 if completed and not failed and not reported else 1)
    wall = time.monotonic() - t_start
    run_wall = (t_end - t_run0) if (t_end and t_run0) else None
    if code == 0:
        print(_complete_line(plan, wall, run_wall, " [composed]"), file=out)
    return RunResult(code, completed, interrupted, wall, run_wall, blocks, plan.bag, plan.run_dir,
                     {spec.name: getattr(n, "exit_code", 0) for spec, n in zip(plan.nodes, nodes)})

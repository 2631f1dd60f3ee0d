"""Every command the README and docs/*.md show works as written.

The fenced ``bash`` blocks of README.md and docs/*.md are run, each block as one bash script
(``set -e``: a failing command fails the block), in a copy of the checkout's tracked files
with the built environment (.venv, ros_ws/install) linked in, so the documentation cannot
drift from the tool.  Commands that run long get a shorter duration appended
(:data:`SHORTER`: argparse takes the last value); the few that cannot run here are listed in
:data:`NOT_RUN` with the reason, and every other line must run.  Synopses with placeholders
are kept in ``text`` blocks, which are not run.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest

from conftest import REPO, domain_env

DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]

#: command prefix -> why it is not run here
NOT_RUN = {
    "make demo": "the main job, about 3 minutes; store-rig demo's steps run in their own tests",
    "make test": "the whole suite, of which this test is a part",
    "make lint": "make test runs it before the suite; in this copy of the checkout its bootstrap would rebuild into the linked environment",
    "source /opt/ros/": "needs a ROS 2 Jazzy install in /opt/ros",
    "cd ros_ws && colcon build": "needs a ROS 2 Jazzy install (colcon of the distribution)",
    "ros2 ": "needs a ROS 2 install with the ros2 command line",
    "rosdep ": "needs a ROS 2 install with rosdep",
    "pip install -r requirements-pip-only.txt": "the ROS-install route's Python packages; make build put them in .venv",
    "store-rig report-stability": "about 6 min on 2 cores (2 min with --quick); its figures are committed",
}
#: command prefix -> arguments appended so that it runs in seconds
SHORTER = {
    "store-rig launch": ["--duration", "2", "--no-progress"],
    "store-rig sweep": ["--duration", "2", "--window", "1", "--no-progress"],
    "store-rig diagnose": ["--quiet"],
}
_FENCE = re.compile(r"^```bash\n(.*?)^```", re.S | re.M)


def blocks() -> list:
    """(id, lines) of every ```bash block of the documents."""
    out = []
    for doc in DOCS:
        for i, m in enumerate(_FENCE.finditer(doc.read_text(encoding="utf-8"))):
            text = m.group(1).replace("\\\n", " ")          # continuation lines joined
            lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
            out.append((f"{doc.relative_to(REPO)}:{i + 1}", lines))
    return out


def split_comment(line: str) -> tuple[str, str]:
    """``(command, comment)``: a ``#`` after a blank, outside quotes, starts the comment."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            return line[:i].rstrip(), line[i:]
    return line.rstrip(), ""


#: what every script starts with: stop at the first failure; the environment the README's
#: "Using the environment" sets up (sourcing it twice is harmless)
PROLOGUE = ["set -e", "source scripts/env.sh"]


def script(lines: list) -> tuple[list, list]:
    """The commands of a block to run (long ones shortened) and the lines not run, with why."""
    body, skipped = [], []
    for line in lines:
        cmd, _ = split_comment(line)
        reason = next((r for p, r in NOT_RUN.items() if cmd.startswith(p)), None)
        if reason:
            skipped.append(f"{cmd}: {reason}")
            continue
        extra = next((a for p, a in SHORTER.items() if cmd.startswith(p)), [])
        body.append(" ".join([cmd, *extra]))
    return body, skipped


@pytest.fixture(scope="module")
def checkout(tmp_path_factory):
    """A copy of the tracked files (as in the work tree), with the built environment linked:
    .venv, ros_ws/install and ros_ws/build (the symlink install's develop hook points there)."""
    root = tmp_path_factory.mktemp("checkout") / "store_rig"
    files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    for rel in filter(None, files.decode().split("\0")):
        src, dst = REPO / rel, root / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            os.symlink(os.readlink(src), dst)
        elif src.is_file():
            shutil.copy2(src, dst)
    os.symlink(REPO / ".venv", root / ".venv")
    for built in ("install", "build"):
        os.symlink(REPO / "ros_ws" / built, root / "ros_ws" / built)
    with domain_env(root.parent) as env:
        yield root, env


BLOCKS = blocks()


def test_every_document_block_is_seen():
    """The extraction finds the blocks (a renamed fence would silently run nothing)."""
    names = {b[0].split(":")[0] for b in BLOCKS}
    assert {"README.md", "docs/flutter.md", "docs/mismatch.md"} <= names, names
    assert sum(len(script(lines)[0]) for _, lines in BLOCKS) >= 8


@pytest.mark.parametrize("block", [b[0] for b in BLOCKS])
def test_documented_commands_run(block, checkout):
    root, env = checkout
    lines = dict(BLOCKS)[block]
    commands, skipped = script(lines)
    if not commands:
        pytest.skip("; ".join(skipped))
    text = "\n".join(PROLOGUE + commands) + "\n"
    p = subprocess.run(["bash", "-c", text], cwd=root, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"{block} failed (exit {p.returncode}):\n{text}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    assert "Traceback" not in p.stderr, p.stderr

"""Damaged and truncated bags: one clear line from every reader, exact accounting on recovery.

- One flipped byte in one chunk: ``store-rig info`` names the chunk (byte offset, log-time
  span, messages per topic from its message index, the CRC/decompression failure) and
  prints the recover command; ``analyze``, ``diagnose`` and ``play --fast`` stop with one
  line naming the file and the chunk, exit 2, no traceback.
- ``info --recover`` keeps every intact chunk, also those after the damaged one (checked
  against the original file read by the ``mcap`` library), reports exactly the lost
  messages per topic and their log-time span, and the copy is reported PARTIAL, never OK.
- A truncated bag (killed recorder): info says that mcap's ``make_reader`` and rosbags
  cannot open it until recovered (both checked) and prints the command that does it; the
  command, run as printed, gives a bag both open.
"""
from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import pytest

from conftest_bag import bag_env, store_rig  # noqa: F401  (fixture)
from rosbag2_layouts import default_topics, write_bag
from store_rig.bag import BagError, BagReader

REPO = Path(__file__).resolve().parents[1]


def _chunks(mcap: Path) -> list:
    """(chunk index, [(topic, log_time, data)]) of every chunk, read by the mcap library."""
    import io
    import struct

    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    with open(mcap, "rb") as f:
        summary = make_reader(f).get_summary()
        out = []
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(ci.chunk_start_offset)
            _, length = struct.unpack("<BQ", f.read(9))
            chunk = Chunk.read(ReadDataStream(io.BytesIO(f.read(length))))
            msgs = [(summary.channels[r.channel_id].topic, r.log_time, bytes(r.data))
                    for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message)]
            out.append((ci, msgs))
    return out


def _flip(mcap: Path, chunk_index) -> None:
    """Flip one byte in the middle of a chunk's compressed data."""
    data = bytearray(mcap.read_bytes())
    pos = chunk_index.chunk_start_offset + chunk_index.chunk_length // 2
    data[pos] ^= 0x40
    mcap.write_bytes(bytes(data))


def _run_printed(command: str, env=None):
    """Run a ``store-rig ...`` command line exactly as printed."""
    argv = shlex.split(command)
    assert argv[0] == "store-rig"
    return store_rig(*argv[1:], env=env)


def _one_line_error(out, *needles):
    assert out.returncode == 2, (out.returncode, out.stdout[-2000:], out.stderr[-2000:])
    assert "Traceback" not in out.stderr, out.stderr
    errors = [line for line in out.stderr.splitlines() if "error" in line.lower()]
    assert len(errors) == 1, out.stderr
    for n in needles:
        assert n in errors[0], errors[0]
    return errors[0]


@pytest.fixture
def damaged(tmp_path):
    """A 12-chunk bag (two topics) with chunk 4 damaged: (bag, all messages, lost ones, index)."""
    bag = tmp_path / "dmg"
    want = write_bag(bag, default_topics(n=160), version=9, chunk_size=1024)
    mcap = bag / "dmg_0.mcap"
    chunks = _chunks(mcap)
    assert len(chunks) >= 8
    ci, lost = chunks[4]
    _flip(mcap, ci)
    return bag, want, lost, ci


def test_info_names_the_damaged_chunk(damaged):
    bag, want, lost, ci = damaged
    out = store_rig("info", bag, env=None)
    assert out.returncode == 0 and "Traceback" not in out.stderr, out.stderr
    assert "Integrity:      DAMAGED: 1 of" in out.stdout, out.stdout
    line = next(x for x in out.stdout.splitlines() if x.startswith("Damaged:"))
    assert f"chunk at byte {ci.chunk_start_offset}" in line
    per_topic = {t: sum(1 for m in lost if m[0] == t) for t in {m[0] for m in lost}}
    assert f"{len(lost)} messages (" + ", ".join(f"{t} {n}" for t, n in sorted(per_topic.items())) in line
    t0, t1 = min(m[1] for m in lost), max(m[1] for m in lost)
    assert f"log time {t0 * 1e-9:.6f}-{t1 * 1e-9:.6f} s" in line
    assert re.search(r"CRC mismatch|does not decompress", line)
    assert f"Messages:       {len(want) - len(lost)}" in out.stdout
    assert "Recover with:   store-rig info" in out.stdout
    assert store_rig("info", "--strict", bag, env=None).returncode == 1


def test_reading_a_damaged_chunk_is_one_bag_error(damaged):
    bag, want, lost, ci = damaged
    with pytest.raises(BagError) as exc:
        list(BagReader(bag).messages())
    msg = str(exc.value)
    assert "dmg_0.mcap chunk at byte" in msg and str(ci.chunk_start_offset) in msg and "\n" not in msg
    assert "--recover NEW_BAG" in msg


def test_recover_keeps_the_chunks_after_the_damaged_one_and_says_what_was_lost(damaged):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    bag, want, lost, ci = damaged
    command = next(x for x in store_rig("info", bag, env=None).stdout.splitlines()
                   if x.startswith("Recover with:")).split(":", 1)[1].strip()
    out = _run_printed(command)
    assert out.returncode == 0 and "Traceback" not in out.stderr, out.stderr
    fixed = Path(shlex.split(command)[-1])
    assert f"recovered {len(want) - len(lost)} messages into {fixed}" in out.stdout
    assert f"PARTIAL: lost {len(lost)} messages in 1 damaged chunk(s)" in out.stdout, out.stdout
    kept = [m for m in want if m not in lost]
    assert any(m[1] > max(x[1] for x in lost) for m in kept)      # chunks after the damage
    with open(next(fixed.glob("*.mcap")), "rb") as f:
        got = [(c.topic, m.log_time, bytes(m.data)) for _, c, m in make_reader(f).iter_messages(log_time_order=True)]
    assert got == kept
    with AnyReader([fixed]) as r:
        assert [(c.topic, t, bytes(d)) for c, t, d in r.messages()] == kept
    info = store_rig("info", fixed, env=None)
    assert "Integrity:      PARTIAL: a recovered copy of" in info.stdout and "OK" not in info.stdout, info.stdout
    assert f"a recovered copy of {bag} that lost: dmg_0.mcap chunk at byte {ci.chunk_start_offset}" in info.stdout
    assert store_rig("info", "--strict", fixed, env=None).returncode == 1


def test_recover_of_an_intact_bag_loses_nothing(tmp_path):
    bag = tmp_path / "fine"
    want = write_bag(bag, version=7, split=3)
    out = store_rig("info", bag, "--recover", tmp_path / "copy", env=None)
    assert out.returncode == 0 and "nothing lost" in out.stdout, out.stdout + out.stderr
    assert [(m.topic, m.log_time, m.data) for m in BagReader(tmp_path / "copy").messages()] == want
    assert "Integrity:      OK" in store_rig("info", tmp_path / "copy", env=None).stdout


def test_truncated_bag_names_the_readers_and_the_command(tmp_path):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "cut"
    want = write_bag(bag, default_topics(n=160), version=9, chunk_size=1024)
    mcap = bag / "cut_0.mcap"
    chunks = _chunks(mcap)
    keep = chunks[5][0].chunk_start_offset + chunks[5][0].chunk_length // 3
    mcap.write_bytes(mcap.read_bytes()[:keep])          # as a SIGKILL mid-chunk leaves it
    readable = [m for _, msgs in chunks[:5] for m in msgs]
    # the claim info makes: independent readers cannot open it
    with pytest.raises(Exception):  # noqa: B017  (whatever the third-party reader raises)
        with open(mcap, "rb") as f:
            list(make_reader(f).iter_messages())
    with pytest.raises(Exception):  # noqa: B017  (whatever the third-party reader raises)
        with AnyReader([bag]) as r:
            list(r.messages())
    out = store_rig("info", bag, env=None)
    assert out.returncode == 0, out.stderr
    assert ("Readers:        independent readers (mcap make_reader, rosbags) cannot open this bag "
            "until it is recovered") in out.stdout
    command = next(x for x in out.stdout.splitlines() if x.startswith("Recover with:")).split(":", 1)[1].strip()
    assert command == f"store-rig info {bag} --recover {bag}_recovered"
    rec = _run_printed(command)
    assert rec.returncode == 0, rec.stderr
    assert "PARTIAL: lost the unreadable end of 1 file(s)" in rec.stdout
    assert re.search(rf"cut_0\.mcap: bytes \d+-{keep} unreadable \(after log time", rec.stdout), rec.stdout
    fixed = Path(f"{bag}_recovered")
    with open(fixed / "cut_recovered_0.mcap", "rb") as f:
        got = [(c.topic, m.log_time, bytes(m.data)) for _, c, m in make_reader(f).iter_messages(log_time_order=True)]
    assert got == sorted(readable, key=lambda m: m[1]) == want[:len(got)]
    with AnyReader([fixed]) as r:
        assert len(list(r.messages())) == len(readable)
    # a second suggestion never overwrites the first copy
    again = store_rig("info", bag, env=None).stdout
    assert f"--recover {bag}_recovered2" in again


def _damaged_reference(tmp_path, name: str) -> Path:
    src = REPO / "bags" / "reference" / name
    bag = tmp_path / name
    shutil.copytree(src, bag)
    mcap = next(bag.glob("*.mcap"))
    chunks = _chunks(mcap)
    _flip(mcap, chunks[len(chunks) // 2][0])
    return bag


def test_analyze_and_diagnose_of_a_damaged_bag_are_one_line(tmp_path):
    bag = _damaged_reference(tmp_path, "identification_moment")
    out = store_rig("analyze", bag, env=None, timeout=300)
    _one_line_error(out, "identification_moment_0.mcap chunk at byte", "damaged", "--recover")
    out = store_rig("diagnose", bag, "--model", REPO / "config" / "runs" / "identification_moment.yaml",
                    "--quiet", env=None, timeout=300)
    _one_line_error(out, "identification_moment_0.mcap chunk at byte", "damaged")


def test_play_fast_of_a_damaged_bag_is_one_line(bag_env, tmp_path):  # noqa: F811  (fixture)
    bag = tmp_path / "dmgplay"
    write_bag(bag, default_topics(n=160), version=9, chunk_size=1024)
    mcap = bag / "dmgplay_0.mcap"
    _flip(mcap, _chunks(mcap)[3][0])
    out = store_rig("play", bag, "--fast", env=bag_env, timeout=120)
    _one_line_error(out, "player: error:", "dmgplay_0.mcap chunk at byte", "--recover")


def test_a_broken_chunk_record_length_is_skipped_by_the_index(tmp_path):
    """A flipped bit in a chunk's record length breaks the file's framing: the linear scan
    resumes at the next chunk the chunk index knows; only that chunk is lost, and counted."""
    bag = tmp_path / "frame"
    want = write_bag(bag, default_topics(n=160), version=9, chunk_size=1024)
    mcap = bag / "frame_0.mcap"
    chunks = _chunks(mcap)
    ci, lost = chunks[3]
    data = bytearray(mcap.read_bytes())
    data[ci.chunk_start_offset + 8] ^= 0x10           # high byte of the u64 record length
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=f"frame_0.mcap chunk at byte {ci.chunk_start_offset}"):
        list(BagReader(bag).messages())
    out = store_rig("info", bag, env=None)
    line = next(x for x in out.stdout.splitlines() if x.startswith("Damaged:"))
    assert f"frame_0.mcap bytes {ci.chunk_start_offset}-{chunks[4][0].chunk_start_offset}" in line
    assert f": {len(lost)} messages (" in line and "unreadable records (incomplete chunk record" in line
    rec = store_rig("info", bag, "--recover", tmp_path / "fixed", env=None)
    assert f"recovered {len(want) - len(lost)} messages" in rec.stdout, rec.stdout + rec.stderr
    assert [(m.topic, m.log_time, m.data) for m in BagReader(tmp_path / "fixed").messages()] == \
        [m for m in want if m not in lost]


def test_split_bag_killed_during_its_last_file(tmp_path):
    """No metadata.yaml (rosbag2 writes it at the end), the last of three files cut: the
    first two are intact, the third is read to its last complete chunk; recovery says so."""
    bag = tmp_path / "killed"
    want = write_bag(bag, default_topics(n=160), version=9, split=3, chunk_size=1024)
    (bag / "metadata.yaml").unlink()
    last = bag / "killed_2.mcap"
    chunks = _chunks(last)
    cut = chunks[2][0].chunk_start_offset + 20
    last.write_bytes(last.read_bytes()[:cut])
    readable = [m for m in want if m[1] < chunks[0][1][0][1]] + [m for _, msgs in chunks[:2] for m in msgs]
    readable.sort(key=lambda m: m[1])
    assert [(m.topic, m.log_time, m.data) for m in BagReader(bag).messages()] == readable
    out = store_rig("info", bag, env=None)
    assert "Integrity:      TRUNCATED: killed_2.mcap: TRUNCATED" in out.stdout, out.stdout
    assert "(killed_2.mcap)" in out.stdout and "Recover with:" in out.stdout
    rec = store_rig("info", bag, "--recover", tmp_path / "fixed", env=None)
    assert f"recovered {len(readable)} messages" in rec.stdout
    assert f"killed_2.mcap: bytes {chunks[2][0].chunk_start_offset}-{cut} unreadable" in rec.stdout, rec.stdout


def test_data_section_crc_names_a_damaged_metadata_record(tmp_path):
    """A file written with the data section's CRC: a flipped byte in a Metadata record
    (outside every chunk) is reported DAMAGED, not OK."""
    from rosbag2_layouts import expected, write_mcap

    bag = tmp_path / "meta"
    bag.mkdir()
    topics = default_topics(n=40)
    mcap = bag / "meta_0.mcap"
    write_mcap(mcap, topics, expected(topics), metadata={"store_rig.run_config": {"yaml": "run:\n  seed: 7\n"}})
    assert "Integrity:      OK" in store_rig("info", bag, env=None).stdout
    data = bytearray(mcap.read_bytes())
    pos = data.index(b"seed: 7")
    data[pos + 6] ^= 0x01                                # "seed: 6"
    mcap.write_bytes(bytes(data))
    out = store_rig("info", bag, env=None)
    assert "Integrity:      DAMAGED: data section CRC mismatch" in out.stdout, out.stdout
    assert "a metadata record such as the stored run configuration" in out.stdout
    rec = store_rig("info", bag, "--recover", tmp_path / "copy", env=None)
    assert "PARTIAL: lost no message, but a record outside the chunks is damaged" in rec.stdout, rec.stdout
    assert "Integrity:      PARTIAL" in store_rig("info", tmp_path / "copy", env=None).stdout


def test_our_writer_checksums_the_data_section(tmp_path):
    """Bags the project writes (BagWriter: recorder, import-csv, recovery) carry the data
    section's CRC, so a flipped byte in the stored run configuration is DAMAGED, not OK."""
    from store_rig.bag import BagWriter

    bag = tmp_path / "ours"
    w = BagWriter(bag, run_config="run:\n  seed: 7\n")
    w.add_topic("/note", "std_msgs/msg/String", [])
    for i in range(20):
        w.write("/note", b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", i * 1_000_000)
    w.close()
    (mcap,) = bag.glob("*.mcap")
    assert "Integrity:      OK" in store_rig("info", bag, env=None).stdout
    data = bytearray(mcap.read_bytes())
    data[data.index(b"seed: 7") + 6] ^= 0x01
    mcap.write_bytes(bytes(data))
    out = store_rig("info", bag, env=None)
    assert "Integrity:      DAMAGED: data section CRC mismatch" in out.stdout, out.stdout

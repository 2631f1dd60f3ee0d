"""Seeded random damage to a bag's MCAP file (a flipped byte anywhere, a cut at any offset,
16 zeroed bytes): the reader never raises anything but a one-line BagError, never returns a
wrong message, and never calls a partial result intact.

For every mutant (240 per run, the same every run: seed fixed):
- ``bag_info`` returns or raises BagError; when it says OK, the messages read equal the
  original ones (topic, log time, bytes) exactly;
- reading without a damage list gives the original messages, or for a file info calls
  truncated an in-order subset of them (its complete chunks), or raises BagError;
- ``recover`` gives a copy whose messages are an in-order subset of the original, all of them
  when it reports nothing lost.
"""
from __future__ import annotations

import random

import pytest

from rosbag2_layouts import default_topics, write_bag
from store_rig.bag import BagError, BagReader
from store_rig.bag.info import bag_info
from store_rig.bag.recover import recover

N_MUTANTS = 240


def _messages(bag, **kw) -> list:
    return [(m.topic, m.log_time, m.data) for m in BagReader(bag).messages(**kw)]


def _is_subsequence(part: list, whole: list) -> bool:
    it = iter(whole)
    return all(any(x == y for y in it) for x in part)


def _mutate(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    kind = rng.choice(["flip", "cut", "zero"])
    pos = rng.randrange(8, len(data))           # the magic is checked first (one clear error)
    if kind == "flip":
        b = bytearray(data)
        b[pos] ^= 1 << rng.randrange(8)
        return f"flip bit at {pos}", bytes(b)
    if kind == "cut":
        return f"cut at {pos}", data[:pos]
    b = bytearray(data)
    b[pos:pos + 16] = bytes(min(16, len(data) - pos))
    return f"zero 16 bytes at {pos}", bytes(b)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_random_damage_is_never_a_wrong_result(tmp_path, compression):
    src = tmp_path / "src"
    write_bag(src, default_topics(n=120), version=9, chunk_size=1024, compression=compression)
    mcap_name = "src_0.mcap"
    original = _messages(src)
    data = (src / mcap_name).read_bytes()
    rng = random.Random(20261216)
    verdicts: dict = {}
    for k in range(N_MUTANTS // 2):
        what, mutant = _mutate(data, rng)
        (src / mcap_name).write_bytes(mutant)
        try:
            info = bag_info(src)
        except BagError:
            verdicts["error"] = verdicts.get("error", 0) + 1
            continue
        verdicts[info.integrity] = verdicts.get(info.integrity, 0) + 1
        if info.integrity == "ok":
            assert _messages(src) == original, what
        try:
            got = _messages(src)
            if got != original:       # a truncated file: its complete chunks, so said
                assert info.integrity == "truncated" and _is_subsequence(got, original), what
        except BagError as exc:
            assert "\n" not in str(exc), what
        dst = tmp_path / f"copy{k}"
        try:
            rec = recover(src, dst)
        except BagError:
            continue
        copied = _messages(dst)
        assert _is_subsequence(copied, original), what
        if rec.complete:
            assert copied == original, what
        else:
            assert bag_info(dst).integrity == "partial", what
    # the mutants exercised the verdicts, not only one of them
    assert verdicts.get("ok", 0) and verdicts.get("damaged", 0) and verdicts.get("truncated", 0), verdicts

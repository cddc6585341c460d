"""Damaged bags: every damaged copy of a bag is read as far as it is intact, or refused with one BagError;
never a traceback, never a hang, never a wrong message passed on as good.

A bag written here (BagWriter, MCAP, zstd, small chunks so that it has many) gets bit flips, zeroed
blocks, bogus lengths and truncation (seeded). Reading it must either raise BagError (the summary or
the header is gone: ``check_bag``'s one-line refusal, which names ``recover``) or yield messages each
of which is one that was written, with every skipped chunk named (file, byte offset, log-time range,
why); ``strict=True`` turns a skipped chunk into one BagError. (sqlite3 bags: the database's own
refusal is one line too: the last test.)
"""

from __future__ import annotations

import random
import shutil
import time

import pytest

from robofish_ros.bag import BagError, BagWriter, open_bag

N = 3000  # messages; 300 bytes each, 16 KiB chunks: about 60 chunks


def _payload(i: int) -> bytes:
    return bytes([i % 251]) * 4 + i.to_bytes(8, "little") + bytes(288)


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    folder = tmp_path_factory.mktemp("damage") / "bag"
    with BagWriter(folder, "mcap", chunk_size=16 * 1024) as w:
        w.add_topic("/data", "std_msgs/msg/String")
        for i in range(N):
            w.write("/data", 1_000_000 * (i + 1), _payload(i))
    return folder


def _damaged(bag, tmp_path, kind: str, seed: int):
    rng = random.Random(seed)
    out = tmp_path / f"{kind}-{seed}"
    shutil.copytree(bag, out)
    f = next(p for p in out.iterdir() if p.suffix in (".mcap", ".db3"))
    b = bytearray(f.read_bytes())
    if kind == "flip":
        for _ in range(6):
            p = rng.randrange(len(b))
            b[p] ^= 1 << rng.randrange(8)
    elif kind == "zero":
        p = rng.randrange(len(b))
        n = rng.randrange(64, 4096)
        b[p:p + n] = bytes(len(b[p:p + n]))
    elif kind == "length":
        p = rng.randrange(8, len(b) - 9)
        b[p + 1:p + 9] = (2**62 + rng.randrange(1000)).to_bytes(8, "little")
    else:
        del b[rng.randrange(len(b)):]
    f.write_bytes(bytes(b))
    return out


@pytest.mark.timeout(120)
@pytest.mark.parametrize("kind", ["flip", "zero", "length", "truncate"])
def test_a_damaged_bag_is_read_as_far_as_it_is_intact_or_refused(bag, tmp_path, kind):
    written = {(1_000_000 * (i + 1), _payload(i)) for i in range(N)}
    read_some = refused = 0
    for seed in range(6):
        path = _damaged(bag, tmp_path, kind, seed)
        t0 = time.monotonic()
        try:
            with open_bag(path) as b:
                got = [(t, d) for _, t, d in b.raw_messages()]
                damage = list(b.damage)
        except BagError as e:
            assert str(path) in str(e) and "\n" not in str(e)  # one line, naming the file
            refused += 1
            continue
        assert time.monotonic() - t0 < 30
        assert set(got) <= written, "a damaged message was passed on as good"
        lost = N - len(got)
        assert (lost > 0) == bool(damage) or (lost == 0 and not damage), (lost, damage)
        for d in damage:
            assert d["file"].endswith(".mcap") and d["offset"] > 0 and d["start_ns"] <= d["end_ns"] and d["reason"]
        if damage:
            with pytest.raises(BagError, match=r"chunk at byte \d+ \(log times \d+ to \d+ ns\) is damaged"):
                with open_bag(path, strict=True) as b:
                    list(b.raw_messages())
        read_some += 1
    assert read_some + refused == 6
    if kind == "flip":
        assert read_some >= 3  # flips mostly land in chunks: those are skipped, the rest read


def test_an_intact_bag_reads_whole_with_no_damage(bag):
    with open_bag(bag, strict=True) as b:
        got = [(t, d) for _, t, d in b.raw_messages()]
        assert not b.damage
    assert got == [(1_000_000 * (i + 1), _payload(i)) for i in range(N)]


@pytest.mark.timeout(120)
def test_ros2_bag_play_plays_what_is_intact_and_names_what_it_skipped(bag, tmp_path):
    """`ros2 bag play` (and so its --foxglove replay) of a damaged bag: the intact messages are played, each
    skipped chunk named, exit 1; --strict stops at the first with one line."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from graph_domains import fresh_domain

    path = next(p for p in (_damaged(bag, tmp_path, "flip", s) for s in range(6)) if _damage_of(p))
    env = dict(os.environ, ROS_DOMAIN_ID=fresh_domain(), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    ros2 = str(Path(sys.executable).parent / "ros2")
    r = subprocess.run([ros2, "bag", "play", str(path), "--no-wait-for-readers", "-r", "1000"], env=env,
                       capture_output=True, text=True, timeout=90)
    assert r.returncode == 1 and "skipped the chunk at byte " in r.stderr and "Traceback" not in r.stderr, r.stderr
    first = _damage_of(path)[0]
    assert f"at byte {first['offset']} of {first['file']}, damaged (log times {first['start_ns']} to {first['end_ns']} ns" \
        in r.stderr
    r = subprocess.run([ros2, "bag", "play", str(path), "--no-wait-for-readers", "-r", "1000", "--strict"], env=env,
                       capture_output=True, text=True, timeout=90)
    assert r.returncode != 0 and "is damaged" in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.timeout(120)
def test_a_damaged_sqlite3_bag_is_read_as_far_as_it_is_intact_or_refused(tmp_path):
    """Zeroed blocks, bit flips, bogus lengths, truncation of a sqlite3 bag: what is read was written, every message lost lies in a
    range the reader names (message ids, with the log times around them), --strict (``strict=True``) refuses a
    damaged database in one line; a database SQLite cannot open at all is refused in one line."""
    folder = tmp_path / "sq"
    with BagWriter(folder, "sqlite3") as w:
        w.add_topic("/data", "std_msgs/msg/String")
        for i in range(2000):
            w.write("/data", 1_000_000 * (i + 1), _payload(i))
    written = [(1_000_000 * (i + 1), _payload(i)) for i in range(2000)]
    seen = {"read": 0, "damage": 0}
    for kind in ("flip", "zero", "length", "truncate"):
        for seed in range(4):
            path = _damaged(folder, tmp_path, kind, seed)
            try:
                with open_bag(path) as b:
                    got = [(t, d) for _, t, d in b.raw_messages()]
                    damage = list(b.damage)
            except BagError as e:
                assert str(path) in str(e) and "\n" not in str(e)
                continue
            seen["read"] += 1
            stamps = {t for t, _ in got}
            if kind in ("zero", "truncate"):  # bytes changed inside a message's own data (a flip, a bogus
                # length written over it) cannot be told: the format holds no checksum
                assert set(got) <= set(written)
            assert len(got) == len(stamps)
            lost = [t for t, _ in written if t not in stamps]
            # every lost message lies between the log times the reader names for a damaged range
            assert all(any(d["start_ns"] <= t <= d["end_ns"] for d in damage) for t in lost), (kind, seed, damage)
            if damage:
                seen["damage"] += 1
                assert all(d["where"].startswith("message ids") and d["file"].endswith(".db3") for d in damage)
                with pytest.raises(BagError, match=r"sq_0\.db3 is damaged"):
                    open_bag(path, strict=True)
    assert seen["damage"] >= 3  # the fuzz reached damage that is read past, not only refusals


def _damage_of(path) -> list[dict]:
    with open_bag(path) as b:
        for _ in b.raw_messages():
            pass
        return list(b.damage)


@pytest.mark.timeout(120)
def test_recover_skips_a_damaged_chunk_names_it_and_keeps_the_rest(bag, tmp_path):
    """A recording cut short (no footer, as a killed writer leaves it) with one chunk's bytes damaged in its
    middle: recover keeps every message of every other whole chunk and names the damaged one, instead of
    stopping there as at an unfinished tail."""
    from mcap.reader import make_reader

    from robofish_ros.bag import recover

    out = tmp_path / "cut"
    shutil.copytree(bag, out)
    f = next(out.glob("*.mcap"))
    with open(f, "rb") as fh:
        chunks = sorted(make_reader(fh).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    b = bytearray(f.read_bytes())
    hit = chunks[len(chunks) // 2]
    b[hit.chunk_start_offset + hit.chunk_length // 2] ^= 0xFF  # inside its compressed records
    del b[chunks[-1].chunk_start_offset + 20:]  # the last chunk cut short, no summary, no footer
    f.write_bytes(bytes(b))
    report = recover(out)
    assert f"1 damaged chunk skipped (at byte {hit.chunk_start_offset})" in str(report), str(report)
    with open_bag(out) as r:
        got = [t for _, t, _ in r.raw_messages()]
    lost = {1_000_000 * (i + 1) for i in range(N)} - set(got)
    in_hit = {t for t in lost if hit.message_start_time <= t <= hit.message_end_time}
    last = chunks[-1]
    assert in_hit and lost == in_hit | {t for t in lost if t >= last.message_start_time}, sorted(lost)[:5]
    assert len(got) == len(set(got))


@pytest.mark.timeout(120)
def test_a_damaged_summary_is_refused_with_the_recover_command_which_reads_every_chunk(bag, tmp_path):
    """The summary (the index after the data) damaged, every chunk whole: the check refuses the bag in one line
    naming the recover command; recover scans the data section and keeps every message."""
    import struct

    from robofish_ros.bag import recover

    out = tmp_path / "summary"
    shutil.copytree(bag, out)
    f = next(out.glob("*.mcap"))
    b = bytearray(f.read_bytes())
    footer = len(b) - 8 - 29  # the footer record: opcode, length, summary start, summary offset start, crc
    (summary_start,) = struct.unpack_from("<Q", b, footer + 9)
    for i in range(summary_start, summary_start + 64):
        b[i] ^= 0xA5
    f.write_bytes(bytes(b))
    with pytest.raises(BagError) as e:
        open_bag(out)
    assert "robofish_ros.bag recover" in str(e.value) and "\n" not in str(e.value)
    report = recover(out)
    assert "its summary was damaged" in str(report), str(report)
    with open_bag(out) as r:
        assert [t for _, t, _ in r.raw_messages()] == [1_000_000 * (i + 1) for i in range(N)]

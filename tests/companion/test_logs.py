"""Flight logs: the .tlog read back by pymavlink and mavlogdump, the frame log's round
trip and torn tail, and both logs surviving a SIGKILL of the writing process."""

from __future__ import annotations

import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link.base import LinkConfig
from companion.link.mavlink import MavlinkLink
from companion.logs.framelog import FrameLogError, FrameLogWriter, read_framelog
from companion.logs.tlog import TlogWriter

REPO = Path(__file__).resolve().parents[2]


def read_tlog(path: Path) -> list[tuple[float, str]]:
    """(timestamp_s, type) of every message pymavlink reads from ``path``."""
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    try:
        for _ in range(100_000):
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
            out.append((msg._timestamp, msg.get_type()))
    finally:
        conn.close()
    return out


async def test_tlog_records_link_traffic_both_ways(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    tlog = TlogWriter(path).start()
    link = await MavlinkLink.open(
        LinkConfig(local_host="127.0.0.1", local_port=0, heartbeat_rate_hz=20.0), tlog=tlog
    )
    peer = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    loop = asyncio.get_running_loop()
    transport, _ = await loop.create_datagram_endpoint(
        asyncio.DatagramProtocol, local_addr=("127.0.0.1", 0)
    )
    try:
        for _ in range(3):
            transport.sendto(peer.heartbeat_encode(2, 12, 1, 0, 4).pack(peer), link.local_address)
            peer.seq += 1
        await link.wait_status(lambda s: s.heartbeats >= 3, 2.0)
        assert link.send_position_target_local_ned(5, pos_ned_m=(1.0, 2.0, -3.0))
        await asyncio.sleep(0.12)  # a few 20 Hz heartbeats of our own
    finally:
        await link.close()
        transport.close()
        await tlog.aclose()
    messages = read_tlog(path)
    types = [t for _, t in messages]
    assert types.count("HEARTBEAT") >= 4  # 3 in, at least 1 out
    assert "SET_POSITION_TARGET_LOCAL_NED" in types
    stamps = [t for t, _ in messages]
    assert all(abs(t - time.time()) < 60 for t in stamps) and stamps == sorted(stamps)
    assert tlog.stats.records == len(messages) and tlog.stats.dropped == 0
    dump = subprocess.run(
        [
            sys.executable,
            str(REPO / ".venv/bin/mavlogdump.py"),
            "--types",
            "SET_POSITION_TARGET_LOCAL_NED",
            str(path),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert "SET_POSITION_TARGET_LOCAL_NED" in dump.stdout and "x : 1.0" in dump.stdout


def test_tlog_buffer_full_drops_and_counts(tmp_path: Path) -> None:
    writer = TlogWriter(tmp_path / "small.tlog", max_buffer_bytes=100)
    assert not writer.write(1, b"x")  # not started: nowhere to write
    writer.start()
    writer._stop.set()  # freeze the flusher so the buffer fills
    writer._thread.join(1.0)  # type: ignore[union-attr]
    assert writer.write(1, b"\xfd" * 50)
    assert not writer.write(2, b"\xfd" * 50)
    writer.close()
    assert writer.stats.dropped == 2 and writer.stats.records == 1
    with pytest.raises(ValueError, match="flush period"):
        TlogWriter(tmp_path / "x.tlog", flush_period_s=0.5)


def test_framelog_round_trip_and_schema(tmp_path: Path) -> None:
    path = tmp_path / "frames.hlf"
    columns = ["time_s", "frame", "theta_rad", "u_nd"]
    with FrameLogWriter(path, columns, meta={"policy": "nominal"}) as log:
        for i in range(1000):
            assert log.write(
                {"time_s": i * 0.004, "frame": i, "theta_rad": math.sin(i / 50), "u_nd": i % 7}
            )
        assert log.write({"time_s": 4.0})  # missing columns are NaN
        with pytest.raises(ValueError, match="outside the schema"):
            log.write({"time_s": 1.0, "bogus": 2.0})
        with pytest.raises(ValueError, match=r"column 'u_nd'.*not a number"):
            log.write({"time_s": 1.0, "u_nd": "fast"})  # type: ignore[dict-item]
    assert log.stats.rows == 1001 and log.stats.dropped == 0
    back = read_framelog(path)
    assert (
        back.meta == {"policy": "nominal"} and back.names == tuple(columns) and back.torn_bytes == 0
    )
    assert back.rows == 1001
    np.testing.assert_array_equal(back.columns["frame"][:1000], np.arange(1000))
    np.testing.assert_allclose(back.columns["theta_rad"][:1000], np.sin(np.arange(1000) / 50))
    assert back.columns["time_s"][-1] == 4.0 and math.isnan(back.columns["u_nd"][-1])
    with pytest.raises(ValueError, match="unique"):
        FrameLogWriter(path, ["a", "a"])


def test_framelog_torn_and_corrupt_tail(tmp_path: Path) -> None:
    path = tmp_path / "frames.hlf"
    log = FrameLogWriter(path, ["t", "x"], max_block_rows=10).start()
    for i in range(35):
        log.write({"t": float(i), "x": 2.0 * i})
    log.close()
    full = path.read_bytes()
    assert read_framelog(path).blocks == 4
    path.write_bytes(full[:-7])  # torn last block
    torn = read_framelog(path)
    assert torn.blocks == 3 and torn.rows == 30 and torn.torn_bytes > 0
    np.testing.assert_array_equal(torn.columns["x"], 2.0 * np.arange(30))
    corrupt = bytearray(full)
    corrupt[-3] ^= 0xFF  # CRC mismatch in the last block
    path.write_bytes(bytes(corrupt))
    assert read_framelog(path).rows == 30
    path.write_bytes(b"garbage")
    with pytest.raises(FrameLogError, match="bad magic"):
        read_framelog(path)


def test_framelog_full_queue_drops_and_counts(tmp_path: Path) -> None:
    log = FrameLogWriter(tmp_path / "f.hlf", ["a"], queue_rows=4)
    results = [log.write({"a": 1.0}) for _ in range(6)]  # writer thread not started yet
    assert results == [True] * 4 + [False] * 2 and log.stats.dropped == 2
    log.start()
    log.close()
    assert read_framelog(tmp_path / "f.hlf").rows == 4


CHILD = textwrap.dedent(
    """
    import os, sys, time
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2
    from companion.logs.framelog import FrameLogWriter
    from companion.logs.tlog import TlogWriter
    out = sys.argv[1]
    frames = FrameLogWriter(out + "/frames.hlf", ["time_s", "i"]).start()
    tlog = TlogWriter(out + "/flight.tlog").start()
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    for i in range(100_000):
        now = time.time()
        os.write(1, repr(now).encode() + b"\\n")  # announced before it is logged
        frames.write({"time_s": now, "i": float(i)})
        tlog.write(int(now * 1e6), mav.heartbeat_encode(18, 8, 0, i, 4).pack(mav))
        mav.seq = (mav.seq + 1) % 256
        time.sleep(0.004)
    """
)


def test_sigkill_loses_at_most_100_ms(tmp_path: Path) -> None:
    """Every row the child produced more than 100 ms before SIGKILL is in both logs.

    The child announces each row's time on stdout before logging it; after the kill the
    first row missing from a log must be younger than 100 ms at the moment of the kill.
    """
    env = dict(os.environ, PYTHONPATH=str(REPO))
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(tmp_path)], stdout=subprocess.PIPE, env=env, cwd=REPO
    )
    announced: list[float] = []
    try:
        assert child.stdout is not None
        deadline = time.monotonic() + 30.0
        while len(announced) < 150 and time.monotonic() < deadline:  # ~0.6 s of 250 Hz rows
            line = child.stdout.readline()
            if line:
                announced.append(float(line))
        assert len(announced) == 150, "the writer child did not start"
        kill_s = time.time()
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        announced += [float(x) for x in child.stdout.read().split()]  # read-ahead included
    finally:
        if child.poll() is None:
            child.kill()
    frames = read_framelog(tmp_path / "frames.hlf")
    np.testing.assert_array_equal(frames.columns["i"], np.arange(frames.rows))  # no holes
    np.testing.assert_array_equal(frames.columns["time_s"], announced[: frames.rows])
    tlog = read_tlog(tmp_path / "flight.tlog")
    assert [t for t, _ in tlog] == pytest.approx(announced[: len(tlog)], abs=2e-6)

    def loss_window_s(logged: int) -> float:
        """Age at the kill of the oldest row the log is missing (0 if none)."""
        return kill_s - announced[logged] if logged < len(announced) else 0.0

    report = {
        "frame_loss_window_s": loss_window_s(frames.rows),
        "tlog_loss_window_s": loss_window_s(len(tlog)),
        "rows_announced": len(announced),
        "frame_rows": frames.rows,
        "tlog_rows": len(tlog),
    }
    print(json.dumps(report))
    assert frames.rows >= 100 and len(tlog) >= 100, json.dumps(report)
    assert report["frame_loss_window_s"] <= 0.1, json.dumps(report)
    assert report["tlog_loss_window_s"] <= 0.1, json.dumps(report)


async def test_tlog_of_a_signed_link_reads_back(tmp_path: Path) -> None:
    key = tmp_path / "signing.key"
    key.write_bytes(bytes(range(32)))
    key.chmod(0o600)
    path = tmp_path / "signed.tlog"
    tlog = TlogWriter(path).start()
    sink = await asyncio.get_running_loop().create_datagram_endpoint(
        asyncio.DatagramProtocol, local_addr=("127.0.0.1", 0)
    )
    port = sink[0].get_extra_info("sockname")[1]
    link = await MavlinkLink.open(
        LinkConfig(mode="udpout", local_host="127.0.0.1", remote_port=port, signing_key_file=key),
        tlog=tlog,
    )
    try:
        for i in range(5):
            assert link.send_position_target_local_ned(i, vel_ned_m_s=(0.1 * i, 0.0, 0.0))
    finally:
        await link.close()
        sink[0].close()
        await tlog.aclose()
    types = [t for _, t in read_tlog(path)]
    assert types.count("SET_POSITION_TARGET_LOCAL_NED") == 5
    raw = path.read_bytes()
    assert raw[8] == 0xFD and raw[10] & 0x01  # MAVLink 2, signed (incompat flag)

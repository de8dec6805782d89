"""Where the companion's CPU goes per 250 Hz frame: its per-frame stages one by one, no event loop.

Each stage runs over the same deterministic frames (process CPU time, best of
``--rounds``), so two trees can be compared stage by stage:

* ``natnet``: :class:`companion.mocap.natnet.NatNetClient` taking each NatNet 4.1 datagram
  (parse, axes to NED, the :class:`MocapFrame`), the frames built by ``sitl_mock``'s
  emitter with its default noise;
* ``step``: :meth:`FlightPipeline.step` in the swing phase (estimate, supervisor,
  homogenized policy, setpoint): what lies between a frame and its setpoint;
* ``cable``: :meth:`FlightPipeline.finish`, the geometric and dynamic cable estimators
  (after the setpoint left);
* ``send``: the setpoint's validation, pymavlink encoding and ``sendto`` on loopback;
* ``log``: the frame-log row (:func:`step_row`) and :meth:`FrameLogWriter.write`.

``setpoints_sha256`` hashes the setpoints the step produced: an optimisation that
claims to change nothing must leave it as it was. Prints ONE JSON object. Usage:
``python bench/companion_frame.py [--frames 3000] [--rounds 3]``.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import hashlib
import json
import math
import os
import socket
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from companion_latency import runner, swing_pipeline  # bench/ is this script's directory

from companion.config import CompanionConfig, config_from_dict
from companion.estimator import PoliciesCable
from companion.homogenized import PolicyRunner
from companion.link.codec import make_codec
from companion.link.senders import SetpointEncoder
from companion.link.transport import MavlinkDatagramProtocol
from companion.logs.framelog import FrameLogWriter
from companion.mocap.natnet import NatNetClient, NatNetClientConfig
from companion.pipeline import FRAMELOG_COLUMNS, FrameInput, StepOutput, VehicleView, step_row
from companion.setpoints import PositionTarget
from policies.runtime import limit_blas_threads
from sitl_mock.natnet import FrameSource
from sitl_mock.physics import hover_state
from sitl_mock.vehicle_config import VehicleConfig

RATE_HZ = 250.0


def natnet_datagrams(n: int) -> tuple[list[bytes], VehicleConfig]:
    """``n`` frames of a hovering vehicle as the mock emits them (noise, no dropouts)."""
    vc = VehicleConfig.default()
    src = FrameSource(vc.mocap, vc.load.marker_offsets_frd_m, np.random.default_rng(3))
    state = hover_state(vc, (0.0, 0.0, -1.0))
    out = []
    for k in range(1, n + 1):
        packet = src.packet_from_state(k, k / RATE_HZ, state)
        if packet is not None:
            out.append(packet)
    return out, vc


def swing_frames(start: np.ndarray, n: int) -> list[FrameInput]:
    """A swinging load under a drifting drone, with 0.5 mm position noise."""
    rng = np.random.default_rng(1)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    frames = []
    for k in range(1, n + 1):
        t = k / RATE_HZ
        th = 0.3 * math.sin(4.43 * t)
        p = start + np.array([0.2 * math.sin(0.5 * t), 0.0, 0.0]) + rng.normal(0, 5e-4, 3)
        load = p + 0.5 * np.array([-math.sin(th), 0.0, math.cos(th)])
        frames.append(FrameInput(t, k, p, q, load))
    return frames


def settle_gc() -> None:
    """Collect, then freeze what is alive (the frames, the outputs kept for the next stage): a
    stage's collections then traverse its own young objects, as in the daemon, whose long-lived
    set is small, and not the benchmark's thousands of kept outputs."""
    gc.collect()
    gc.freeze()


def cpu_per_item(fn: Callable[[], int]) -> float:
    """Process CPU seconds per item of one call of ``fn`` (which returns how many items it did)."""
    settle_gc()
    c0 = time.process_time()
    n = fn()
    return (time.process_time() - c0) / max(n, 1)


def cable_cpu_per_frame(cfg: CompanionConfig, run: PolicyRunner, frames: list[FrameInput], view: VehicleView) -> float:
    """CPU seconds per frame of :meth:`FlightPipeline.finish` alone (each frame stepped first, untimed)."""
    pipe, _ = swing_pipeline(cfg, run, PoliciesCable("geometric", np.zeros(3), 0.5))
    settle_gc()
    spent = 0.0
    for f in frames:
        pipe.step(f, view)
        c0 = time.process_time()
        pipe.finish(f)
        spent += time.process_time() - c0
    return spent / len(frames)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    limit_blas_threads(1)  # as `companion run` does
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cfg = config_from_dict({"schema_version": 1, "mission": {"swing_duration_tau": 10_000.0}})
        run, source = runner(work)
        datagrams, vc = natnet_datagrams(args.frames)
        client = NatNetClient(NatNetClientConfig(natnet_version=(4, 1), drone=vc.mocap.drone_body_id,
                                                 load=vc.mocap.load_body_id))  # fmt: skip
        view = VehicleView(True, True, True, False)
        frames = swing_frames(swing_pipeline(cfg, run, PoliciesCable("geometric", np.zeros(3), 0.5))[1], args.frames)
        outs: list[StepOutput] = []

        def natnet() -> int:
            client._last_frame_number = None  # each round starts a fresh stream
            for d in datagrams:
                client._on_datagram(d, ("127.0.0.1", 1511))
            return len(datagrams)

        def step() -> int:
            pipe, _ = swing_pipeline(cfg, run, PoliciesCable("geometric", np.zeros(3), 0.5))
            outs.clear()
            for f in frames:
                outs.append(pipe.step(f, view))
            return len(frames)

        sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sink.bind(("127.0.0.1", 0))
        sink.setblocking(False)
        loop = asyncio.new_event_loop()
        proto = MavlinkDatagramProtocol(make_codec(1, 191), lambda _m, _a: None)
        loop.run_until_complete(loop.create_datagram_endpoint(lambda: proto, local_addr=("127.0.0.1", 0)))
        proto.peer = sink.getsockname()
        encoder = SetpointEncoder(proto.mav, proto.send)

        def send() -> int:
            for i, out in enumerate(outs):
                sp = out.setpoint
                assert isinstance(sp, PositionTarget)
                encoder.send_position_target_local_ned(out.time_boot_ms, sp.pos_ned_m, sp.vel_ned_m_s,
                                                       sp.acc_ned_m_s2, sp.yaw_rad)  # fmt: skip
                if i % 256 == 255:  # keep the sink's buffer from filling
                    while True:
                        try:
                            sink.recv(4096)
                        except BlockingIOError:
                            break
            return len(outs)

        def log() -> int:
            writer = FrameLogWriter(work / f"frames_{time.monotonic_ns()}.hlf", FRAMELOG_COLUMNS,
                                    queue_rows=len(outs) + 1)  # fmt: skip
            for i, out in enumerate(outs):
                writer.write(step_row(out, i, False, 3e-4))
            return len(outs)

        best: dict[str, float] = {}
        for _ in range(args.rounds):
            rnd = {
                "natnet": cpu_per_item(natnet),
                "step": cpu_per_item(step),  # fills ``outs`` for send and log
                "cable": cable_cpu_per_frame(cfg, run, frames, view),
                "send": cpu_per_item(send),
                "log": cpu_per_item(log),
            }
            for name, value in rnd.items():
                best[name] = min(best.get(name, math.inf), value)
        digest = hashlib.sha256()
        for out in outs:
            digest.update(repr(out.setpoint).encode())
        transport = proto.transport
        if transport is not None:
            transport.close()
        loop.close()
        sink.close()
    result = {
        "bench": "companion_frame",
        "command": f"python bench/companion_frame.py --frames {args.frames} --rounds {args.rounds}",
        "frames": args.frames,
        "cpu_us_per_frame": {k: round(v * 1e6, 1) for k, v in best.items()},
        "total_cpu_us_per_frame": round(sum(best.values()) * 1e6, 1),
        "setpoints_sha256": digest.hexdigest(),
        "policy": source,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "python": sys.version.split()[0],
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Other motion-capture systems through the ``motioncapture`` package (libmotioncapture).

``motioncapture.connect(kind, {options})`` reaches Vicon, Qualisys, VRPN, OptiTrack,
NOKOV, Motion Analysis, FZMotion or a ``mock`` source; its ``waitForNextFrame()`` blocks
and ``rigidBodies`` maps names to bodies with ``position`` (3,) and ``rotation``
(``.w .x .y .z``). :class:`MotionCaptureAdapter` runs that blocking API in a thread and
hands every frame to the event loop with ``loop.call_soon_threadsafe``, where it becomes
a :class:`MocapFrame` (NED axes from config) in ``adapter.latest``, exactly like the
NatNet client. The package is imported only when an adapter starts; without it the
error says how to install it. libmotioncapture gives no frame number or server time:
frames are numbered as they arrive and stamped with the injected clock.
"""

from __future__ import annotations

import asyncio
import importlib
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np

from companion.latest import Clock, Latest
from companion.mocap.axes import axis_matrix, position_to_ned, quaternion_xyzw_to_ned_wxyz
from companion.mocap.frames import MocapFrame, MocapStats, RigidBodyPose, frozen

log = logging.getLogger(__name__)

KNOWN_KINDS = (
    "vicon",
    "optitrack",
    "optitrack_closed_source",
    "qualisys",
    "vrpn",
    "nokov",
    "motionanalysis",
    "fzmotion",
    "mock",
)
RawBodies = dict[str, tuple[tuple[float, float, float], tuple[float, float, float, float]]]


class MotionCaptureUnavailableError(RuntimeError):
    """The ``motioncapture`` package is not installed (or failed to import)."""


@dataclass(frozen=True, slots=True)
class MotionCaptureAdapterConfig:
    """``kind`` and ``options`` go to ``motioncapture.connect`` (e.g. {"hostname": "10.0.0.2"})."""

    kind: str
    options: Mapping[str, str | int | float] = field(default_factory=dict)
    drone: str = "drone"
    load: str | None = "load"
    axes: str | tuple[tuple[float, float, float], ...] = "z_up"
    """Vicon and Qualisys stream Z-up; OptiTrack through libmotioncapture keeps Motive's axes."""
    units_scale: float = 1.0
    connect_timeout_s: float = 10.0
    stale_timeout_s: float = 0.1

    def __post_init__(self) -> None:
        if self.kind not in KNOWN_KINDS:
            raise ValueError(
                f"mocap.kind must be one of {', '.join(KNOWN_KINDS)}, got {self.kind!r}"
            )
        for name in ("units_scale", "connect_timeout_s", "stale_timeout_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"mocap.{name} must be a positive number, got {value!r}")
        axis_matrix(self.axes)


def import_motioncapture() -> ModuleType:
    """The ``motioncapture`` module, or a clear :class:`MotionCaptureUnavailableError`."""
    try:
        return importlib.import_module("motioncapture")
    except ImportError as exc:
        raise MotionCaptureUnavailableError(
            "the motioncapture package is not installed; `pip install motioncapture` "
            "(libmotioncapture's Python binding) to use Vicon, Qualisys, VRPN or OptiTrack through it"
        ) from exc


def _read_bodies(mc: Any) -> RawBodies:
    out: RawBodies = {}
    for name, body in mc.rigidBodies.items():
        p = body.position
        r = body.rotation
        out[str(name)] = (
            (float(p[0]), float(p[1]), float(p[2])),
            (float(r.x), float(r.y), float(r.z), float(r.w)),
        )
    return out


class MotionCaptureAdapter:
    """A ``motioncapture`` source on a thread, publishing :class:`MocapFrame` on the loop."""

    def __init__(
        self,
        config: MotionCaptureAdapterConfig,
        clock: Clock = time.monotonic,
        on_frame: Callable[[MocapFrame], None] | None = None,
        module: ModuleType | Any | None = None,
    ) -> None:
        self.config = config
        self._clock = clock
        self.on_frame = on_frame
        self._module = module
        self.latest: Latest[MocapFrame] = Latest(clock)
        self._rotation = axis_matrix(config.axes)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._watch: asyncio.Task[None] | None = None
        self._counts = {"frames": 0, "gaps": 0, "lost_frames": 0, "malformed": 0, "stale": 0}
        self._is_stale = False
        self.thread_error: BaseException | None = None

    async def start(self) -> None:
        """Import the package, connect in a worker thread (bounded), start the reader thread."""
        module = self._module if self._module is not None else import_motioncapture()
        options = {k: str(v) for k, v in self.config.options.items()}
        self._loop = asyncio.get_running_loop()
        async with asyncio.timeout(self.config.connect_timeout_s):
            mc = await asyncio.to_thread(module.connect, self.config.kind, options)
        self._thread = threading.Thread(
            target=self._run, args=(mc,), name="motioncapture", daemon=True
        )
        self._thread.start()
        self._watch = asyncio.create_task(self._stale_loop(), name="motioncapture-staleness")

    def _run(self, mc: Any) -> None:
        loop = self._loop
        assert loop is not None
        try:
            while not self._stop.is_set():
                mc.waitForNextFrame()
                try:
                    bodies = _read_bodies(mc)
                except (AttributeError, TypeError, ValueError, IndexError):
                    self._counts["malformed"] += 1
                    continue
                if self._stop.is_set():
                    break
                loop.call_soon_threadsafe(self._deliver, bodies)
        except RuntimeError as exc:  # a closed loop, or the library giving up
            self.thread_error = exc
            log.warning("motioncapture reader stopped: %s", exc)

    def _pose(self, bodies: RawBodies, name: str | None) -> RigidBodyPose | None:
        """The named body in NED; ``id`` is -1 (libmotioncapture names bodies, it has no ids)."""
        if name is None or name not in bodies:
            return None
        pos_raw, q_xyzw = bodies[name]
        pos = position_to_ned(self._rotation, [self.config.units_scale * v for v in pos_raw])
        q = quaternion_xyzw_to_ned_wxyz(self._rotation, q_xyzw)
        valid = bool(np.all(np.isfinite(pos)))
        return RigidBodyPose(-1, name, frozen(pos), frozen(q), valid, math.nan)

    def _deliver(self, bodies: RawBodies) -> None:
        now = self._clock()
        number = self._counts["frames"] + 1
        frame = MocapFrame(
            number,
            now,
            now,
            self._pose(bodies, self.config.drone),
            self._pose(bodies, self.config.load),
        )
        self._counts["frames"] = number
        self._is_stale = False
        self.latest.set(frame, now)
        if self.on_frame is not None:
            self.on_frame(frame)

    async def _stale_loop(self) -> None:
        period_s = max(self.config.stale_timeout_s / 2.0, 0.005)
        while True:
            await asyncio.sleep(period_s)
            if self.latest.has_value and not self._is_stale and self.is_stale():
                self._is_stale = True
                self._counts["stale"] += 1

    def is_stale(self, now_s: float | None = None) -> bool:
        return not self.latest.is_fresh(self.config.stale_timeout_s, now_s)

    async def next_frame(self, timeout_s: float) -> MocapFrame:
        return await self.latest.wait_next(timeout_s)

    @property
    def stats(self) -> MocapStats:
        return MocapStats(**self._counts)

    async def close(self, timeout_s: float = 1.0) -> None:
        """Stop the reader (it exits after its current ``waitForNextFrame``), bounded."""
        self._stop.set()
        if self._watch is not None:
            self._watch.cancel()
        thread = self._thread
        if thread is not None:
            await asyncio.to_thread(thread.join, timeout_s)
            if thread.is_alive():
                log.warning(
                    "motioncapture reader still blocked after %.1f s; left as a daemon thread",
                    timeout_s,
                )

"""A ``.tlog`` writer: every MAVLink frame in and out, as pymavlink and mavlogdump read it.

A ``.tlog`` is a sequence of records, each an 8-byte big-endian microsecond unix
timestamp followed by one raw MAVLink frame. pymavlink's own ``setup_logfile`` records
nothing on UDP links, so the link calls :meth:`TlogWriter.write` from its send and
receive paths (it satisfies :class:`companion.link.transport.FrameSink`). ``write``
only appends to an in-memory buffer under a lock (no file I/O on the event loop); a
writer thread hands the buffer to the kernel every ``flush_period_s`` (default 20 ms),
so a SIGKILL loses at most that much. A full buffer drops frames and counts them.
"""

from __future__ import annotations

import asyncio
import os
import struct
import threading
from dataclasses import dataclass
from pathlib import Path

_STAMP = struct.Struct(">Q")


@dataclass(frozen=True, slots=True)
class TlogStats:
    records: int
    bytes_written: int
    dropped: int
    write_errors: int


class TlogWriter:
    """Thread-backed ``.tlog`` writer; ``write`` never blocks on I/O."""

    def __init__(
        self, path: Path | str, flush_period_s: float = 0.02, max_buffer_bytes: int = 8 << 20
    ) -> None:
        if not 0.0 < flush_period_s <= 0.1:
            raise ValueError(f"tlog flush period must be in (0, 0.1] s, got {flush_period_s!r}")
        self.path = Path(path)
        self.flush_period_s = flush_period_s
        self.max_buffer_bytes = max_buffer_bytes
        self._lock = threading.Lock()
        self._buffer = bytearray()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._fd: int | None = None
        self._records = 0
        self._bytes = 0
        self._dropped = 0
        self._write_errors = 0

    def start(self) -> TlogWriter:
        """Open (append) the file and start the writer thread."""
        if self._thread is not None:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        self._thread = threading.Thread(
            target=self._run, name=f"tlog:{self.path.name}", daemon=True
        )
        self._thread.start()
        return self

    def write(self, t_us: int, frame: bytes) -> bool:
        """Queue one record; False (and counted) if the buffer is full or the writer closed."""
        record = _STAMP.pack(t_us & 0xFFFFFFFFFFFFFFFF) + frame
        with self._lock:
            if self._fd is None or len(self._buffer) + len(record) > self.max_buffer_bytes:
                self._dropped += 1
                return False
            self._buffer += record
            self._records += 1
        return True

    def _flush(self) -> None:
        with self._lock:
            if not self._buffer:
                return
            data = bytes(self._buffer)
            self._buffer.clear()
        fd = self._fd
        if fd is None:
            return
        view = memoryview(data)
        try:
            while view:
                written = os.write(fd, view)
                view = view[written:]
            self._bytes += len(data)
        except OSError:
            self._write_errors += 1

    def _run(self) -> None:
        while not self._stop.wait(self.flush_period_s):
            self._flush()
        self._flush()

    def close(self, timeout_s: float = 2.0) -> None:
        """Flush everything, stop the thread (bounded), close the file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._flush()
        with self._lock:
            fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    async def aclose(self, timeout_s: float = 2.0) -> None:
        """:meth:`close` off the event loop."""
        await asyncio.to_thread(self.close, timeout_s)

    def __enter__(self) -> TlogWriter:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def stats(self) -> TlogStats:
        return TlogStats(self._records, self._bytes, self._dropped, self._write_errors)

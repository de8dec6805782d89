"""The per-frame flight log: named float64 columns in crash-safe, CRC-checked blocks.

File layout (little-endian)::

    header: b"HLFLOG01", uint32 n, n bytes of JSON {"columns": [...], "meta": {...}},
            uint32 CRC-32 of those JSON bytes
    block:  b"BLK1", uint32 rows, uint32 cols, uint32 CRC-32 of the payload,
            payload = cols x rows float64, each column contiguous

The schema (column names) is fixed when the file opens. :meth:`FrameLogWriter.write`
runs on the event loop and only appends a tuple to a bounded buffer (a full buffer drops
the row and counts it); a writer thread wakes every ``block_period_s`` (20 ms by
default), takes every buffered row as one block and hands it to the kernel, so a
SIGKILL loses at most the rows of the last period or two. The thread wakes on its
period, never per row: a wake-up per row would make it contend for the GIL with the
control loop 250 times a second (and, at a lockstep simulation's pace, far more).
:func:`read_framelog` returns every complete block as numpy columns and stops quietly at
a torn or corrupt tail.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import struct
import threading
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

MAGIC = b"HLFLOG01"
BLOCK_MAGIC = b"BLK1"
_U32 = struct.Struct("<I")
_BLOCK = struct.Struct("<4sIII")
_NAN = math.nan


def _is_number(value: object) -> bool:
    try:
        float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return True


@dataclass(frozen=True, slots=True)
class FrameLogStats:
    rows: int
    blocks: int
    dropped: int
    write_errors: int


class FrameLogWriter:
    """Columnar per-frame log writer; ``write`` never blocks the caller."""

    def __init__(
        self,
        path: Path | str,
        columns: Sequence[str],
        *,
        meta: Mapping[str, Any] | None = None,
        block_period_s: float = 0.02,
        max_block_rows: int = 1024,
        queue_rows: int = 8192,
    ) -> None:
        names = list(columns)
        if (
            not names
            or len(set(names)) != len(names)
            or not all(isinstance(c, str) and c for c in names)
        ):
            raise ValueError("frame log columns must be unique non-empty strings")
        if not 0.0 < block_period_s <= 0.1:
            raise ValueError(
                f"frame log block period must be in (0, 0.1] s, got {block_period_s!r}"
            )
        self.path = Path(path)
        self.columns = tuple(names)
        self._column_set = frozenset(names)
        self._nans = (_NAN,) * len(names)
        self.meta = dict(meta or {})
        self.block_period_s = block_period_s
        self.max_block_rows = max_block_rows
        self.queue_rows = queue_rows
        self._pending: list[tuple[float, ...]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._fd: int | None = None
        self._rows = 0
        self._blocks = 0
        self._dropped = 0
        self._write_errors = 0

    def start(self) -> FrameLogWriter:
        """Create the file, write the header, start the writer thread."""
        if self._thread is not None:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        header = json.dumps(
            {"columns": list(self.columns), "meta": self.meta}, sort_keys=True
        ).encode()
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.write(self._fd, MAGIC + _U32.pack(len(header)) + header + _U32.pack(zlib.crc32(header)))
        self._thread = threading.Thread(
            target=self._run, name=f"framelog:{self.path.name}", daemon=True
        )
        self._thread.start()
        return self

    def write(self, row: Mapping[str, float]) -> bool:
        """Queue one row (missing columns are NaN); unknown names raise ValueError."""
        if not self._column_set.issuperset(row):
            extra = row.keys() - self._column_set
            raise ValueError(f"frame log row has columns outside the schema: {sorted(extra)}")
        try:  # float(row.get(c, nan)) for each column, by map (a generator costs more per row)
            values = tuple(map(float, map(row.get, self.columns, self._nans)))
        except (TypeError, ValueError):
            bad = next(c for c in self.columns if not _is_number(row.get(c, _NAN)))
            raise ValueError(f"frame log column {bad!r}: {row[bad]!r} is not a number") from None
        with self._lock:
            if len(self._pending) >= self.queue_rows:
                self._dropped += 1
                return False
            self._pending.append(values)
        return True

    def _run(self) -> None:
        while not self._stop.wait(self.block_period_s):
            self._write_block(self._drain())
        self._write_block(self._drain())

    def _drain(self) -> list[tuple[float, ...]]:
        with self._lock:
            rows, self._pending = self._pending, []
        return rows

    def _write_block(self, rows: list[tuple[float, ...]]) -> None:
        if not rows or self._fd is None:
            return
        for start in range(0, len(rows), self.max_block_rows):
            chunk = rows[start : start + self.max_block_rows]
            table = np.asarray(chunk, dtype="<f8")
            payload = np.ascontiguousarray(table.T).tobytes()
            block = (
                _BLOCK.pack(BLOCK_MAGIC, len(chunk), len(self.columns), zlib.crc32(payload))
                + payload
            )
            try:
                view = memoryview(block)
                while view:
                    view = view[os.write(self._fd, view) :]
            except OSError:
                self._write_errors += 1
                return
            self._rows += len(chunk)
            self._blocks += 1

    def close(self, timeout_s: float = 2.0) -> None:
        """Write what is queued, stop the thread (bounded), close the file."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                return  # the thread still owns the file; it will finish its last block
        if self._fd is not None:
            self._write_block(self._drain())
            os.close(self._fd)
            self._fd = None

    async def aclose(self, timeout_s: float = 2.0) -> None:
        """:meth:`close` off the event loop (the join and the last write run in a thread)."""
        await asyncio.to_thread(self.close, timeout_s)

    def __enter__(self) -> FrameLogWriter:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def stats(self) -> FrameLogStats:
        return FrameLogStats(self._rows, self._blocks, self._dropped, self._write_errors)


@dataclass(frozen=True, slots=True)
class FrameLog:
    """What :func:`read_framelog` found: the columns of every complete block."""

    columns: dict[str, NDArray[np.float64]]
    meta: dict[str, Any]
    blocks: int
    torn_bytes: int = 0
    """Bytes after the last complete block (a torn or corrupt tail), ignored."""
    names: tuple[str, ...] = field(default=())

    @property
    def rows(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0


class FrameLogError(ValueError):
    """The file is not a frame log (bad magic or header)."""


def read_framelog(path: Path | str) -> FrameLog:
    """Every complete block of ``path`` as numpy columns; a torn tail is skipped and measured."""
    data = Path(path).read_bytes()
    if data[: len(MAGIC)] != MAGIC or len(data) < len(MAGIC) + 4:
        raise FrameLogError(f"{path} is not a homolift frame log (bad magic)")
    pos = len(MAGIC)
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    header = data[pos : pos + n]
    pos += n
    if (
        len(header) != n
        or len(data) < pos + 4
        or _U32.unpack_from(data, pos)[0] != zlib.crc32(header)
    ):
        raise FrameLogError(f"{path}: the header is torn or corrupt")
    pos += 4
    info = json.loads(header)
    names = tuple(info["columns"])
    parts: list[NDArray[np.float64]] = []
    blocks = 0
    while pos + _BLOCK.size <= len(data):
        magic, rows, cols, crc = _BLOCK.unpack_from(data, pos)
        size = rows * cols * 8
        start = pos + _BLOCK.size
        payload = data[start : start + size]
        if (
            magic != BLOCK_MAGIC
            or cols != len(names)
            or len(payload) != size
            or zlib.crc32(payload) != crc
        ):
            break
        parts.append(np.frombuffer(payload, dtype="<f8").reshape(cols, rows))
        blocks += 1
        pos = start + size
    table = np.concatenate(parts, axis=1) if parts else np.zeros((len(names), 0))
    columns = {name: table[i].astype(np.float64) for i, name in enumerate(names)}
    return FrameLog(columns, dict(info.get("meta", {})), blocks, len(data) - pos, names)

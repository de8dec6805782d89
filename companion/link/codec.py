"""pymavlink's MAVLink 2 codec, hardened for the companion, and signing keys.

:func:`make_codec` builds the generated ``MAVLink`` codec (ardupilotmega dialect, a
superset of common) with robust parsing (malformed bytes come out as ``BAD_DATA``
messages, never exceptions). Its signature check is reordered so that a forged frame
cannot advance a stream's replay timestamp: pymavlink records the timestamp before it
verifies the hash, which would let one forged frame with a huge timestamp lock out the
real sender. :func:`load_signing_key` reads a 32-byte key file (raw, or 64 hex digits)
and refuses files that anyone but the owner can read.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link.base import SigningKeyError

SIGNING_EPOCH_UNIX_S = 1420070400
"""MAVLink signing timestamps count 10 µs units since 2015-01-01 00:00 UTC."""
SIGNING_KEY_BYTES = 32
NEW_STREAM_WINDOW = 6000 * 1000
"""A new stream's timestamp may lag ours by at most one minute (pymavlink's rule)."""


class HardenedMAVLink(mavlink2.MAVLink):  # type: ignore[misc]
    """pymavlink's codec with a signature check that verifies the hash first.

    It counts ``bad_hash`` (forged or wrong-key frames) and ``replayed`` (a valid
    signature with a timestamp not newer than the stream's last one) separately.
    """

    def __init__(self, file: Any, srcSystem: int = 0, srcComponent: int = 0) -> None:
        super().__init__(file, srcSystem=srcSystem, srcComponent=srcComponent)
        self.robust_parsing = True
        self.bad_hash = 0
        self.replayed = 0

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        if key is None:
            return False
        expected = hashlib.sha256(bytes(key) + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            self.bad_hash += 1
            return False
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = int(tlow) + (int(thigh) << 32)
        stream_key = (int(msgbuf[-13]), srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream_key)
        if last is not None:
            if timestamp <= last:
                self.replayed += 1
                return False
        elif timestamp + NEW_STREAM_WINDOW < self.signing.timestamp:
            self.replayed += 1
            return False
        self.signing.stream_timestamps[stream_key] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True


def _reject_unsigned(_mav: Any, _msg_id: int) -> bool:
    return False


def make_codec(source_system: int, source_component: int) -> HardenedMAVLink:
    """A MAVLink 2 codec writing to nothing (the caller sends the packed bytes)."""
    return HardenedMAVLink(None, srcSystem=source_system, srcComponent=source_component)


def signing_timestamp_now(unix_time_s: float | None = None) -> int:
    """The current MAVLink signing timestamp (10 µs units since 2015)."""
    now = time.time() if unix_time_s is None else unix_time_s
    return int(max(now - SIGNING_EPOCH_UNIX_S, 0.0) * 100_000)


def setup_signing(
    mav: mavlink2.MAVLink,
    secret_key: bytes,
    *,
    sign_outgoing: bool = True,
    link_id: int = 0,
    initial_timestamp: int | None = None,
) -> None:
    """Turn signing on, as ``mavutil.mavfile.setup_signing`` does, with unsigned frames rejected."""
    if len(secret_key) != SIGNING_KEY_BYTES:
        raise SigningKeyError(
            f"a MAVLink signing key is {SIGNING_KEY_BYTES} bytes, got {len(secret_key)}"
        )
    mav.signing.secret_key = bytes(secret_key)
    mav.signing.sign_outgoing = sign_outgoing
    mav.signing.allow_unsigned_callback = _reject_unsigned
    mav.signing.link_id = link_id
    mav.signing.timestamp = (
        signing_timestamp_now() if initial_timestamp is None else initial_timestamp
    )


def load_signing_key(path: Path) -> bytes:
    """The 32-byte key in ``path`` (raw bytes or 64 hex digits); the file must be 0600 or stricter."""
    try:
        info = path.stat()
    except OSError as exc:
        raise SigningKeyError(f"cannot read the signing key file {path}: {exc.strerror}") from exc
    if not stat.S_ISREG(info.st_mode):
        raise SigningKeyError(f"the signing key file {path} is not a regular file")
    mode = stat.S_IMODE(info.st_mode)
    if mode & 0o077:
        raise SigningKeyError(
            f"the signing key file {path} has mode {mode:04o}: others can read it; "
            f"it must be 0600 or stricter (chmod 600 {path})"
        )
    data = path.read_bytes()
    if len(data) == SIGNING_KEY_BYTES:
        return data
    text = data.strip()
    if len(text) == 2 * SIGNING_KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningKeyError(
        f"the signing key file {path} must hold exactly {SIGNING_KEY_BYTES} raw bytes "
        f"or {2 * SIGNING_KEY_BYTES} hex digits, found {len(data)} bytes"
    )

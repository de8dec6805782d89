"""Status snapshots for the dashboard: one JSON document per datagram on a local socket.

The daemon publishes :func:`status_document` (a plain JSON object, schema
``homolift.status/1``) at ``status.rate_hz`` to ``status.address``: ``udp:HOST:PORT``
(loopback) or ``unix:PATH`` (a datagram socket the dashboard binds). Sending never
blocks and never fails the daemon: with no listener the datagram is dropped and
counted. :func:`parse_status` is the reader's side (``companion dashboard``).

Document fields (SI units; NaN is sent as null)::

    schema, t_s, phase, abort, abort_detail,
    link: {alive, autopilot, heartbeat_age_s, rx, tx, bad_data, bad_signature}
    vehicle: {armed, mode, landed_state}
    mocap: {rate_hz, age_s, frames, gaps, lost_frames, malformed, duplicates, ignored}
    loop: {p50_s, p99_s, max_s, frames, synthetic_ticks, control_errors, send_errors,
           vision, policy_faults}
    estimate: {drone_pos_ned_m, drone_vel_ned_m_s, swing_rad, swing_across_rad,
               swing_rate_rad_s, cable_length_m, cable_geometric_m, cable_dynamic_m,
               cable_valid, mass_ratio, tilt_rad}
    policy: {name, mode, u_nd, observation}
"""

from __future__ import annotations

import json
import math
import socket
from collections.abc import Mapping
from typing import Any

SCHEMA = "homolift.status/1"
MAX_DATAGRAM_BYTES = 8192


def _clean(value: Any) -> Any:
    """JSON-safe: NaN/inf as null, numpy scalars and arrays as plain numbers and lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if hasattr(value, "tolist"):
        return _clean(value.tolist())
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return str(value)


def encode_status(doc: Mapping[str, Any]) -> bytes:
    """One datagram: compact JSON with ``schema`` set."""
    body = {"schema": SCHEMA, **_clean(doc)}
    return json.dumps(body, separators=(",", ":"), allow_nan=False).encode()


def parse_status(data: bytes) -> dict[str, Any]:
    """Decode a datagram; :class:`ValueError` for anything that is not a status document."""
    try:
        doc = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"not a status document: {exc}") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ValueError(f"not a {SCHEMA} document")
    return doc


def parse_address(address: str) -> tuple[int, Any]:
    """``udp:HOST:PORT`` -> (AF_INET, (host, port)); ``unix:PATH`` -> (AF_UNIX, path)."""
    kind, _, rest = address.partition(":")
    if kind == "udp":
        host, _, port = rest.rpartition(":")
        return socket.AF_INET, (host, int(port))
    if kind == "unix" and rest:
        return socket.AF_UNIX, rest
    raise ValueError(f"status address must be udp:HOST:PORT or unix:PATH, got {address!r}")


class StatusPublisher:
    """A non-blocking datagram sender of status documents."""

    def __init__(self, address: str) -> None:
        family, self.target = parse_address(address)
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self.sent = 0
        self.dropped = 0

    def publish(self, doc: Mapping[str, Any]) -> bool:
        """Send one document; False (counted) when nobody listens or the socket is busy."""
        data = encode_status(doc)
        if len(data) > MAX_DATAGRAM_BYTES:
            self.dropped += 1
            return False
        try:
            self._sock.sendto(data, self.target)
        except OSError:
            self.dropped += 1
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        """Close the socket."""
        self._sock.close()


def _percentiles(samples: Any) -> tuple[float, float, float]:
    if not samples:
        return math.nan, math.nan, math.nan
    arr = sorted(samples)
    n = len(arr)
    return arr[n // 2], arr[min(n - 1, int(0.99 * n))], arr[-1]


def build_status(
    pipeline: Any,
    link: Any,
    mocap: Any,
    last: Any,
    latencies_s: Any,
    counters: Mapping[str, int],
    mocap_rate_hz: float,
    now_s: float,
) -> dict[str, Any]:
    """The status document from the daemon's parts (duck-typed: pipeline, link, NatNet client)."""
    sup = pipeline.supervisor
    v = link.status.value
    ls = link.stats
    ms = mocap.stats
    p50, p99, pmax = _percentiles(latencies_s)
    doc: dict[str, Any] = {
        "t_s": last.t_s if last is not None else math.nan,
        "phase": sup.phase.value,
        "abort": sup.abort.value if sup.abort is not None else "",
        "abort_message": sup.abort.message if sup.abort is not None else "",
        "abort_detail": sup.abort_detail,
        "link": {
            "alive": link.is_link_alive(),
            "autopilot": v.autopilot.value if v is not None else "unknown",
            "heartbeat_age_s": (now_s - v.last_heartbeat_s) if v is not None else math.nan,
            "rx": ls.rx,
            "tx": ls.tx,
            "bad_data": ls.bad_data,
            "bad_signature": ls.bad_signature,
        },
        "vehicle": {
            "armed": bool(v.is_armed) if v is not None else None,
            "mode": v.mode.value if v is not None else "unknown",
            "landed_state": v.landed_state.name.lower() if v is not None else "undefined",
        },
        "mocap": {
            "rate_hz": mocap_rate_hz,
            "age_s": mocap.latest.age_s(now_s),
            "frames": ms.frames,
            "gaps": ms.gaps,
            "lost_frames": ms.lost_frames,
            "malformed": ms.malformed,
            "duplicates": ms.duplicates,
            "ignored": ms.ignored,
        },
        "loop": {"p50_s": p50, "p99_s": p99, "max_s": pmax, **dict(counters)},
        "policy": {"name": pipeline.runner.manifest.name, "mode": pipeline.cfg.policy.mode.value},
    }
    if last is not None:
        e = last.estimate
        doc["estimate"] = {
            "drone_pos_ned_m": e.drone_pos_ned_m, "drone_vel_ned_m_s": e.drone_vel_ned_m_s,
            "swing_rad": e.swing_rad[0], "swing_across_rad": e.swing_rad[1],
            "swing_rate_rad_s": e.swing_rate_rad_s[0], "cable_length_m": e.cable_length_m,
            "cable_geometric_m": e.cable_length_geometric_m, "cable_dynamic_m": e.cable_length_dynamic_m,
            "cable_geometric_valid": e.cable_geometric_valid, "cable_dynamic_valid": e.cable_dynamic_valid,
            "cable_valid": e.cable_length_valid, "mass_ratio": e.mass_ratio, "tilt_rad": e.tilt_rad,
        }  # fmt: skip
        if last.policy is not None:
            doc["policy"].update(u_nd=last.policy.u_nd, observation=last.policy.observation)
    return doc

"""Fuzz targets for every parser that takes bytes from outside, and the long run as a command.

Each :class:`Target` feeds one input (bytes) through a real receive path or
loader and classifies it from the component's own counters or errors:

* ``accepted``: a message, frame or configuration came out;
* ``rejected``: the component counted the rejection (``bad_data``, ``rx.garbage``,
  ``malformed`` ...) or raised its clear error (``ConfigError``, ``SpecError`` ...);
* ``uncounted``: neither (the property tests require 0 where the component claims
  to count everything);

anything else raised is a crash and propagates. Targets: the companion's MAVLink
datagram protocol (unsigned and signed), the mock's MAVLink endpoint with its
command handlers, the companion's NatNet client, the companion configuration,
campaign files (``flights/*.yaml``), vehicle files and policy manifests (YAML
files, through their loaders). :func:`strategies` gives each target's hypothesis
strategy: random bytes, and valid seeds (real frames, the shipped YAML files)
mutated by byte flips and truncation, or (YAML) by replacing one value of the
parsed document. ``python -m flights.fuzz --examples N`` runs hypothesis on every
target and prints one JSON object: inputs tried, accepted, rejected and
uncounted per parser.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from datetime import timedelta
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

REPO = Path(__file__).resolve().parents[1]
KEY = bytes(range(32))
ACCEPTED, REJECTED, UNCOUNTED = "accepted", "rejected", "uncounted"


@dataclass
class Tally:
    """Inputs of one target by outcome."""

    tried: int = 0
    accepted: int = 0
    rejected: int = 0
    uncounted: int = 0

    def add(self, outcome: str) -> None:
        self.tried += 1
        setattr(self, outcome, getattr(self, outcome) + 1)


@dataclass
class Target:
    """A named receive path: ``feed(data) -> outcome``; ``seeds`` are valid inputs."""

    name: str
    feed: Callable[[bytes], str]
    seeds: list[bytes]
    yaml_seeds: bool = False
    subject: Any = None
    """The object under test (for a property test's own checks)."""


# ---------------------------------------------------------------------- MAVLink


def _mav_seeds(signed: bool) -> list[bytes]:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    if signed:
        mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.timestamp = KEY, True, 2**40
    msgs = [
        mav.heartbeat_encode(2, 12, 129, 0, 4),
        mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
        mav.command_int_encode(1, 1, 0, 176, 0, 0, 1, 6, 0, 0, 0, 0, 0),
        mav.set_position_target_local_ned_encode(10, 1, 1, 1, 0, 1.0, 0.0, -1.0, 0, 0, 0, 0, 0, 0, 0, 0),
        mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 1.0, 9),
        mav.statustext_encode(4, b"hello"),
        mav.vision_position_estimate_encode(1000, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0),
        mav.local_position_ned_encode(10, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0),
    ]
    out = []
    for m in msgs:
        out.append(bytes(m.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    out.append(out[0] + out[3])  # two frames in one datagram
    return out


def companion_mavlink(signed: bool) -> Target:
    """The companion link's datagram protocol (pymavlink codec, signing as configured)."""
    from companion.link.codec import make_codec, setup_signing
    from companion.link.transport import MavlinkDatagramProtocol

    mav = make_codec(1, 191)
    if signed:
        setup_signing(mav, KEY, initial_timestamp=1000)
    proto = MavlinkDatagramProtocol(mav, lambda _msg, _addr: None)

    def counts() -> tuple[int, int]:
        c = proto.counters
        return c.rx, c.bad_data + sum(proto.signature_counts()) + c.handler_errors

    def feed(data: bytes) -> str:
        rx0, bad0 = counts()
        proto.datagram_received(data, ("127.0.0.1", 9))
        rx1, bad1 = counts()
        return REJECTED if bad1 > bad0 else ACCEPTED if rx1 > rx0 else UNCOUNTED

    return Target(f"companion_mavlink{'_signed' if signed else ''}", feed, _mav_seeds(signed))


def mock_mavlink(signed: bool) -> Target:
    """The mock vehicle's MAVLink endpoint, dispatching to its real handlers (vehicle not started)."""
    from sitl_mock.clock import ClockConfig, ClockMode
    from sitl_mock.faults import LinkFaultInjector
    from sitl_mock.mavlink_io import MavlinkConfig, MavlinkEndpoint
    from sitl_mock.mocap_link import MocapLinkConfig
    from sitl_mock.vehicle import MockVehicle, VehicleOptions

    cfg = MavlinkConfig(bind_port=0, target_port=None, signing_key=KEY if signed else None)
    v = MockVehicle(VehicleOptions(mavlink=cfg, mocap=MocapLinkConfig(enabled=False),
                                   clock=ClockConfig(mode=ClockMode.STEPPED)))  # fmt: skip
    ep = MavlinkEndpoint(cfg, v.server.handle, v.events, LinkFaultInjector(np.random.default_rng(0)), lambda: 0.0)
    c = v.events.counters
    bad_names = ("rx.garbage", "rx.bad_signature", "rx.handler_error")

    def feed(data: bytes) -> str:
        rx0, bad0 = c["rx.messages"] + c["rx.own_echo"], sum(c[n] for n in bad_names)
        ep.datagram_received(data, ("127.0.0.1", 9))
        if c["rx.handler_error"]:
            raise AssertionError(f"a mock handler raised on {data.hex()}")
        rx1, bad1 = c["rx.messages"] + c["rx.own_echo"], sum(c[n] for n in bad_names)
        return REJECTED if bad1 > bad0 else ACCEPTED if rx1 > rx0 else UNCOUNTED

    seeds = _mav_seeds(signed)
    return Target(f"mock_mavlink{'_signed' if signed else ''}", feed, seeds)


# ---------------------------------------------------------------------- NatNet


def _natnet_seeds() -> list[bytes]:
    from sitl_mock import natnet as server
    from sitl_mock.physics import SlungLoadPhysics
    from sitl_mock.vehicle_config import VehicleConfig

    cfg = VehicleConfig.default()
    rng = np.random.default_rng(0)
    drone, load = server.poses_from_state(SlungLoadPhysics(cfg, rng).state)
    srv = server.NatNetServer(cfg, rng)
    frames = [srv.source.packet(k, 0.004 * k, drone, load) for k in (1, 2)]
    info = server.encode_server_info(srv.server_info())
    return [p for p in frames if p is not None] + [info, server.encode_model_def(srv.source.descriptions)]


def companion_natnet() -> Target:
    """The companion's NatNet client receive path (NatNet 4.1 layout, no sockets)."""
    from companion.mocap.natnet import NatNetClient, NatNetClientConfig

    client = NatNetClient(NatNetClientConfig(natnet_version=(4, 1), require_server=False), time.monotonic)

    def feed(data: bytes) -> str:
        s0, info0, defs0 = client.stats, client.server_info, client.model_defs
        client._on_datagram(data, ("127.0.0.1", 9))  # the data/command sockets' handler
        s1 = client.stats
        if s1.malformed > s0.malformed or s1.duplicates > s0.duplicates or s1.ignored > s0.ignored:
            return REJECTED
        if s1.frames > s0.frames or client.server_info is not info0 or client.model_defs is not defs0:
            return ACCEPTED
        return UNCOUNTED

    return Target("companion_natnet", feed, _natnet_seeds(), subject=client)


# ---------------------------------------------------------------------- YAML files


def _file_target(name: str, load: Callable[[Path], Any], error: type[Exception], seed_paths: list[Path],
                 file_name: str = "input.yaml") -> Target:  # fmt: skip
    tmp = Path(tempfile.mkdtemp(prefix=f"homolift-fuzz-{name}-"))
    path = tmp / file_name

    def feed(data: bytes) -> str:
        path.write_bytes(data)
        try:
            load(path if file_name != "manifest.yaml" else tmp)
        except error:
            return REJECTED
        return ACCEPTED

    return Target(name, feed, [p.read_bytes() for p in seed_paths], yaml_seeds=True)


def yaml_targets() -> list[Target]:
    """Companion configuration, campaign, fault campaign, vehicle file and policy manifest loaders."""
    from companion.config import ConfigError, load_config
    from flights.spec import SpecError, load_campaign
    from policies.artifacts import ManifestError, load_manifest
    from sitl_mock.vehicle_config import VehicleConfig, VehicleConfigError

    vehicle_seed = Path(tempfile.mkdtemp(prefix="homolift-fuzz-seed-")) / "qdrone.yaml"
    vehicle_seed.write_text(yaml.safe_dump(VehicleConfig.default().to_mapping()))
    manifests = sorted((REPO / "policies" / "zoo").glob("*/manifest.yaml"))
    return [
        _file_target("companion_config", load_config, ConfigError, [REPO / "companion" / "companion.example.yaml"]),
        _file_target("campaign_file", load_campaign, SpecError,
                     [*sorted((REPO / "flights").glob("*smoke*.yaml")), REPO / "flights" / "faults.yaml"]),
        _file_target("vehicle_file", VehicleConfig.from_yaml, VehicleConfigError, [vehicle_seed]),
        _file_target("policy_manifest", load_manifest, ManifestError, manifests, file_name="manifest.yaml"),
    ]  # fmt: skip


def all_targets() -> list[Target]:
    """Every target, in the report's order."""
    return [companion_mavlink(False), companion_mavlink(True), mock_mavlink(False), mock_mavlink(True),
            companion_natnet(), *yaml_targets()]  # fmt: skip


# ---------------------------------------------------------------------- strategies

_values = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**40), 2**40), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.lists(st.floats(-10, 10), max_size=4), st.dictionaries(st.text(max_size=6), st.integers(), max_size=2),
)  # fmt: skip


def _leaves(doc: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if isinstance(doc, dict):
        return [path] + [p for k, v in doc.items() for p in _leaves(v, (*path, k))]
    if isinstance(doc, list):
        return [path] + [p for i, v in enumerate(doc) for p in _leaves(v, (*path, i))]
    return [path]


def _replace(doc: Any, path: tuple[Any, ...], value: Any, delete: bool) -> Any:
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(doc, dict):
        out = dict(doc)
        if delete and not rest:
            out.pop(head, None)
        else:
            out[head] = _replace(doc[head], rest, value, delete)
        return out
    out_l = list(doc)
    out_l[head] = _replace(doc[head], rest, value, delete)
    return out_l


def _yaml_mutation(seeds: list[bytes]) -> st.SearchStrategy[bytes]:
    docs = [yaml.safe_load(s) for s in seeds]

    @st.composite
    def build(draw: Any) -> bytes:
        doc = draw(st.sampled_from(docs))
        leaves = _leaves(doc)
        path = leaves[draw(st.integers(0, len(leaves) - 1))]
        out = _replace(doc, path, draw(_values), draw(st.booleans()))
        return yaml.safe_dump(out, allow_unicode=True).encode()

    return build()


def _byte_mutation(seeds: list[bytes]) -> st.SearchStrategy[bytes]:
    @st.composite
    def build(draw: Any) -> bytes:
        buf = bytearray(draw(st.sampled_from(seeds)))
        for i, x in draw(st.lists(st.tuples(st.integers(0, 10**6), st.integers(1, 255)), max_size=6)):
            buf[i % len(buf)] ^= x
        cut = draw(st.integers(0, 40))
        return bytes(buf[: max(1, len(buf) - cut)] if draw(st.booleans()) else buf)

    return build()


SELF_REFERENCE = b"schema_version: 1\na: &a [*a]\nb: &b {k: *b}\n"
"""A YAML document whose values contain themselves (an alias cycle)."""


def strategies(t: Target) -> st.SearchStrategy[bytes]:
    """Random bytes, byte-mutated seeds and (YAML) value-mutated documents."""
    parts = [st.binary(min_size=1, max_size=400), _byte_mutation(t.seeds)]
    if t.yaml_seeds:
        parts += [_yaml_mutation(t.seeds), st.just(SELF_REFERENCE)]
    return st.one_of(*parts)


def run_target(t: Target, examples: int, deadline_s: float = 2.0) -> Tally:
    """Hypothesis over one target: ``examples`` inputs, each bounded by ``deadline_s`` (a hang fails)."""
    tally = Tally()

    @settings(max_examples=examples, deadline=timedelta(seconds=deadline_s), database=None,
              phases=[Phase.generate], suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(data=strategies(t))
    def one(data: bytes) -> None:
        tally.add(t.feed(data))

    one()
    return tally


def main(argv: list[str] | None = None) -> int:
    """``python -m flights.fuzz [--examples N] [--only NAME]``: one JSON object on stdout."""
    import logging

    p = argparse.ArgumentParser(prog="python -m flights.fuzz", description=__doc__.splitlines()[0])
    p.add_argument("--examples", type=int, default=20_000, help="inputs per parser (default 20000)")
    p.add_argument("--only", default=None, help="only the targets whose name contains this")
    args = p.parse_args(argv)
    logging.disable(logging.CRITICAL)  # the receive paths log every rejection at debug/warning
    t0 = time.perf_counter()
    out: dict[str, Any] = {"examples_per_parser": args.examples, "parsers": {}}
    for t in all_targets():
        if args.only and args.only not in t.name:
            continue
        s = time.perf_counter()
        try:
            row: dict[str, Any] = asdict(run_target(t, args.examples))
        except Exception as exc:  # hypothesis re-raises the shrunk failing input: report it, go on
            row = {"crash": f"{type(exc).__name__}: {exc}"[:2000]}
        out["parsers"][t.name] = {**row, "wall_s": round(time.perf_counter() - s, 2)}
    rows = [v for v in out["parsers"].values() if "crash" not in v]
    out["total"] = {k: sum(v[k] for v in rows) for k in ("tried", "accepted", "rejected", "uncounted")}
    out["crashes"] = sum("crash" in v for v in out["parsers"].values())
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out))
    return 1 if out["crashes"] else 0


if __name__ == "__main__":
    sys.exit(main())

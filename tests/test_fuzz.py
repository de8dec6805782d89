"""Hypothesis on every parser that takes bytes from outside (the targets of :mod:`flights.fuzz`).

The companion's and the mock's MAVLink receive paths (unsigned and signed), the
companion's NatNet client, and the YAML loaders of the companion configuration,
campaign files, vehicle files and policy manifests: random bytes, mutated valid
frames and files, and value-mutated YAML documents never raise anything but the
parser's own clear error, and every input is either accepted or its rejection
counted. The NatNet client counts its two quiet drops in its own stats (a repeated
frame number: ``duplicates``, a message id it does not handle: ``ignored``), which the
fuzz target's tally does not read: the NatNet test checks those counters itself.
``python -m flights.fuzz`` is the long run.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, Phase, given, settings

from companion.mocap import natnet_protocol as wire
from flights.fuzz import (
    ACCEPTED,
    REJECTED,
    UNCOUNTED,
    Target,
    all_targets,
    companion_natnet,
    run_target,
    strategies,
)

pytestmark = pytest.mark.timeout(120)
EXAMPLES = 150
_TARGETS = {t.name: t for t in all_targets()}
_HANDLED = (wire.NAT_FRAMEOFDATA, wire.NAT_SERVERINFO, wire.NAT_MODELDEF)


@pytest.fixture(autouse=True)
def _quiet() -> Iterator[None]:
    logging.disable(logging.WARNING)  # every rejection is logged; thousands of lines otherwise
    yield
    logging.disable(logging.NOTSET)


@pytest.mark.parametrize("name", [n for n in _TARGETS if n != "companion_natnet"])
def test_every_input_accepted_or_counted(name: str) -> None:
    t: Target = _TARGETS[name]
    tally = run_target(t, EXAMPLES, deadline_s=60.0)  # a crash raises here, with the shrunk input
    assert tally.tried >= EXAMPLES // 2
    assert tally.uncounted == 0, tally
    assert tally.rejected > 0  # the strategies do reach the rejection paths ...
    assert tally.accepted + tally.rejected == tally.tried


@pytest.fixture(scope="module")
def fresh_targets() -> dict[str, Target]:
    """Targets that have seen no input yet (a signed seed seen twice is a replay)."""
    return {t.name: t for t in all_targets()}


@pytest.mark.parametrize("name", list(_TARGETS))
def test_valid_seeds_are_accepted(name: str, fresh_targets: dict[str, Target]) -> None:
    t = fresh_targets[name]
    outcomes = [t.feed(s) for s in t.seeds]
    if name.startswith(("companion_mavlink", "mock_mavlink")):
        # ... and the valid frames get through (a repeated signed seed is a replay, refused)
        assert outcomes[0] == ACCEPTED
    elif name != "companion_natnet":
        assert set(outcomes) == {ACCEPTED}, outcomes


_natnet = companion_natnet()


@settings(max_examples=300, deadline=None, database=None, phases=[Phase.generate],
          suppress_health_check=list(HealthCheck))  # fmt: skip
@given(data=strategies(_natnet))
def test_natnet_client_counts_every_input(data: bytes) -> None:
    last = _natnet.subject._last_frame_number
    before = _natnet.subject.stats
    outcome = _natnet.feed(data)
    assert outcome in (ACCEPTED, REJECTED, UNCOUNTED)
    if outcome != UNCOUNTED:
        return
    after = _natnet.subject.stats
    message_id, payload = wire.split_message(data)  # a malformed envelope would have been counted
    if message_id in _HANDLED:
        assert message_id == wire.NAT_FRAMEOFDATA
        assert wire.parse_frame(payload, (4, 1)).frame_number == last  # a duplicate ...
        assert (after.duplicates, after.ignored) == (before.duplicates + 1, before.ignored)
    else:  # ... or an id the client does not handle
        assert (after.duplicates, after.ignored) == (before.duplicates, before.ignored + 1)

"""The mock vehicle's event log and counters: what a test asserts on.

Every mode change (with the simulation time and the cause), failsafe (with its
reason), refused command, rejected or garbage packet and injected fault lands
here, so a test can ask "did the offboard-loss failsafe fire, when, and what
did it do?" without scraping STATUSTEXT. The log is bounded (oldest entries
dropped, counted); counters are never dropped.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass
from enum import Enum


class EventKind(Enum):
    """What an event log entry records."""

    MODE = "mode"
    ARM = "arm"
    DISARM = "disarm"
    FAILSAFE = "failsafe"
    GEOFENCE = "geofence"
    COMMAND = "command"
    DENIED = "denied"
    PARAM = "param"
    FAULT = "fault"
    LINK = "link"


@dataclass(frozen=True, slots=True)
class Event:
    """One entry: simulation time [s], kind, a short machine-readable tag and a text."""

    t_s: float
    kind: EventKind
    tag: str
    text: str


class EventLog:
    """A bounded list of events plus unbounded named counters."""

    def __init__(self, max_events: int = 10_000) -> None:
        self._events: deque[Event] = deque(maxlen=max_events)
        self.counters: Counter[str] = Counter()

    def add(self, t_s: float, kind: EventKind, tag: str, text: str = "") -> Event:
        """Append an event (and count it under ``"<kind>.<tag>"``)."""
        if len(self._events) == self._events.maxlen:
            self.counters["log.dropped"] += 1
        event = Event(t_s, kind, tag, text)
        self._events.append(event)
        self.counters[f"{kind.value}.{tag}"] += 1
        return event

    def count(self, name: str, n: int = 1) -> None:
        """Increment a named counter (e.g. ``"rx.garbage"``)."""
        self.counters[name] += n

    @property
    def events(self) -> tuple[Event, ...]:
        """A snapshot of the retained events, oldest first."""
        return tuple(self._events)

    def of_kind(self, kind: EventKind) -> list[Event]:
        """The retained events of one kind, oldest first."""
        return [e for e in self._events if e.kind == kind]

    def first(self, kind: EventKind, tag: str | None = None) -> Event | None:
        """The oldest retained event of a kind (and tag), or None."""
        for e in self._events:
            if e.kind == kind and (tag is None or e.tag == tag):
                return e
        return None

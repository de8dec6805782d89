"""The dashboard renders a fixed snapshot; status documents map onto rows safely."""

from __future__ import annotations

import io
import math

from rich.console import Console

from companion.dashboard import (
    DashboardSnapshot,
    VehicleRow,
    render,
    results_rows,
    vehicle_from_status,
)

STATUS = {
    "schema": "homolift.status/1",
    "t_s": 12.5,
    "phase": "swing",
    "abort": "",
    "link": {"alive": True, "autopilot": "px4", "heartbeat_age_s": 0.2},
    "vehicle": {"armed": True, "mode": "offboard"},
    "mocap": {"rate_hz": 250.0, "age_s": 0.0021},
    "loop": {"p50_s": 0.0001, "p99_s": 0.00031},
    "estimate": {"swing_rad": -0.5, "cable_geometric_m": 0.7502, "cable_dynamic_m": 0.748},
}


def _text(snapshot: DashboardSnapshot) -> str:
    buf = io.StringIO()
    Console(file=buf, width=200, color_system=None).print(render(snapshot))
    return buf.getvalue()


def test_render_fixed_snapshot():
    row = vehicle_from_status("trial 3", STATUS)
    snap = DashboardSnapshot(
        title="companion fly paper_first_swing.yaml",
        vehicles=(row, VehicleRow("trial 4", link="lost 3.2 s", phase="hold", abort="mocap_stale")),
        results=results_rows([("paper_first_swing", 3, 25, [0.01, 0.02, 0.07], 0.05)]),
        messages=("trial 2 landed",),
    )
    text = _text(snap)
    for needle in (
        "trial 3",
        "px4 ok",
        "offboard",
        "ARMED",
        "250 Hz",
        "2.1 ms",
        "0.31 ms",
        "0.750 m",
        "0.748 m",
        "-28.6°",
        "swing",
        "12.5 s",
        "lost 3.2 s",
        "hold (mocap_stale)",
        "3/25",
        "67 % (2/3)",
        "trial 2 landed",
    ):
        assert needle in text, needle
    rmse = math.sqrt((0.01**2 + 0.02**2 + 0.07**2) / 3)
    assert f"{100 * rmse:.2f} cm" in text


def test_malformed_status_shows_dashes_and_never_raises():
    for bad in (
        {},
        {"link": 3, "vehicle": [], "mocap": {"rate_hz": "fast"}, "estimate": None},
        {"phase": None, "t_s": True, "abort": "link_lost"},
    ):
        row = vehicle_from_status("x", bad)
        assert math.isnan(row.mocap_rate_hz) and row.armed is None
        _text(DashboardSnapshot("t", (row,)))
    assert (
        vehicle_from_status("x", {"link": {"alive": False, "heartbeat_age_s": 4.0}}).link
        == "lost 4.0 s"
    )


def test_dashboard_command_shows_a_published_status(tmp_path, capsys, monkeypatch):
    """The command binds a unix socket, the daemon's publisher sends to it, the row shows."""
    import socket
    import threading

    from companion.cli import main
    from companion.status import StatusPublisher

    monkeypatch.setenv("COLUMNS", "220")
    path = tmp_path / "status.sock"
    result: list[int] = []
    t = threading.Thread(target=lambda: result.append(main(
        ["dashboard", "--address", f"unix:{path}", "--count", "1", "--timeout", "20"])))
    t.start()
    pub = None
    for _ in range(200):  # bounded: until the command has bound its socket
        if path.exists():
            pub = StatusPublisher(f"unix:{path}")
            break
        t.join(0.05)
    assert pub is not None
    garbage = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    garbage.sendto(b"\x00garbage", str(path))  # not a status document: counted, ignored
    garbage.close()
    for _ in range(100):
        if not t.is_alive():
            break
        pub.publish({**STATUS, "phase": "settle"})
        t.join(0.1)
    pub.close()
    assert result == [0]
    out = capsys.readouterr().out
    assert "settle" in out and "1 documents, 1 ignored" in out


def test_an_estimate_the_daemon_calls_invalid_shows_a_dash():
    """The dynamic length before the swing excited it (the RLS prior, e.g. 50 m) is not shown."""
    status = {**STATUS, "estimate": {**STATUS["estimate"], "cable_dynamic_m": 50.0,
                                     "cable_dynamic_valid": False, "cable_geometric_valid": True}}
    row = vehicle_from_status("qdrone", status)
    assert row.cable_measured_m == 0.7502 and math.isnan(row.cable_estimated_m)
    assert "50.000" not in _text(DashboardSnapshot("t", (row,)))

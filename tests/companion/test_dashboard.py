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
    for needle in ("trial 3", "px4 ok", "offboard", "ARMED", "250 Hz", "2.1 ms", "0.31 ms",
                   "0.750 m", "0.748 m", "-28.6°", "swing", "12.5 s", "lost 3.2 s",
                   "hold (mocap_stale)", "3/25", "67 % (2/3)", "trial 2 landed"):
        assert needle in text, needle
    rmse = math.sqrt((0.01**2 + 0.02**2 + 0.07**2) / 3)
    assert f"{100 * rmse:.2f} cm" in text


def test_malformed_status_shows_dashes_and_never_raises():
    for bad in ({}, {"link": 3, "vehicle": [], "mocap": {"rate_hz": "fast"}, "estimate": None},
                {"phase": None, "t_s": True, "abort": "link_lost"}):
        row = vehicle_from_status("x", bad)
        assert math.isnan(row.mocap_rate_hz) and row.armed is None
        _text(DashboardSnapshot("t", (row,)))
    assert vehicle_from_status("x", {"link": {"alive": False, "heartbeat_age_s": 4.0}}).link == "lost 4.0 s"

"""Results JSON, comparison table and report folder, from synthetic trials."""

from __future__ import annotations

import io
import json
import math

import numpy as np
from rich.console import Console

from flights.report import write_report
from flights.results import (
    CampaignResult,
    TrialResult,
    TrialSeries,
    campaign_json,
    comparison_table,
    markdown_table,
)


def _trial(i, l, err, name="c"):
    t = np.linspace(0, 3 * math.sqrt(l / 9.81) * 5, 200)
    tau = t * math.sqrt(9.81 / l)
    phi = math.radians(45) * np.sin(tau / 2)
    series = TrialSeries(
        t_s=t, drone_along_m=l * 1.5 * np.tanh(tau / 3), load_along_m=l * (1.5 * np.tanh(tau / 3) + np.sin(phi)),
        load_down_m=l * np.cos(phi), phi_rad=phi, u_nd=0.3 * np.cos(tau),
    )
    return TrialResult(name, i, 100 + i, l, 0.062, "slung_load_accel", err, err <= 0.05, 45.0, l + 1e-3, "landed",
                       {"swing": 10.0}, 1.0, series)


def _campaigns():
    a = CampaignResult("homogeneous", "slung_load_accel", 0.05,
                       tuple(_trial(i, l, 0.01 * (i + 1)) for i, l in enumerate([0.5, 0.75, 1.0, 0.5])), 4.0)
    b = CampaignResult("plain", "slung_load_plain", 0.05,
                       tuple(_trial(i, l, 0.2, "plain") for i, l in enumerate([0.5, 0.75, 1.0])), 3.0)
    return [a, b]


def test_json_has_trials_and_summaries():
    doc = campaign_json(_campaigns())
    c = doc["campaigns"][0]
    assert c["overall"]["trials"] == 4 and c["overall"]["successes"] == 4
    assert c["overall"]["rmse_m"] == np.sqrt(np.mean(np.square([0.01, 0.02, 0.03, 0.04])))
    assert set(c["per_cable_m"]) == {"0.5", "0.75", "1"}
    assert "series" not in c["trials"][0]
    json.dumps(doc)  # serializable
    assert doc["campaigns"][1]["overall"]["success_rate"] == 0.0


def test_tables_render():
    buf = io.StringIO()
    Console(file=buf, width=160).print(comparison_table(_campaigns()))
    text = buf.getvalue()
    assert "homogeneous" in text and "100 % (4/4)" in text and "0 % (0/3)" in text
    md = markdown_table(_campaigns())
    assert md.count("\n") == 3 and "l = 0.75 m" in md


def test_report_folder(tmp_path):
    md = write_report(_campaigns(), tmp_path / "rep", "companion fly x.yaml --sim")
    text = md.read_text()
    assert "companion fly x.yaml --sim" in text
    for name in ("homogeneous_scaled.png", "homogeneous_path.png", "plain_path.png"):
        assert (tmp_path / "rep" / name).stat().st_size > 5000
        assert f"({name})" in text

"""Campaign metrics and the trial-file schema."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from flights.metrics import first_swing, forward_swing_angle, group_by, summarize, target_point
from flights.spec import SpecError, load_campaign, parse_campaign


def _swing(l=0.5, amp=0.7853981633974483, n=2000):
    t = np.linspace(0.0, 4.0, n)
    w = math.sqrt(9.81 / l)
    phi = amp * np.sin(w * t)  # first forward peak at t = pi/(2w)
    drone = np.zeros((n, 3))
    load = np.stack([l * np.sin(phi), np.zeros(n), l * np.cos(phi)], 1)
    return t, drone, load, w


def test_forward_angle_sign_and_first_swing_peak():
    t, drone, load, w = _swing()
    phi = forward_swing_angle(drone, load, np.array([1.0, 0.0]))
    assert phi[np.argmin(np.abs(t - math.pi / (2 * w)))] == pytest.approx(math.radians(45), abs=1e-3)
    assert forward_swing_angle(drone, load, np.array([-1.0, 0.0]))[10] < 0
    tgt = np.array([0.5 * math.sin(math.radians(45)), 0.0, 0.5 * math.cos(math.radians(45))])
    fs = first_swing(t, drone, load, tgt, np.array([1.0, 0.0]), 0.0, 4.0, 0.5, math.radians(45))
    assert fs.error_m < 1e-3
    assert fs.t_closest_s == pytest.approx(math.pi / (2 * w), abs=0.01)
    assert fs.peak_angle_rad == pytest.approx(math.radians(45), abs=1e-3)
    # the window closes a quarter period after the first peak: later swings do not count
    assert fs.window_s[1] == pytest.approx(math.pi / w, abs=0.01)


def test_later_swing_does_not_rescue_a_missed_first_swing():
    t, drone, load, w = _swing(amp=math.radians(30))
    load2 = load.copy()
    later = t > 2.5 * math.pi / w
    tgt = np.array([0.5 * math.sin(math.radians(45)), 0.0, 0.5 * math.cos(math.radians(45))])
    load2[later] = tgt  # the load sits on the target only long after its first swing
    fs = first_swing(t, drone, load2, tgt, np.array([1.0, 0.0]), 0.0, 4.0, 0.5, math.radians(45))
    assert fs.error_m > 0.05


def test_summary_rmse_and_groups():
    s = summarize([0.01, 0.02, 0.06], 0.05)
    assert (s.n, s.successes) == (3, 2)
    assert s.rmse_m == pytest.approx(math.sqrt((1e-4 + 4e-4 + 36e-4) / 3))
    assert s.success_rate == pytest.approx(2 / 3)
    bad = summarize([0.01, float("nan")], 0.05)
    assert bad.successes == 1 and math.isinf(bad.rmse_m)
    g = group_by([0.75, 0.5, 0.75], [0.01, 0.02, 0.03], 0.05)
    assert list(g) == [0.5, 0.75] and g[0.75].n == 2


def test_target_point_scales_with_cable_length():
    a = math.radians(45)
    for l in (0.5, 1.0):
        p = target_point(np.zeros(3), np.array([0.0, 2.0]), l, 1.5, a)
        np.testing.assert_allclose(p, [0.0, l * (1.5 + math.sin(a)), l * math.cos(a)])


GOOD = {
    "schema_version": 1,
    "name": "t",
    "policy": "slung_load_accel",
    "cables_m": [0.5, 0.75, 1.0],
    "trials": 5,
    "seed": 7,
    "target": {"swing_angle_deg": 45, "tolerance_m": 0.05},
    "faults": [{"kind": "mocap_dropout", "at_phase": "swing", "duration_s": 0.1}],
}


def test_parse_and_layout(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(GOOD))
    c = load_campaign(p)
    assert [x[1] for x in c.trial_layout()] == [0.5, 0.75, 1.0, 0.5, 0.75]
    assert [x[3] for x in c.trial_layout()] == [7, 8, 9, 10, 11]
    assert c.faults[0].kind == "mocap_dropout"


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"colour": "red"}, "unknown key"),
        ({"cables_m": []}, "cables_m"),
        ({"cables_m": [0.5, -1]}, r"cables_m\[1\]"),
        ({"trials": 2.5}, "trials"),
        ({"target": {"tolerance": 1}}, "target: unknown key"),
        ({"target": {"swing_angle_deg": float("nan")}}, "target.swing_angle_deg"),
        ({"setpoint_mode": "velocity"}, "setpoint_mode"),
        ({"faults": [{"kind": "gremlins", "at_s": 1}]}, r"faults\[0\].kind"),
        ({"faults": [{"kind": "link_loss"}]}, "exactly one of"),
        ({"schema_version": 9}, "schema_version"),
    ],
)
def test_errors_name_the_key(patch, message):
    with pytest.raises(SpecError, match=message):
        parse_campaign({**GOOD, **patch})


def test_missing_required_and_bad_files(tmp_path):
    with pytest.raises(SpecError, match="policy: missing"):
        parse_campaign({k: v for k, v in GOOD.items() if k != "policy"})
    with pytest.raises(SpecError, match="cannot read"):
        load_campaign(tmp_path / "nope.yaml")
    (tmp_path / "b.yaml").write_text("a: [1, 2")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_campaign(tmp_path / "b.yaml")
    with pytest.raises(SpecError, match="expected a mapping"):
        parse_campaign([1, 2])


def test_shipped_campaign_files_load():
    from pathlib import Path

    files = sorted((Path(__file__).parents[2] / "flights").glob("*.yaml"))
    assert len(files) >= 6
    specs = {load_campaign(f).name: load_campaign(f) for f in files}
    paper = specs["paper_first_swing"]
    assert paper.trials == 25 and paper.cables_m == (0.5, 0.75, 1.0)
    assert paper.load_masses_kg == (0.062,) and paper.mocap_noise_m == 0.0005
    assert min(specs["cable_sweep"].cables_m) == 0.3 and max(specs["cable_sweep"].cables_m) == 2.0
    assert specs["load_mass"].load_masses_kg == (0.03, 0.062, 0.15, 0.3)
    assert specs["baseline_plain"].policy == "slung_load_plain"
    assert specs["baseline_dr"].policy == "slung_load_dr"


def test_success_flags_override_the_tolerance():
    """A trial whose load came close but whose mission ended in a hold is not a success."""
    s = summarize([0.01, 0.02], 0.05, [True, False])
    assert s.successes == 1 and s.rmse_m > 0
    g = group_by([0.5, 0.5, 1.0], [0.01, 0.02, 0.2], 0.05, [True, False, False])
    assert (g[0.5].successes, g[1.0].successes) == (1, 0)
    with pytest.raises(ValueError, match="flags"):
        summarize([0.01], 0.05, [True, False])

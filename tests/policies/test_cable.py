"""Cable length from motion capture: geometric and dynamic estimators, their simulated targets."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from policies import models as M
from policies.cable import (
    CableEstimate,
    DynamicCableConfig,
    DynamicCableEstimator,
    GeometricCableConfig,
    GeometricCableEstimator,
    attachment_point_ned,
    planar_swing_regression,
    quat_to_rotmat,
    slung_swing_regression,
)
from policies.cable_sim import CableSwingConfig, run_cable_experiment

HOVER_Q = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def swing_with_marker_offset():
    """0.5 m cable, 0.5 mm mocap noise, markers 3 cm above the load's centre."""
    cfg = CableSwingConfig(length_m=0.5, mocap_noise_m=0.5e-3, marker_offset_m=0.03)
    return cfg, run_cable_experiment(cfg, np.random.default_rng(11))


@pytest.fixture(scope="module")
def long_swing():
    cfg = CableSwingConfig(length_m=1.5, mocap_noise_m=0.5e-3, duration_s=4.0)
    return cfg, run_cable_experiment(cfg, np.random.default_rng(12))


# --------------------------------------------------------------------------- targets


def test_geometric_within_2_mm_after_1_s(swing_with_marker_offset, long_swing):
    for cfg, res in (swing_with_marker_offset, long_swing):
        est = res.geometric.at(1.0)
        assert est.is_valid
        assert abs(est.length_m - (cfg.length_m - cfg.marker_offset_m)) <= 2e-3
        assert est.confidence > 0.9
    assert res.n_outliers_injected > 0 and res.n_dropouts > 0


def test_dynamic_within_2_percent_after_one_swing_period(swing_with_marker_offset, long_swing):
    for cfg, res in (swing_with_marker_offset, long_swing):
        est = res.dynamic.at(cfg.swing_period_s)
        assert est.is_valid, est
        assert abs(est.length_m / cfg.length_m - 1.0) <= 0.02, est
    # the geometric one measures to the markers, 3 cm short; the swing measures the pendulum
    cfg, res = swing_with_marker_offset
    assert res.geometric.at(cfg.duration_s).length_m == pytest.approx(0.47, abs=2e-3)
    assert res.dynamic.at(cfg.duration_s).length_m == pytest.approx(0.5, rel=0.01)


def test_reported_uncertainty_covers_the_error(swing_with_marker_offset, long_swing):
    for cfg, res in (swing_with_marker_offset, long_swing):
        g = res.geometric.at(cfg.duration_s)
        d = res.dynamic.at(cfg.duration_s)
        assert 0.0 < g.sigma_m < 2e-4 and 0.0 < d.sigma_m < 0.01 * cfg.length_m
        assert abs(g.length_m - (cfg.length_m - cfg.marker_offset_m)) <= 4.0 * g.sigma_m
        assert abs(d.length_m - cfg.length_m) <= 4.0 * d.sigma_m
        assert all(r.is_met for r in res.rows)


# --------------------------------------------------------------------------- geometry


def test_regressions_match_the_models_exactly():
    rng = np.random.default_rng(0)
    p3 = M.SlungLoadParams(l_m=0.73)
    n = rng.normal(size=(5, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    nd = rng.normal(size=(5, 3))
    nd -= np.sum(nd * n, axis=1, keepdims=True) * n
    x = np.concatenate([rng.normal(size=(5, 6)), n, nd], axis=1)
    acc = rng.normal(size=(5, 3))
    ndd = M.slung_load_accel_rhs(x, acc, p3)[:, 9:12]
    for k in range(5):
        phi, y = slung_swing_regression(n[k], nd[k], ndd[k], acc[k])
        np.testing.assert_allclose(y, phi / 0.73, atol=1e-12)
    pp = M.DriverLoadParams(l_m=0.73)
    xp = np.array([[0.4, -0.3, 0.0, 0.1]])
    thdd = M.driver_load_accel_rhs(xp, np.array([1.7]), pp)[0, 1]
    phi, y = planar_swing_regression(0.4, thdd, 1.7)
    assert y == pytest.approx(phi / 0.73, abs=1e-12)


def test_quaternion_and_attachment_point():
    rng = np.random.default_rng(1)
    for _ in range(5):
        rot = Rotation.random(random_state=rng)
        x, y, z, w = rot.as_quat()
        np.testing.assert_allclose(quat_to_rotmat([w, x, y, z]), rot.as_matrix(), atol=1e-12)
    yaw90 = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
    np.testing.assert_allclose(attachment_point_ned([1.0, 2.0, -3.0], yaw90, [0.1, 0.0, 0.05]),
                               [1.0, 2.1, -2.95], atol=1e-12)


def test_geometric_noise_free_with_offset_and_attitude():
    offset = (0.03, 0.0, 0.08)
    est = GeometricCableEstimator(GeometricCableConfig(attach_offset_body_m=offset))
    rot = Rotation.from_euler("zyx", [0.5, 0.1, -0.2])
    x, y, z, w = rot.as_quat()
    p = np.array([0.3, -0.2, -1.5])
    attach = p + rot.as_matrix() @ np.array(offset)
    for k in range(60):
        ang = 0.3 * math.sin(0.1 * k)
        load = attach + 0.8 * np.array([math.sin(ang), 0.0, math.cos(ang)])
        e = est.update(0.004 * k, p, [w, x, y, z], load)
    assert e.is_valid and e.length_m == pytest.approx(0.8, abs=1e-9)
    assert e.n_samples == 60 and e.t_s == pytest.approx(0.004 * 59)


def test_geometric_rejects_outliers_and_survives_dropouts():
    rng = np.random.default_rng(2)
    est = GeometricCableEstimator()
    n_out = 0
    for k in range(500):
        t = k / 250.0
        load = np.array([0.0, 0.0, 0.6]) + rng.normal(0.0, 0.5e-3, 3)
        if k % 10 == 3:
            load = load + np.array([0.0, 0.05, 0.03])  # ghost marker
            n_out += 1
        if 200 <= k < 260:
            load = None  # a 240 ms gap
        e = est.update(t, rng.normal(0.0, 0.5e-3, 3), HOVER_Q, load)
        if k == 259:
            assert e.is_valid and e.confidence < 0.6  # stale but inside max_age
    assert e.is_valid and abs(e.length_m - 0.6) < 2e-4
    assert est.n_dropouts == 60
    # 6 ghosts fell in the gap; the 3 among the first min_samples frames entered the window
    # (the gate needs statistics first) and are dropped by the inlier mask of the estimate
    assert est.n_rejected == n_out - 6 - 3
    late = est.update(2.0 + 0.6, np.zeros(3), HOVER_Q, None)
    assert not late.is_valid and late.confidence == 0.0  # nothing fresh for 0.6 s
    assert late.length_m == pytest.approx(0.6, abs=2e-4)  # the last value is kept


def test_geometric_bad_input():
    est = GeometricCableEstimator()
    with pytest.raises(ValueError, match="drone_pos_ned_m"):
        est.update(0.0, [0.0, 0.0], HOVER_Q, [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="drone_q_wxyz"):
        est.update(0.0, np.zeros(3), [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="load_pos_ned_m"):
        est.update(0.0, np.zeros(3), HOVER_Q, np.zeros((1, 3)))
    first = est.update(0.0, np.zeros(3), HOVER_Q, [0.0, 0.0, 1.0])
    assert not first.is_valid and first.length_m == pytest.approx(1.0)
    est.update(0.004, [np.nan, 0.0, 0.0], HOVER_Q, [0.0, 0.0, 1.0])  # drone lost
    est.update(0.008, np.zeros(3), [2.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0])  # not a unit q
    est.update(0.008, np.zeros(3), HOVER_Q, [0.0, 0.0, 1.0])  # time did not advance
    est.update(0.012, np.zeros(3), HOVER_Q, [np.inf, 0.0, 1.0])  # load marker garbage
    est.update(float("nan"), np.zeros(3), HOVER_Q, [0.0, 0.0, 1.0])
    assert est.n_rejected == 4 and est.n_dropouts == 1
    assert np.isfinite(est.update(0.016, np.zeros(3), HOVER_Q, [0.0, 0.0, 1.0]).length_m)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # numpy's, as np.linalg.norm's
@pytest.mark.parametrize("cls", [GeometricCableEstimator, DynamicCableEstimator])
def test_a_distance_that_overflows_is_rejected_not_raised(cls):
    """Finite coordinates whose distance overflows to inf (garbage from the wire) are counted
    as rejected; the robust windows only ever hold finite samples."""
    est = cls()
    est.update(0.0, np.zeros(3), HOVER_Q, [0.0, 0.0, 1.0])
    est.update(0.004, np.array([1e200, 0.0, 0.0]), HOVER_Q, [-1e200, 0.0, 1.0])
    assert est.n_rejected == 1
    est.update(0.008, np.zeros(3), HOVER_Q, [0.0, 0.0, 1.0])  # and it goes on
    assert est.n_rejected == 1


def test_estimate_is_a_frozen_record():
    e = CableEstimate(0.5, 1e-3, 0.9, True, 1.0, 10)
    assert [f.name for f in dataclasses.fields(e)] == [
        "length_m", "sigma_m", "confidence", "is_valid", "t_s", "n_samples"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.length_m = 0.4  # type: ignore[misc]


# --------------------------------------------------------------------------- dynamic


def _planar_swing_frames(l_m: float, seconds: float, amplitude_rad: float):
    """Exact planar swing under a hovering drone (a = 0), sampled at 250 Hz."""
    params = M.SlungLoadParams(l_m=l_m)
    x = M.planar_to_slung_state(np.array([[amplitude_rad, 0.0, 0.0, 0.0]]))
    for k in range(round(seconds * 250)):
        yield k / 250.0, x[0, 0:3].copy(), x[0, 0:3] + l_m * x[0, 6:9]
        x = M.project_cable(M.rk4_step(M.slung_load_accel_rhs, x, np.zeros((1, 3)),
                                       1 / 250, params, 8))


def test_dynamic_noise_free_and_with_given_acceleration():
    for given_acc in (False, True):
        est = DynamicCableEstimator()
        for t, p, load in _planar_swing_frames(0.9, 2.5, 0.3):
            e = est.update(t, p, HOVER_Q, load, np.zeros(3) if given_acc else None)
        assert e.is_valid and e.length_m == pytest.approx(0.9, rel=2e-3), given_acc


def test_dynamic_zero_excitation_is_bounded_and_flagged():
    est = DynamicCableEstimator()
    for k in range(500):  # hanging still: n = e_z, no swing, nothing to learn
        e = est.update(k / 250, np.zeros(3), HOVER_Q, [0.0, 0.0, 0.7])
    assert est.n_updates == 0 and not e.is_valid and e.confidence == 0.0
    assert math.isnan(e.length_m)
    for t, p, load in _planar_swing_frames(0.7, 2.0, 0.3):  # after a 0.2 s tracking gap
        e = est.update(2.2 + t, p, HOVER_Q, load)
    learned = e.length_m
    assert learned == pytest.approx(0.7, rel=5e-3)
    cov_before = float(est._rls.cov[0, 0])
    for k in range(2750):  # then a long still spell: no wind-up, the estimate is held
        e = est.update(4.4 + k / 250, np.zeros(3), HOVER_Q, [0.0, 0.0, 0.7])
        if k == 1000:  # 4 s of hover: still valid, less confident
            assert e.is_valid and 0.4 < e.confidence < 0.8
    assert e.length_m == learned
    assert float(est._rls.cov[0, 0]) == cov_before
    assert not e.is_valid  # stale: no update for far longer than max_age_s


def test_dynamic_bad_config_and_input():
    with pytest.raises(ValueError, match="poly_order"):
        DynamicCableEstimator(DynamicCableConfig(poly_order=1))
    with pytest.raises(ValueError, match="forgetting"):
        DynamicCableEstimator(DynamicCableConfig(forgetting=1.5))
    est = DynamicCableEstimator()
    with pytest.raises(ValueError, match="drone_acc_ned_m_s2"):
        est.update(0.0, np.zeros(3), HOVER_Q, [0.0, 0.0, 1.0], np.zeros(2))
    est.update(0.0, np.zeros(3), HOVER_Q, None)
    est.update(0.004, np.zeros(3), HOVER_Q, [0.0, 0.0, 0.0])  # load on the drone
    assert est.n_dropouts == 1 and est.n_rejected == 1


def test_swing_config_validation():
    with pytest.raises(ValueError, match="length_m"):
        CableSwingConfig(length_m=-1.0)
    with pytest.raises(ValueError, match="marker_offset_m"):
        CableSwingConfig(length_m=0.5, marker_offset_m=0.6)


def test_command_prints_and_writes_json(tmp_path, capsys):
    from policies.cli import main

    out = tmp_path / "cable.json"
    code = main(["rls", "cable", "--length", "0.5", "--noise", "0.0005", "--json", str(out)])
    assert code == 0
    assert "geometric" in capsys.readouterr().out
    doc = json.loads(out.read_text())
    assert doc["targets_met"] is True
    assert {r["estimator"] for r in doc["rows"]} == {"geometric", "dynamic"}

"""The adaptive homogeneous pendulum (Figures ``parameters`` and ``resp_var``).

The nominal policy input here is a stand-in written in normalized units (the
trained DDPG artifact is exercised by ``policies rls pendulum``): energy
pumping towards the upright energy, then a linear balance, saturated at the
training limit of 30. Normalized dynamics at m = 1 kg, l = g:
``z2' = sin z1 + u_nd / g^2``, energy ``E = z2^2 / 2 + cos z1`` (1 upright).
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from policies.adaptive import (
    AdaptivePendulumConfig,
    EncoderModel,
    StepSchedule,
    parameters_from_coefficients,
    run_adaptive_pendulum,
    summarize,
)
from policies.models import G_M_S2


def standin_policy(z: np.ndarray, limit_nd: float = 30.0) -> float:
    """Energy pumping + linear balance in normalized units (a deterministic POLICY INPUT)."""
    th, w = float(z[0]), float(z[1])
    if math.cos(th) > math.cos(0.45):
        return -G_M_S2**2 * (4.0 * th + 2.5 * w)
    if abs(w) < 0.05:
        return limit_nd  # kick off from rest
    energy = 0.5 * w * w + math.cos(th)
    return limit_nd * max(-1.0, min(1.0, 5.0 * (1.02 - energy) * w))


@pytest.fixture(scope="module")
def paper_run():
    cfg = AdaptivePendulumConfig()
    run = run_adaptive_pendulum(standin_policy, cfg, np.random.default_rng(0))
    return cfg, run, summarize(run, cfg)


def test_paper_defaults():
    cfg = AdaptivePendulumConfig()
    assert cfg.forgetting == 0.998
    assert (cfg.l0_m, cfg.m0_kg) == (6.0, 2.5)
    assert cfg.length_m.value_at(3.99) == 7.0 and cfg.length_m.value_at(4.0) == 8.0
    assert cfg.mass_kg.value_at(1.99) == 2.0 and cfg.mass_kg.value_at(2.0) == 3.0
    assert cfg.step_events == (("mass", 2.0), ("length", 4.0))


def test_estimates_settle_within_2_percent_within_1_s_of_each_step(paper_run):
    _, _, summary = paper_run
    assert [s.parameter for s in summary.steps] == ["mass", "length"]
    for step in summary.steps:
        assert step.settle_both_s is not None, step
        assert step.settle_both_s <= 1.0, step


def test_errors_at_the_check_times(paper_run):
    _, run, summary = paper_run
    assert set(summary.errors_pct) == {2.0, 4.0, 6.0, 10.0}
    for tc, (el, em) in summary.errors_pct.items():
        assert abs(el) < 2.0 and abs(em) < 2.0, (tc, el, em)
    # the check at t = 2 s is against the truth before the mass step
    k = int(np.searchsorted(run.t_s, 2.0 + 1e-9)) - 1
    assert summary.errors_pct[2.0][1] == pytest.approx((run.m_hat_kg[k] / 2.0 - 1.0) * 100.0)


def test_swing_up_succeeds_on_the_live_estimates(paper_run):
    cfg, run, summary = paper_run
    assert summary.is_swing_up_success
    assert summary.upright_time_s is not None and summary.upright_time_s < 0.75 * cfg.duration_s
    # the torque limit follows the estimates: (m l / g) * 30 at m = 3, l = 8 is about 73 N m
    assert summary.peak_torque_nm <= 30.0 * 100.0 * 100.0 / G_M_S2
    assert run.n_invalid_estimates == 0
    assert run.l_hat_m[0] == 6.0 and run.m_hat_kg[0] == 2.5


def test_control_runs_at_the_scaled_sample_period(paper_run):
    cfg, run, _ = paper_run
    # about dt_tau sqrt(l/g) per update: 0.05 * sqrt(7.5 / 9.81) ~ 0.044 s
    mean_period = cfg.duration_s / run.n_control_updates
    assert 0.040 < mean_period < 0.046


def test_deterministic_for_a_seed():
    cfg = AdaptivePendulumConfig(duration_s=1.0, encoder=EncoderModel(rate_noise_std_rad_s=1e-3))
    a = run_adaptive_pendulum(standin_policy, cfg, np.random.default_rng(7))
    b = run_adaptive_pendulum(standin_policy, cfg, np.random.default_rng(7))
    c = run_adaptive_pendulum(standin_policy, cfg, np.random.default_rng(8))
    np.testing.assert_array_equal(a.l_hat_m, b.l_hat_m)
    assert not np.array_equal(a.l_hat_m, c.l_hat_m)


def test_known_parameters_stay_put_without_steps():
    """Started at the truth, with an ideal encoder, the estimates never leave it."""
    cfg = AdaptivePendulumConfig(
        length_m=StepSchedule(7.0),
        mass_kg=StepSchedule(2.0),
        l0_m=7.0,
        m0_kg=2.0,
        duration_s=3.0,
        encoder=EncoderModel(counts_per_rev=0, rate_noise_std_rad_s=0.0, rate_resolution_rad_s=0.0),
    )
    run = run_adaptive_pendulum(standin_policy, cfg, np.random.default_rng(0))
    np.testing.assert_allclose(run.l_hat_m, 7.0, rtol=2e-4)
    np.testing.assert_allclose(run.m_hat_kg, 2.0, rtol=2e-4)


@pytest.mark.parametrize("dead_zone", [0.0, 0.02])
def test_zero_excitation_keeps_estimates_bounded(dead_zone):
    """Hanging at rest, no torque, no probe: nothing to learn, nothing may wind up."""
    cfg = AdaptivePendulumConfig(duration_s=5.0, probe_nd=0.0, excitation_dead_zone=dead_zone,
                                 encoder=EncoderModel(rate_noise_std_rad_s=1e-3))
    run = run_adaptive_pendulum(lambda z: 0.0, cfg, np.random.default_rng(1))
    assert np.all(np.isfinite(run.l_hat_m)) and np.all(np.isfinite(run.m_hat_kg))
    lo, hi = cfg.l_bounds_m
    assert np.all((run.l_hat_m >= lo) & (run.l_hat_m <= hi))
    if dead_zone > 0.0:  # the estimate is held
        np.testing.assert_array_equal(run.l_hat_m, 6.0)
        np.testing.assert_array_equal(run.m_hat_kg, 2.5)


def test_a_non_finite_policy_output_is_counted_and_safe():
    cfg = AdaptivePendulumConfig(duration_s=0.5, probe_nd=0.0)
    run = run_adaptive_pendulum(lambda z: float("nan"), cfg, np.random.default_rng(0))
    assert run.n_invalid_actions == run.n_control_updates > 0
    np.testing.assert_array_equal(run.torque_nm, 0.0)


def test_a_policy_returning_several_actions_is_a_clear_error():
    cfg = AdaptivePendulumConfig(duration_s=0.1)
    with pytest.raises(ValueError, match="one normalized torque"):
        run_adaptive_pendulum(lambda z: np.zeros(2), cfg, np.random.default_rng(0))


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("forgetting", 0.0, "forgetting"),
        ("forgetting", 1.2, "forgetting"),
        ("sensor_rate_hz", -1.0, "sensor_rate_hz"),
        ("l0_m", float("nan"), "l0_m"),
        ("l_bounds_m", (5.0, 1.0), "l_bounds_m"),
        ("probe_nd", 30.0, "probe_nd"),
        ("probe_half_period", 0, "probe_half_period"),
    ],
)
def test_bad_config_is_a_clear_error(field, value, match):
    with pytest.raises(ValueError, match=match):
        replace(AdaptivePendulumConfig(), **{field: value})


def _smooth_pump(z: np.ndarray) -> float:
    """A swing-up whose torque barely varies for long stretches (weak excitation)."""
    th, w = float(z[0]), float(z[1])
    energy = 0.5 * w * w + math.cos(th)
    return 30.0 * math.tanh(2.0 * (1.0 - energy) * (w if abs(w) > 0.05 else 0.05))


def test_probe_rescues_a_weakly_exciting_policy():
    """The mass step at 2 s: without the probe the estimate lags past 1 s, with it not."""
    settle = {}
    for probe in (0.0, 3.0):
        cfg = AdaptivePendulumConfig(duration_s=4.0, probe_nd=probe)
        run = run_adaptive_pendulum(_smooth_pump, cfg, np.random.default_rng(0))
        settle[probe] = summarize(run, cfg).steps[0].settle_both_s
    assert settle[0.0] is not None and settle[0.0] > 1.0
    assert settle[3.0] is not None and settle[3.0] < 0.8


def test_post_processing():
    l_m, m_kg = 7.0, 2.0
    c = np.array([1.0 / (m_kg * l_m**2), G_M_S2 / l_m])
    assert parameters_from_coefficients(c) == pytest.approx((l_m, m_kg))
    assert parameters_from_coefficients(np.array([-1.0, 1.0])) is None
    assert parameters_from_coefficients(np.array([1.0, 0.0])) is None


def test_command_without_the_artifact_fails_clearly(tmp_path, capsys):
    from policies.cli import main

    code = main(["rls", "pendulum", "--policy", str(tmp_path / "absent")])
    assert code == 2
    assert "cannot load the nominal pendulum policy" in capsys.readouterr().out


def test_command_tables_json_and_figure(tmp_path, monkeypatch, capsys):
    from policies.cli import main
    from policies.commands import rls as cmd

    monkeypatch.setattr(cmd, "_load_nominal_policy", lambda name: (standin_policy, 0.05, 30.0))
    out, png = tmp_path / "r.json", tmp_path / "r.png"
    code = main(["rls", "pendulum", "--duration", "6", "--json", str(out), "--plot", str(png)])
    text = capsys.readouterr().out
    assert "l error" in text and "swing-up" in text
    doc = json.loads(out.read_text())
    assert set(doc["errors_pct"]) == {"2", "4", "6", "10"}
    assert [s["parameter"] for s in doc["steps"]] == ["mass", "length"]
    assert doc["config"]["forgetting"] == 0.998
    assert png.stat().st_size > 10_000
    assert code == 1  # 6 s is too short to swing up: the targets are honestly not met
    assert doc["swing_up_success"] is False


def _artifact(tmp_path, homogeneous: bool, observation: tuple[str, ...]):
    """A random-weight pendulum artifact written by the runtime's own writer (no torch)."""
    from policies.artifacts import SCHEMA_VERSION, PolicyManifest, save_artifact

    rng = np.random.default_rng(0)
    n_obs = len(observation)
    layers = {"w0": rng.normal(0, 0.3, (n_obs, 8)), "b0": np.zeros(8),
              "w1": rng.normal(0, 0.3, (8, 6)), "b1": np.zeros(6),
              "w2": rng.normal(0, 0.3, (6, 1)), "b2": np.zeros(1)}
    man = PolicyManifest(
        schema_version=SCHEMA_VERSION, name="random", system="pendulum", action_form="torque",
        homogeneous=homogeneous, observation=observation, action_limit_nd=30.0, dt_tau=0.05,
        sample_period_s=None if homogeneous else 0.05, nominal={"mass_kg": 1.0},
        validity={"mass_kg": (0.1, 10.0)}, task={},
        network={"hidden": [8, 6], "activation": "relu", "output": "tanh",
                 "weights": "actor.npz"},
        training={"seed": 0}, final_evaluation={})
    return save_artifact(tmp_path / "art", man, layers)


@pytest.mark.parametrize("observation", [("theta", "theta_rate_nd"),
                                         ("cos_theta", "sin_theta", "theta_rate_nd")])
def test_command_flies_a_runtime_artifact(tmp_path, capsys, observation):
    from policies.cli import main

    art = _artifact(tmp_path, True, observation)
    out = tmp_path / "r.json"
    code = main(["rls", "pendulum", "--policy", str(art), "--duration", "1", "--json", str(out)])
    assert code == 1  # random weights do not swing up; the command runs and says so
    doc = json.loads(out.read_text())
    assert doc["policy"] == str(art) and doc["n_control_updates"] > 20
    assert doc["n_invalid_actions"] == 0


def test_command_rejects_a_physical_baseline(tmp_path, capsys):
    from policies.cli import main

    art = _artifact(tmp_path, False, ("theta", "theta_rate_rad_s"))
    assert main(["rls", "pendulum", "--policy", str(art)]) == 2
    assert "homogeneous" in capsys.readouterr().out


_ZOO_PENDULUM = Path(__file__).resolve().parents[2] / "policies" / "zoo" / "pendulum"


@pytest.mark.skipif(not (_ZOO_PENDULUM / "manifest.yaml").is_file(),
                    reason="the trained pendulum artifact is not in policies/zoo")
def test_paper_experiment_with_the_trained_policy():
    """The targets of ``policies rls pendulum`` on the shipped DDPG policy."""
    from policies.commands.rls import _load_nominal_policy

    pi_n, dt_tau, limit_nd = _load_nominal_policy("pendulum")
    cfg = AdaptivePendulumConfig(dt_tau=dt_tau, action_limit_nd=limit_nd)
    run = run_adaptive_pendulum(pi_n, cfg, np.random.default_rng(0))
    summary = summarize(run, cfg)
    assert summary.is_swing_up_success
    for step in summary.steps:
        assert step.settle_both_s is not None and step.settle_both_s <= 1.0, step
    for tc, (el, em) in summary.errors_pct.items():
        assert abs(el) < 2.0 and abs(em) < 2.0, (tc, el, em)

"""Configuration: defaults, the example file, and errors that name the key path."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from companion.config import (
    SCHEMA_VERSION,
    CableLengthSource,
    CompanionConfig,
    ConfigError,
    ControlMode,
    UpAxis,
    config_from_dict,
    config_to_dict,
    load_config,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "companion" / "companion.example.yaml"


def test_defaults_are_the_paper_setup() -> None:
    cfg = config_from_dict({"schema_version": SCHEMA_VERSION})
    assert cfg.vehicle.drone_mass_kg == 0.85
    assert cfg.vehicle.load_mass_kg == 0.062
    assert cfg.vehicle.cable_length_m == 0.5
    assert cfg.mocap.rate_hz == 250.0
    assert cfg.mocap.up_axis is UpAxis.Y
    assert cfg.link.url == "udpin:127.0.0.1:14540"
    assert cfg.policy.mode is ControlMode.TRAJECTORY
    assert math.isclose(cfg.vehicle.mass_ratio, 0.062 / 0.912)
    # the default target puts the start 1.5 m above the origin for the 0.5 m cable
    start = cfg.mission.start_ned_m(0.5)
    assert start == pytest.approx((0.0, 0.0, -1.5), abs=1e-4)


def test_example_file_loads_and_equals_the_defaults_it_documents() -> None:
    cfg = load_config(EXAMPLE)
    assert isinstance(cfg, CompanionConfig)
    assert cfg == CompanionConfig()


def test_round_trip_through_yaml(tmp_path: Path) -> None:
    cfg = config_from_dict(
        {
            "schema_version": 1,
            "policy": {"mode": "attitude", "cable_length_source": "dynamic"},
            "link": {"signing_key_file": "~/key.bin"},
            "safety": {"geofence": {"min_ned_m": [-1, -2, -3], "max_ned_m": [1, 2, 0]}},
        }
    )
    assert cfg.policy.mode is ControlMode.ATTITUDE
    assert cfg.policy.cable_length_source is CableLengthSource.DYNAMIC
    assert cfg.link.signing_key_file is not None and "~" not in str(cfg.link.signing_key_file)
    f = tmp_path / "c.yaml"
    f.write_text(yaml.safe_dump(config_to_dict(cfg)))
    assert load_config(f) == cfg


def test_scientific_notation_without_a_dot_is_a_number() -> None:
    cfg = config_from_dict({"schema_version": 1, "mocap": {"first_frame_timeout_s": "5e0"}})
    assert cfg.mocap.first_frame_timeout_s == 5.0


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"schema_version": 2}, "schema_version: this companion reads schema_version 1, got 2"),
        ({"mocap": {}}, "schema_version: missing"),
        ({"schema_version": 1, "bogus": 1}, "bogus: unknown key"),
        ({"schema_version": 1, "mocap": {"rate": 1}}, "mocap.rate: unknown key"),
        ({"schema_version": 1, "mocap": {"rate_hz": "fast"}}, "mocap.rate_hz: expected a number"),
        ({"schema_version": 1, "mocap": {"rate_hz": 0.5}}, "mocap.rate_hz: must be in [1, 2000]"),
        ({"schema_version": 1, "mocap": {"up_axis": "x"}}, "mocap.up_axis: must be one of y, z"),
        ({"schema_version": 1, "mocap": {"data_port": 70000}}, "mocap.data_port: must be a port"),
        (
            {"schema_version": 1, "mocap": {"data_port": 1.5}},
            "mocap.data_port: expected an integer",
        ),
        ({"schema_version": 1, "link": {"url": "tcp:1.2.3.4:5"}}, "link.url: expected udpin"),
        ({"schema_version": 1, "link": "x"}, "link: expected a mapping"),
        (
            {"schema_version": 1, "vehicle": {"load_mass_kg": -1}},
            "vehicle.load_mass_kg: must be in",
        ),
        (
            {"schema_version": 1, "vehicle": {"cable_length_m": math.nan}},
            "vehicle.cable_length_m: expected a finite",
        ),
        (
            {"schema_version": 1, "policy": {"mode": "velocity"}},
            "policy.mode: must be one of trajectory, attitude",
        ),
        (
            {"schema_version": 1, "mission": {"swing_axis_ned": [1, 0, 1]}},
            "mission.swing_axis_ned: must be horizontal",
        ),
        (
            {"schema_version": 1, "mission": {"swing_axis_ned": [1, 0]}},
            "mission.swing_axis_ned: expected 3 entries",
        ),
        (
            {"schema_version": 1, "mission": {"target_load_ned_m": [0, "a", 0]}},
            "mission.target_load_ned_m[1]: expected a number",
        ),
        (
            {"schema_version": 1, "safety": {"tilt_max_deg": 75}},
            "safety.tilt_max_deg: must be in (0, 60], got 75",
        ),
        (
            {"schema_version": 1, "safety": {"geofence": {"min_ned_m": [5, 0, 0]}}},
            "safety.geofence.min_ned_m: x: min 5.0",
        ),
        (
            {"schema_version": 1, "safety": {"geofence": {"top": 1}}},
            "safety.geofence.top: unknown key",
        ),
        ({"schema_version": 1, "logs": {"tlog": "yes"}}, "logs.tlog: expected true or false"),
        ({"schema_version": 1, "status": {"address": "tcp:x"}}, "status.address: expected udp"),
    ],
)
def test_errors_name_the_key_and_the_problem(data: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    assert str(info.value).startswith(message), str(info.value)


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ConfigError, match="empty"):
        load_config(empty)
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema_version: [1\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError):
        load_config(top)


def test_default_flush_interval_keeps_a_sigkill_loss_under_100_ms() -> None:
    # a frame row waits up to half the interval in the daemon's queue and up to half in the
    # writer's block: 0.1 s put the worst case right at the 100 ms bound (103 ms measured once)
    assert CompanionConfig().logs.flush_interval_s == pytest.approx(0.05)
    assert load_config(EXAMPLE).logs.flush_interval_s == pytest.approx(0.05)

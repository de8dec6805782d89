"""Vehicle files: the default QDrone, validation errors that name the key, round trips."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from sitl_mock.vehicle_config import (
    DEFAULT_VEHICLE_FILE,
    VehicleConfig,
    VehicleConfigError,
    px4_params,
)


def _with(path: str, value: Any) -> dict[str, Any]:
    """The default vehicle as a mapping with one dotted key set to ``value``."""
    data = VehicleConfig.default().to_mapping()
    node = data
    *parents, leaf = path.split(".")
    for p in parents:
        node = node[p]
    node[leaf] = value
    return data


def test_default_is_the_papers_qdrone() -> None:
    cfg = VehicleConfig.default()
    assert cfg.drone.mass_kg == 0.85
    assert cfg.drone.thrust_to_weight == 1.9
    assert cfg.load.mass_kg == 0.062
    assert cfg.load.cable_length_m == 0.5
    assert len(cfg.load.marker_offsets_frd_m) == 3
    assert cfg.mocap.rate_hz == 250.0
    assert cfg.mocap.noise_pos_m == 0.0005
    assert cfg.max_thrust_n == pytest.approx(1.9 * 0.85 * 9.81)
    assert cfg.hover_thrust_nd == pytest.approx((0.85 + 0.062) / (1.9 * 0.85))


def test_yaml_round_trip(tmp_path: Path) -> None:
    cfg = VehicleConfig.default()
    out = tmp_path / "v.yaml"
    out.write_text(yaml.safe_dump(cfg.to_mapping()), encoding="utf-8")
    assert VehicleConfig.from_yaml(out) == cfg
    assert VehicleConfig.from_yaml(DEFAULT_VEHICLE_FILE) == cfg


def test_missing_keys_take_defaults() -> None:
    cfg = VehicleConfig.from_mapping({"schema_version": 1, "load": {"cable_length_m": 0.75}})
    assert cfg.load.cable_length_m == 0.75
    assert cfg.load.mass_kg == 0.062
    assert cfg.controller.xy_p == 0.95  # PX4's default when the file says nothing


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("drone.mass_kg", -1.0, "drone.mass_kg: must be > 0"),
        ("drone.mass_kg", 0.0, "drone.mass_kg: must be > 0"),
        ("drone.mass_kg", math.nan, "drone.mass_kg: must be finite"),
        ("drone.mass_kg", "heavy", "drone.mass_kg: must be a number"),
        ("drone.mass_kg", True, "drone.mass_kg: must be a number"),
        ("drone.thrust_to_weight", 0.9, "drone.thrust_to_weight: must be > 1.0"),
        ("load.cable_length_m", 100.0, "load.cable_length_m: must be <= 50.0"),
        ("load.cable_restitution", 1.5, "load.cable_restitution: must be <= 1.0"),
        ("mocap.dropout_probability", -0.1, "mocap.dropout_probability: must be >= 0.0"),
        ("mocap.drone_body_id", 1.5, "mocap.drone_body_id: must be an integer"),
        ("mocap.frozen", "yes", "mocap.frozen: must be true or false"),
        ("mocap.natnet_version", [4, 1], "mocap.natnet_version: must have 4 entries"),
        ("physics.initial_drone_pos_ned_m", [0.0, 0.0, 1.0], "physics.initial_drone_pos_ned_m[2]: must be <= 0.0"),
        ("load.marker_offsets_frd_m", [], "load.marker_offsets_frd_m: must not be empty"),
        ("load.marker_offsets_frd_m", [[0.0, 0.0]], "load.marker_offsets_frd_m[0]: must have 3 entries"),
        ("wind", 3, "wind: must be a mapping"),
        ("params", {"COM_OF_LOSS_T": "soon"}, "params.COM_OF_LOSS_T: must be a number"),
        ("faults.cable_change_at_s", -1.0, "faults.cable_change_at_s: must be >= 0.0"),
    ],
)
def test_bad_values_name_the_key(key: str, value: Any, message: str) -> None:
    with pytest.raises(VehicleConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        VehicleConfig.from_mapping(_with(key, value))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"schema_version": 1, "dron": {}}, "dron: unknown key"),
        ({"schema_version": 1, "drone": {"mas_kg": 1.0}}, "drone.mas_kg: unknown key"),
        ({"schema_version": 2}, "schema_version: unsupported version 2"),
        ({"drone": {}}, "schema_version: missing"),
        ([1, 2], "must be a mapping"),
    ],
)
def test_structure_errors(data: Any, message: str) -> None:
    with pytest.raises(VehicleConfigError, match=message):
        VehicleConfig.from_mapping(data)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"drone": {"thrust_to_weight": 1.05}, "load": {"mass_kg": 0.1}}, "drone.thrust_to_weight: 1.05 cannot lift"),
        ({"controller": {"thr_min_nd": 0.3, "thr_max_nd": 0.2}}, "controller.thr_min_nd: must be below"),
        ({"physics": {"initial_load_hanging": True}}, "physics.initial_drone_pos_ned_m: a hanging load"),
        ({"mocap": {"load_body_id": 1}}, "mocap.load_body_id: must differ"),
    ],
)
def test_cross_field_rules(changes: dict[str, Any], message: str) -> None:
    with pytest.raises(VehicleConfigError, match=message):
        VehicleConfig.from_mapping({"schema_version": 1, **changes})


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(VehicleConfigError, match="cannot read"):
        VehicleConfig.from_yaml(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("drone: [unclosed", encoding="utf-8")
    with pytest.raises(VehicleConfigError, match="not valid YAML"):
        VehicleConfig.from_yaml(bad)


def test_optional_fault_times_and_params() -> None:
    cfg = VehicleConfig.from_mapping(
        {"schema_version": 1, "faults": {"cable_change_at_s": 3.0}, "params": {"COM_OF_LOSS_T": 0.5}}
    )
    assert cfg.faults.cable_change_at_s == 3.0
    assert cfg.faults.mocap_freeze_at_s is None
    params = px4_params(cfg)
    assert params["COM_OF_LOSS_T"] == 0.5
    assert params["SIM_SLUP_LINELEN"] == 0.5
    assert params["MPC_XY_P"] == cfg.controller.xy_p

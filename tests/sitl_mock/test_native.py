"""The mypyc build of the mock's per-frame modules (setup.py, sitl_mock.native).

* compiled and interpreted, the same flight gives the same numbers: one script
  flies physics + controller + NatNet emitter through takeoff from the ground,
  position/velocity/acceleration/attitude setpoints, wind gusts, a slack cable
  that snaps taut, a reel-in, noise, dropouts and lost frames, once with
  ``SITL_MOCK_PURE_PYTHON=1`` and once as installed, and the two outputs are
  compared;
* the installed build is the one loaded (when a build exists and is current);
* the guard: a manifest that no longer matches a source, or cannot be read,
  makes the whole group load from source, with a warning.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from sitl_mock import native

ROOT = Path(__file__).resolve().parents[2]

FLIGHT = r"""
import dataclasses, hashlib, json
import numpy as np
from sitl_mock.control import CascadedController, Setpoint
from sitl_mock.natnet import FrameSource, poses_from_state
from sitl_mock.native import loaded_modes
from sitl_mock.physics import AttitudeCommand, SlungLoadPhysics, ground_state
from sitl_mock.vehicle_config import VehicleConfig

base = VehicleConfig.default()
cfg = dataclasses.replace(
    base,
    wind=dataclasses.replace(base.wind, enabled=True, mean_ned_m_s=(0.5, -0.3, 0.0), gust_std_m_s=0.4),
    mocap=dataclasses.replace(base.mocap, dropout_probability=0.02, dropout_duration_s=0.02, lost_frame_probability=0.05),
)
physics = SlungLoadPhysics(cfg, np.random.default_rng(3), ground_state(cfg))
controller = CascadedController(cfg)
source = FrameSource(cfg.mocap, cfg.load.marker_offsets_frd_m, np.random.default_rng(4))
dt = 1.0 / cfg.mocap.rate_hz
packets = hashlib.sha256()
rows, taut_changes, landed_frames, lost = [], 0, 0, 0
state = physics.state
for k in range(3000):
    t = k * dt
    if t < 3.0:
        sp = Setpoint(pos_ned_m=np.array([0.0, 0.0, -1.5]))
    elif t < 5.0:
        sp = Setpoint(pos_ned_m=np.array([1.0, -0.5, -1.2]), vel_ned_m_s=np.array([0.3, 0.0, 0.0]))
    elif t < 6.0:
        sp = Setpoint(acc_ned_m_s2=np.array([0.5, 0.2, 0.0]), yaw_rad=0.4)
    elif t < 6.5:
        sp = AttitudeCommand.level(0.62, 0.4)
    else:
        sp = Setpoint(pos_ned_m=np.array([0.0, 0.0, -1.0]), vel_ned_m_s=np.array([float("nan"), 0.0, 0.0]))
    if k == 1900:
        physics.set_cable_length(0.8)  # pays out: slack, then the snap
    if k == 2400:
        physics.set_cable_length(0.45)  # reels in
    cmd = controller.update(state, sp, dt)
    previous = state
    state = physics.step(dt, cmd)
    taut_changes += state.cable_taut != previous.cable_taut
    landed_frames += state.landed
    drone, load = poses_from_state(state)
    packet = source.packet(k, 100.0 + t, drone, load)
    if packet is None:
        lost += 1
    else:
        packets.update(packet)
    if k % 10 == 0:
        rows.append([
            state.t_s, *state.drone_pos_ned_m.tolist(), *state.drone_vel_ned_m_s.tolist(),
            *state.drone_q_wxyz.tolist(), *state.drone_rates_rad_s.tolist(),
            *state.load_pos_ned_m.tolist(), *state.load_vel_ned_m_s.tolist(),
            state.thrust_n, state.cable_tension_n, state.cable_length_m,
            *cmd.q_wxyz, cmd.thrust_nd, controller.hover_thrust_nd,
        ])
print(json.dumps({
    "modes": loaded_modes(),
    "rows": [[float.hex(x) for x in row] for row in rows],
    "packets_sha256": packets.hexdigest(),
    "lost": lost,
    "stats": dataclasses.asdict(source.stats),
    "taut_changes": taut_changes,
    "landed_frames": landed_frames,
}))
"""


def _fly(pure: bool) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if k != native.PURE_ENV}
    if pure:
        env[native.PURE_ENV] = "1"
    env["PYTHONPATH"] = str(ROOT)
    res = subprocess.run(
        [sys.executable, "-W", "error::RuntimeWarning", "-c", FLIGHT],
        env=env, cwd=ROOT, capture_output=True, text=True, timeout=240, check=False,
    )
    assert res.returncode == 0, res.stderr
    out: dict[str, object] = json.loads(res.stdout)
    return out


@pytest.mark.slow
def test_compiled_and_interpreted_fly_the_same() -> None:
    pure, built = _fly(pure=True), _fly(pure=False)
    assert set(pure["modes"].values()) == {"python"}  # type: ignore[union-attr]
    status = native.build_status()
    if status.usable and status.compiled:
        assert set(built["modes"].values()) == {"compiled"}, built["modes"]  # type: ignore[union-attr]
    # the flight did what it is meant to exercise
    assert pure["landed_frames"] > 0 and pure["taut_changes"] >= 2 and pure["lost"] > 0
    # the same numbers, bit for bit: same IEEE operations in the same order (no fused
    # multiply-add on x86-64 without -march); the packets carry every float of the poses
    assert built["rows"] == pure["rows"]
    assert built["packets_sha256"] == pure["packets_sha256"]
    assert built["stats"] == pure["stats"] and built["lost"] == pure["lost"]


def test_the_current_build_is_loaded() -> None:
    status = native.build_status()
    if not status.modules:
        pytest.skip("sitl_mock was not compiled here (HOMOLIFT_PURE_PYTHON=1 or no mypyc/compiler)")
    assert not status.stale, f"{status.stale} changed since the build: run `make native`"
    if os.environ.get(native.PURE_ENV) == "1":
        assert set(native.loaded_modes().values()) == {"python"}
    else:
        assert native.loaded_modes() == {m: "compiled" for m in status.modules}


def _package(tmp_path: Path, sources: dict[str, str], manifest: object | None) -> Path:
    pkg = tmp_path / "pkg"
    pkg.mkdir(parents=True)
    for leaf, text in sources.items():
        (pkg / f"{leaf}.py").write_text(text)
        (pkg / f"{leaf}{importlib.machinery.EXTENSION_SUFFIXES[0]}").write_bytes(b"not really an extension")
    if manifest is not None:
        (pkg / native.MANIFEST_NAME).write_text(manifest if isinstance(manifest, str) else json.dumps(manifest))
    return pkg


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def test_build_status_matches_stale_and_unreadable(tmp_path: Path) -> None:
    src = {"physics": "X = 1\n", "control": "Y = 2\n"}
    current = {"modules": {"sitl_mock.physics": _digest("X = 1\n"), "sitl_mock.control": _digest("Y = 2\n")}}
    ok = native.build_status(_package(tmp_path / "a", src, current))
    assert ok.usable and ok.stale == () and set(ok.compiled) == {"sitl_mock.physics", "sitl_mock.control"}

    edited = dict(current, modules=dict(current["modules"], **{"sitl_mock.control": _digest("Y = 3\n")}))
    stale = native.build_status(_package(tmp_path / "b", src, edited))
    assert not stale.usable and stale.stale == ("sitl_mock.control",)

    gone = dict(current, modules=dict(current["modules"], **{"sitl_mock.natnet": _digest("")}))
    assert native.build_status(_package(tmp_path / "c", src, gone)).stale == ("sitl_mock.natnet",)

    for i, bad in enumerate(("{not json", json.dumps({"group": "g"}), json.dumps({"modules": {"a": 1}}))):
        status = native.build_status(_package(tmp_path / f"d{i}", src, bad))
        assert status.error is not None and not status.usable

    assert native.build_status(_package(tmp_path / "e", src, None)) == native.BuildStatus()


def test_guard_runs_a_stale_group_from_source(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = {"physics": "X = 1\n", "control": "Y = 2\n"}
    edited = {"modules": {"sitl_mock.physics": _digest("X = 1\n"), "sitl_mock.control": _digest("old\n")}}
    pkg = _package(tmp_path, src, edited)
    monkeypatch.setattr(sys, "meta_path", [f for f in sys.meta_path if not isinstance(f, native._FromSource)])
    monkeypatch.delenv(native.PURE_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match=r"sitl_mock\.control changed since it was compiled"):
        native.install_guard(pkg)
    finder = sys.meta_path[0]
    assert isinstance(finder, native._FromSource)
    # the whole group, the unchanged member too, comes from its source
    for name in ("sitl_mock.physics", "sitl_mock.control"):
        spec = finder.find_spec(name)
        assert spec is not None and spec.origin == str(pkg / f"{name.rsplit('.', 1)[1]}.py")
    assert finder.find_spec("sitl_mock.vehicle") is None


def test_guard_with_pure_python_requested(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = {"physics": "X = 1\n"}
    pkg = _package(tmp_path, src, {"modules": {"sitl_mock.physics": _digest("X = 1\n")}})
    monkeypatch.setattr(sys, "meta_path", [f for f in sys.meta_path if not isinstance(f, native._FromSource)])
    monkeypatch.setenv(native.PURE_ENV, "1")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # asked for: no warning
        native.install_guard(pkg)
    finder = sys.meta_path[0]
    assert isinstance(finder, native._FromSource) and finder.names == frozenset({"sitl_mock.physics"})


def test_guard_leaves_a_current_build_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pkg = _package(tmp_path, {"physics": "X = 1\n"}, {"modules": {"sitl_mock.physics": _digest("X = 1\n")}})
    before = [f for f in sys.meta_path if not isinstance(f, native._FromSource)]
    monkeypatch.setattr(sys, "meta_path", list(before))
    monkeypatch.delenv(native.PURE_ENV, raising=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert native.install_guard(pkg).usable
    assert sys.meta_path == before


@pytest.mark.parametrize("manifest", ["{broken", None])
def test_guard_distrusts_extensions_without_a_readable_manifest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, manifest: str | None
) -> None:
    pkg = _package(tmp_path, {"physics": "X = 1\n"}, manifest)
    monkeypatch.setattr(sys, "meta_path", [f for f in sys.meta_path if not isinstance(f, native._FromSource)])
    monkeypatch.delenv(native.PURE_ENV, raising=False)
    with pytest.warns(RuntimeWarning, match="running sitl_mock.physics from source"):
        native.install_guard(pkg)
    finder = sys.meta_path[0]
    assert isinstance(finder, native._FromSource) and finder.names == frozenset({"sitl_mock.physics"})

"""sitl_mock: a PX4-like mock quadrotor with a slung load, on real MAVLink 2 and NatNet.

An independent peer of the companion (it imports neither ``companion`` nor
``policies``). Start one with :class:`sitl_mock.vehicle.MockVehicle` (Python API)
or the ``sitl-mock`` command (:mod:`sitl_mock.cli`); check any MAVLink vehicle
with :func:`sitl_mock.conformance.check_vehicle`.

Map of the package:

* the autopilot, a pure core: :mod:`~sitl_mock.modes` (PX4 custom modes, the
  ``(mode, event) -> mode`` table), :mod:`~sitl_mock.autopilot` (arming, mode
  guards, offboard rules, failsafes), :mod:`~sitl_mock.guidance` (takeoff, hold,
  land, return setpoints), :mod:`~sitl_mock.geofence`, :mod:`~sitl_mock.params`,
  :mod:`~sitl_mock.setpoints` (type_mask decoding, stream rate),
  :mod:`~sitl_mock.events` (event log and counters);
* MAVLink: :mod:`~sitl_mock.mavlink_io` (UDP endpoint, pymavlink codec, signing),
  :mod:`~sitl_mock.mavlink_server` (commands, parameters, setpoints, vision,
  time), :mod:`~sitl_mock.telemetry` (streams and rates),
  :mod:`~sitl_mock.protocol_version`;
* the vehicle: :mod:`~sitl_mock.vehicle_config`, :mod:`~sitl_mock.physics`,
  :mod:`~sitl_mock.control`, :mod:`~sitl_mock.natnet` (vehicle file, slung-load
  physics, PX4-like cascaded control, NatNet 4.1 emitter);
* composition: :mod:`~sitl_mock.vehicle` (:class:`MockVehicle`),
  :mod:`~sitl_mock.clock` (real time, lockstep, stepped), :mod:`~sitl_mock.faults`,
  :mod:`~sitl_mock.mocap_link`;
* the other end of the link: :mod:`~sitl_mock.mavlink_client`,
  :mod:`~sitl_mock.peer` (a minimal lockstep companion),
  :mod:`~sitl_mock.conformance`;
* speed: :mod:`~sitl_mock.native` (the per-frame modules compiled by mypyc at
  install, and the guard that runs them from source when a build is stale).
"""

from sitl_mock.native import install_guard as _install_guard

_install_guard()

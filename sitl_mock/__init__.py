"""sitl_mock: a PX4-like mock quadrotor with a slung load, on real MAVLink 2 and NatNet.

An independent peer of the companion (it imports neither ``companion`` nor
``policies``). Start one with :class:`sitl_mock.vehicle.MockVehicle` (Python API)
or the ``sitl-mock`` command (:mod:`sitl_mock.cli`); check any MAVLink vehicle
with :func:`sitl_mock.conformance.check_vehicle`.
"""

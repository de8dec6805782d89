"""The homolift onboard daemon: motion capture in, state estimation, the homogenized
nominal policy, offboard setpoints out over MAVLink, a safety supervisor and flight logs.

The I/O edges live in :mod:`companion.mocap` (NatNet and ``motioncapture`` adapters),
:mod:`companion.link` (MAVLink over asyncio UDP, or MAVSDK for PX4) and
:mod:`companion.logs` (``.tlog`` and the per-frame columnar log); values shared
between tasks go through :class:`companion.latest.Latest`.
"""

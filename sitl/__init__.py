"""A lightweight multi-vehicle MAVLink simulator with an RSSI payload.

Modules, pure first:

- :mod:`sitl.world`: the ``--world`` JSON file -> :class:`planner.types.World`
- :mod:`sitl.radio`: path-loss forward model (paper eq. 1) with seeded noise
- :mod:`sitl.battery`, :mod:`sitl.vehicle`: energy and point-mass flight steps
- :mod:`sitl.mission_server`: the vehicle side of the mission protocol
- :mod:`sitl.modes`: ArduPilot / PX4 mode numbering
- :mod:`sitl.autopilot`: one vehicle's MAVLink behaviour (no sockets)
- :mod:`sitl.faults`: link fault injection
- :mod:`sitl.endpoint`: one vehicle's end of a link: frames, duplicates,
  decoding, signing, counters (no sockets)
- :mod:`sitl.proximity`: the closest approach of two vehicles, from the truth
- :mod:`sitl.server`: the UDP loop; :mod:`sitl.cli`: ``python -m sitl``

The test tooling that starts a simulator and talks to it lives in
``tests/sitl_harness.py``, not here.
"""

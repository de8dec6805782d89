# Soak (issue 9): about 2.5 simulated hours of lockstep trials with random faults, in one process.
# Run:  python -m flights.soak flights/soak.yaml --json soak.json      (46 min of wall time here)
# Each trial draws 1 to 3 faults from `faults` (the pool) with a generator seeded by `seed`: kind and
# value kept, a random flight phase, the duration scaled by a factor in [0.5, 2] (flights/soak.py).
# `companion fly flights/soak.yaml --sim` would instead apply the whole pool to every trial.
schema_version: 1
name: soak
description: Lockstep soak with random faults; memory and file descriptors flat, no lost frames, defined endings.
policy: slung_load_accel
setpoint_mode: trajectory
cables_m: [0.5, 0.75, 1.0]
trials: 420
seed: 9000
mocap_noise_m: 0.0005
attitude_lag_s: 0.05
attitude_delay_s: 0.01
faults:
  - {kind: mocap_dropout, at_phase: swing, duration_s: 0.05}
  - {kind: mocap_dropout, at_phase: swing, duration_s: 0.5}
  - {kind: mocap_dropout, at_phase: settle, duration_s: 2.0}
  - {kind: mocap_freeze, at_phase: swing, duration_s: 0.2}
  - {kind: link_loss, at_phase: swing, duration_s: 0.5}
  - {kind: link_loss, at_phase: swing, duration_s: 4.0}
  - {kind: packet_loss, at_phase: takeoff, value: 0.02}
  - {kind: corrupt_bytes, at_phase: takeoff, value: 0.02}
  - {kind: cable_change, at_phase: settle, value: 0.8}
  - {kind: nan_policy, at_phase: swing, duration_s: 0.5}

# Fault campaign (issue 9). A campaign file whose `faults` are the cases: fly each alone with
#   companion faults flights/faults.yaml --sim --json faults.json --markdown faults.md
# (one one-trial campaign per fault). `companion fly` would apply all of them to every trial at once,
# which it refuses here: nan_policy needs the daemon in the trial's process, kill_companion a separate one.
# Each fault fires at the first frame the companion is in `at_phase` (a SIGKILL 1 s into it) and
# lasts `duration_s` of simulation time (0: to the end); `value` is the packet loss / corruption
# probability per datagram or the new cable length [m]. The expected reactions are derived from the
# thresholds the trial flies with (flights/fault_report.py): hold after 25 frames (0.1 s) without the
# drone in take-off .. swing, land after 1.5 s; link lost after 3 s without a HEARTBEAT; the vehicle's
# offboard failsafe after COM_OF_LOSS_T = 1 s without setpoints, its action after COM_FAIL_ACT_T = 5 s.
schema_version: 1
name: faults
description: Mocap dropouts of 20 ms, 100 ms, 500 ms and 2 s at each phase; link loss 0.2, 1.5, 10 s; packet loss 1, 10, 30
  %; corrupted bytes; SIGKILL mid-swing; cable change in flight; a NaN-emitting policy.
policy: slung_load_accel
setpoint_mode: trajectory
cables_m: [0.5]
trials: 1
seed: 21
mocap_noise_m: 0.0005
attitude_lag_s: 0.05
attitude_delay_s: 0.01
faults:
- {kind: mocap_dropout, at_phase: takeoff, duration_s: 0.02}
- {kind: mocap_dropout, at_phase: go_to_start, duration_s: 0.02}
- {kind: mocap_dropout, at_phase: settle, duration_s: 0.02}
- {kind: mocap_dropout, at_phase: swing, duration_s: 0.02}
- {kind: mocap_dropout, at_phase: hold, duration_s: 0.02}
- {kind: mocap_dropout, at_phase: land, duration_s: 0.02}
- {kind: mocap_dropout, at_phase: takeoff, duration_s: 0.1}
- {kind: mocap_dropout, at_phase: go_to_start, duration_s: 0.1}
- {kind: mocap_dropout, at_phase: settle, duration_s: 0.1}
- {kind: mocap_dropout, at_phase: swing, duration_s: 0.1}
- {kind: mocap_dropout, at_phase: hold, duration_s: 0.1}
- {kind: mocap_dropout, at_phase: land, duration_s: 0.1}
- {kind: mocap_dropout, at_phase: takeoff, duration_s: 0.5}
- {kind: mocap_dropout, at_phase: go_to_start, duration_s: 0.5}
- {kind: mocap_dropout, at_phase: settle, duration_s: 0.5}
- {kind: mocap_dropout, at_phase: swing, duration_s: 0.5}
- {kind: mocap_dropout, at_phase: hold, duration_s: 0.5}
- {kind: mocap_dropout, at_phase: land, duration_s: 0.5}
- {kind: mocap_dropout, at_phase: takeoff, duration_s: 2.0}
- {kind: mocap_dropout, at_phase: go_to_start, duration_s: 2.0}
- {kind: mocap_dropout, at_phase: settle, duration_s: 2.0}
- {kind: mocap_dropout, at_phase: swing, duration_s: 2.0}
- {kind: mocap_dropout, at_phase: hold, duration_s: 2.0}
- {kind: mocap_dropout, at_phase: land, duration_s: 2.0}
- {kind: link_loss, at_phase: swing, duration_s: 0.2}
- {kind: link_loss, at_phase: swing, duration_s: 1.5}
- {kind: link_loss, at_phase: swing, duration_s: 10.0}
- {kind: packet_loss, at_phase: takeoff, value: 0.01}
- {kind: packet_loss, at_phase: takeoff, value: 0.1}
- {kind: packet_loss, at_phase: takeoff, value: 0.3}
- {kind: corrupt_bytes, at_phase: takeoff, value: 0.05}
- {kind: kill_companion, at_phase: swing}
- {kind: cable_change, at_phase: settle, value: 0.75}
- {kind: nan_policy, at_phase: swing}

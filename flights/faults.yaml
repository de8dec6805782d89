# Fault campaign (issue 9): every case is one lockstep trial of the base campaign with one fault.
# Fly:  companion faults flights/faults.yaml --sim --json faults.json --markdown faults.md
# expect: the supervisor's first AbortReason value after the fault (none: it flies on);
# expect_vehicle: the vehicle's first failsafe (PX4-like: offboard = COM_OF_LOSS_T without
# setpoints, position = external vision silent for 0.5 s in flight). Thresholds: hold after
# safety.stale_frames_hold = 25 frames (0.1 s at 250 Hz) without the drone in an active phase
# (take-off .. swing), land after stale_s_land = 1.5 s; link lost after link_lost_after_s = 3 s.
schema_version: 1
name: faults
description: Mocap dropouts at each phase, link loss, packet loss, corrupted bytes, SIGKILL, cable change, NaN policy.
campaign:
  schema_version: 1
  name: faults
  policy: slung_load_accel
  setpoint_mode: trajectory
  cables_m: [0.5]
  trials: 1
  seed: 21
  mocap_noise_m: 0.0005
  attitude_lag_s: 0.05
  attitude_delay_s: 0.01
cases:
  - name: mocap_dropout_20ms_takeoff
    fault: {kind: mocap_dropout, at_phase: takeoff, duration_s: 0.02}
    expect: [none]
    expect_vehicle: [none]
  - name: mocap_dropout_20ms_go_to_start
    fault: {kind: mocap_dropout, at_phase: go_to_start, duration_s: 0.02}
    expect: [none]
    expect_vehicle: [none]
  - name: mocap_dropout_20ms_settle
    fault: {kind: mocap_dropout, at_phase: settle, duration_s: 0.02}
    expect: [none]
    expect_vehicle: [none]
  - name: mocap_dropout_20ms_swing
    fault: {kind: mocap_dropout, at_phase: swing, duration_s: 0.02}
    expect: [none]
    expect_vehicle: [none]
  - name: mocap_dropout_20ms_hold
    fault: {kind: mocap_dropout, at_phase: hold, duration_s: 0.02}
    expect: [none]
    expect_vehicle: [none]
  - name: mocap_dropout_20ms_land
    fault: {kind: mocap_dropout, at_phase: land, duration_s: 0.02}
    expect: [none]
    expect_vehicle: [none]
  - name: mocap_dropout_100ms_takeoff
    fault: {kind: mocap_dropout, at_phase: takeoff, duration_s: 0.1}
    expect: [none, mocap_stale]
    expect_vehicle: [none]
  - name: mocap_dropout_100ms_go_to_start
    fault: {kind: mocap_dropout, at_phase: go_to_start, duration_s: 0.1}
    expect: [none, mocap_stale]
    expect_vehicle: [none]
  - name: mocap_dropout_100ms_settle
    fault: {kind: mocap_dropout, at_phase: settle, duration_s: 0.1}
    expect: [none, mocap_stale]
    expect_vehicle: [none]
  - name: mocap_dropout_100ms_swing
    fault: {kind: mocap_dropout, at_phase: swing, duration_s: 0.1}
    expect: [none, mocap_stale]
    expect_vehicle: [none]
  - name: mocap_dropout_100ms_hold
    fault: {kind: mocap_dropout, at_phase: hold, duration_s: 0.1}
    expect: [none]
    expect_vehicle: [none]
  - name: mocap_dropout_100ms_land
    fault: {kind: mocap_dropout, at_phase: land, duration_s: 0.1}
    expect: [none]
    expect_vehicle: [none]
  - name: mocap_dropout_500ms_takeoff
    fault: {kind: mocap_dropout, at_phase: takeoff, duration_s: 0.5}
    expect: [mocap_stale]
    expect_vehicle: [none, position]
  - name: mocap_dropout_500ms_go_to_start
    fault: {kind: mocap_dropout, at_phase: go_to_start, duration_s: 0.5}
    expect: [mocap_stale]
    expect_vehicle: [none, position]
  - name: mocap_dropout_500ms_settle
    fault: {kind: mocap_dropout, at_phase: settle, duration_s: 0.5}
    expect: [mocap_stale]
    expect_vehicle: [none, position]
  - name: mocap_dropout_500ms_swing
    fault: {kind: mocap_dropout, at_phase: swing, duration_s: 0.5}
    expect: [mocap_stale]
    expect_vehicle: [none, position]
  - name: mocap_dropout_500ms_hold
    fault: {kind: mocap_dropout, at_phase: hold, duration_s: 0.5}
    expect: [none]
    expect_vehicle: [none, position]
  - name: mocap_dropout_500ms_land
    fault: {kind: mocap_dropout, at_phase: land, duration_s: 0.5}
    expect: [none]
    expect_vehicle: [none, position]
  - name: mocap_dropout_2s_takeoff
    fault: {kind: mocap_dropout, at_phase: takeoff, duration_s: 2.0}
    expect: [mocap_stale]
    expect_vehicle: [position]
  - name: mocap_dropout_2s_go_to_start
    fault: {kind: mocap_dropout, at_phase: go_to_start, duration_s: 2.0}
    expect: [mocap_stale]
    expect_vehicle: [position]
  - name: mocap_dropout_2s_settle
    fault: {kind: mocap_dropout, at_phase: settle, duration_s: 2.0}
    expect: [mocap_stale]
    expect_vehicle: [position]
  - name: mocap_dropout_2s_swing
    fault: {kind: mocap_dropout, at_phase: swing, duration_s: 2.0}
    expect: [mocap_stale]
    expect_vehicle: [position]
  - name: mocap_dropout_2s_hold
    fault: {kind: mocap_dropout, at_phase: hold, duration_s: 2.0}
    expect: [none]
    expect_vehicle: [position]
  - name: mocap_dropout_2s_land
    fault: {kind: mocap_dropout, at_phase: land, duration_s: 2.0}
    expect: [none]
    expect_vehicle: [position]
  - name: link_loss_0.2s_swing
    fault: {kind: link_loss, at_phase: swing, duration_s: 0.2}
    expect: [none]
    expect_vehicle: [none]
  - name: link_loss_1.5s_swing
    fault: {kind: link_loss, at_phase: swing, duration_s: 1.5}
    expect: [none]
    expect_vehicle: [offboard]
  - name: link_loss_10s_swing
    fault: {kind: link_loss, at_phase: swing, duration_s: 10.0}
    expect: [link_lost]
    expect_vehicle: [offboard]
  - name: packet_loss_1pct
    fault: {kind: packet_loss, at_phase: takeoff, value: 0.01}
    expect: [none]
    expect_vehicle: [none]
  - name: packet_loss_10pct
    fault: {kind: packet_loss, at_phase: takeoff, value: 0.1}
    expect: [none]
    expect_vehicle: [none]
  - name: packet_loss_30pct
    fault: {kind: packet_loss, at_phase: takeoff, value: 0.3}
    expect: [none, link_lost]
    expect_vehicle: [none]
  - name: corrupt_bytes_5pct
    fault: {kind: corrupt_bytes, at_phase: takeoff, value: 0.05}
    expect: [none]
    expect_vehicle: [none]
  - name: kill_companion_mid_swing
    fault: {kind: kill_companion, at_phase: swing}
    expect: [none]
    expect_vehicle: [offboard]
  - name: cable_change_0.75m_settle
    fault: {kind: cable_change, at_phase: settle, value: 0.75}
    expect: [none]
    expect_vehicle: [none]
  - name: nan_policy_swing
    fault: {kind: nan_policy, at_phase: swing}
    expect: [none]
    expect_vehicle: [none]

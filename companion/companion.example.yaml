# homolift companion: example configuration (every key shown with its default).
# Run with:  companion run --config companion/companion.example.yaml
# Unknown keys are rejected; every error names the key path. Units are SI and in the names.
schema_version: 1

mocap:                        # OptiTrack NatNet (Motive) input
  server_address: 127.0.0.1   # Motive's address
  local_address: 127.0.0.1    # interface to bind
  multicast_address: null     # e.g. 239.255.42.99 for Motive's multicast; null = unicast
  command_port: 1510          # NatNet command port on the server
  data_port: 1511             # NatNet data port (frames)
  rate_hz: 250.0              # expected frame rate (the paper's OptiTrack); staleness counts frames of this period
  up_axis: y                  # y (Motive default, Y-up) or z; Y-up -> NED is x = x, y = z, z = -y
  drone_body: drone           # rigid body name of the drone ...
  drone_id: null              # ... or its streaming ID (wins when given)
  load_body: load             # rigid body (or marker set) name of the load
  load_id: null
  load_source: rigid_body     # rigid_body, or markers (the centroid of the load's markers)
  first_frame_timeout_s: 5.0  # bounded wait for the first frame

link:                         # MAVLink to the autopilot
  url: udpin:127.0.0.1:14540  # udpin:HOST:PORT listens (PX4 SITL sends here); udpout:HOST:PORT sends
  backend: pymavlink          # pymavlink (asyncio + pymavlink codec) or mavsdk (PX4 only, cannot sign)
  system_id: 1                # our system id (the autopilot's, as PX4 expects of its companion)
  component_id: 191           # MAV_COMP_ID_ONBOARD_COMPUTER
  target_system: null        # the autopilot's system id; null = the first autopilot heard
  target_component: 1
  heartbeat_hz: 1.0           # own HEARTBEAT as MAV_TYPE_ONBOARD_CONTROLLER
  connect_timeout_s: 10.0     # bounded wait for the autopilot's first HEARTBEAT
  command_timeout_s: 1.0      # per COMMAND_ACK, then retry
  command_retries: 3
  link_lost_after_s: 3.0      # no autopilot HEARTBEAT this long = link lost (the autopilot's failsafe acts)
  signing_key_file: null      # 32-byte key file (raw or hex); signing is on whenever a key is given
  check_failsafe_params: true # refuse to fly unless COM_OF_LOSS_T / COM_OBL_RC_ACT make offboard loss safe
  vision_rate_hz: 40.0        # drone pose to the autopilot as VISION_POSITION_ESTIMATE (EKF2 wants 30-50 Hz)

vehicle:                      # the Quanser QDrone of the paper
  drone_mass_kg: 0.85         # M
  load_mass_kg: 0.062         # m (the steel payload); mass ratio mu = m / (M + m)
  cable_length_m: 0.5         # expected cable (used as is only with policy.cable_length_source: configured)
  attachment_offset_body_m: [0.0, 0.0, 0.0]  # cable attachment in body FRD from the rigid body origin
  hover_thrust_nd: 0.5        # normalized thrust holding drone + load (attitude mode)
  takeoff_altitude_m: 1.5     # climb above the take-off point
  takeoff_speed_m_s: 0.5
  max_speed_m_s: 2.0          # transfers (go to start)

policy:
  name: slung_load_accel      # artifact under policies/zoo
  mode: trajectory            # trajectory (position+velocity+acceleration) or attitude (quaternion+thrust)
  cable_length_source: geometric  # geometric (markers), dynamic (RLS on the swing) or configured
  zoo_dir: null               # another artifact folder (default: the shipped policies/zoo)

mission:
  swing_axis_ned: [1.0, 0.0, 0.0]        # horizontal direction of motion
  target_load_ned_m: [1.10355, 0.0, -1.14645]  # where the load should be at its first swing
  target_offset_nd: [2.2071067811865475, 0.7071067811865476]  # target from the drone start, in units of l (along, down)
  settle_swing_rad: 0.02      # settled: both swing angles below this ...
  settle_dwell_s: 0.5         # ... for a full swing period, and at least this long (the swing is actively damped)
  settle_timeout_s: 20.0      # give up (hold, land) when the swing has not settled after this long ...
  settle_timeout_periods: 15.0  # ... or this many swing periods 2 pi sqrt(l/g), whichever is longer (go-to-start too)
  swing_duration_tau: 25.0    # policy phase, in normalized time (physical: x sqrt(l/g))
  hold_s: 2.0                 # hold before landing (also after an abort)
  arrive_radius_m: 0.05       # start point reached within this (and 0.1 m/s)

safety:
  geofence:                   # box in local NED; setpoints are clamped inside, a drone outside = hold
    min_ned_m: [-3.0, -3.0, -3.0]
    max_ned_m: [3.0, 3.0, 0.5]
  geofence_margin_m: 0.1
  tilt_max_deg: 35.0          # commanded tilt limit; beyond it + 10 deg the supervisor holds
  stale_frames_hold: 25       # frames without the drone before holding on the last good estimate
  stale_s_land: 1.5           # seconds without the drone before landing
  validity_margin: 0.0        # shrink the policy's validity ranges by this fraction on each side
  min_cable_confidence: 0.5   # a cable estimate below this confidence is not flown
  shutdown_timeout_s: 20.0    # bound on hold + land after SIGINT/SIGTERM

logs:
  dir: logs                   # one sub-folder per run: flight.tlog and the per-frame log
  tlog: true
  framelog: true
  flush_interval_s: 0.05      # a SIGKILL loses about this much of the frame log at worst

status:                       # JSON snapshots for `companion dashboard`
  enabled: true
  address: udp:127.0.0.1:14660  # or unix:/run/homolift/status.sock
  rate_hz: 10.0

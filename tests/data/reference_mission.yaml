# Copied verbatim from ../shared/examples/mission.yaml (the DESIGN.md section 7 reference) so that CI,
# which clones only this repository, can test it; tests/test_mission.py checks the two stay equal.
# Reference mission file: the configuration contract of DESIGN.md section 7, every key shown.
# The seed paper's oncoming-intruder case (own aircraft east-bound at 170 m/s, r = 100 m).
name: oncoming-170
origin: {lat_deg: 13.0213, lon_deg: 77.5670, alt_m: 900.0}   # NED origin, metres above mean sea level

sim:                       # read by the mock autopilot only
  dt_s: 0.01               # physics step
  duration_s: 50.0
  telemetry_hz: 50         # ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE_TARGET
  adsb_hz: 2               # ADSB_VEHICLE, per traffic aircraft
  lockstep: true
  offboard_timeout_s: 1.0  # no fresh RTA setpoint for this long: fly own setpoints, count a failsafe

vehicle:
  initial: {position_ned_m: [0, 0, -1000], roll_deg: 0, pitch_deg: 0, yaw_deg: 90, speed_mps: 170}
  radius_m: 10
  limits:
    accel_mps2: [-10, 10]
    roll_rate_dps: [-90, 90]
    pitch_rate_dps: [-30, 30]
    speed_mps: [90, 250]
    bank_deg: 60
    pitch_deg: 30
    altitude_m: [100, 6000]          # floor and ceiling, metres above the origin
  thrust: {trim: 0.5, accel_at_zero_mps2: -10, accel_at_full_mps2: 10}

mission:
  speed_mps: 170
  waypoints_ned_m: [[0, 0, -1000], [0, 12000, -1000]]

traffic:                   # aircraft the autopilot broadcasts as ADS-B; the RTA learns them only from ADSB_VEHICLE
  - icao: 0xA1B2C3
    callsign: TRF001
    position_ned_m: [0, 3000, -1001]
    velocity_ned_mps: [0, -100, 0]
    radius_m: 60           # true size, used by the autopilot's collision check

obstacles:                 # static objects both sides know from the map
  - {kind: sphere, center_ned_m: [0, 9000, -1000], radius_m: 60}
  - {kind: cylinder, center_ne_m: [2500, 6000], radius_m: 40, top_m: 400}   # top: metres above the origin

rta:
  filter: c3bf             # none | c3bf | c3bf-backstep | molnar
  gamma: 1.0
  lambda: 1.0e-4           # backstepping scale
  margin_m: 30             # d_s; r = r_obs + r_uav + d_s
  traffic_radius_m: 60     # radius assumed for ADS-B traffic
  weights: [1, 1, 1]       # on (A_T, P, Q)
  slack_weight: 1.0e+6
  horizon_s: 60            # barriers enter the QP only for objects this close in time
  stale_after_s: 0.5       # own-state messages older than this: emit nothing, report
  track_timeout_s: 5.0     # drop an ADS-B track not heard for this long

mavlink:
  autopilot_url: udpin:127.0.0.1:14560   # where the mock autopilot listens
  rta_url: udpout:127.0.0.1:14560        # how the daemon reaches it
  system_id: 1
  autopilot_component_id: 1
  rta_component_id: 191
  signing_key_file: null                 # path to a 32-byte key; null: signing off

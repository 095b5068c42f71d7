# Small fixed-wing UAV (25 m/s), vertical crossing: an intruder climbs at 19 m/s from 441 m below.
# Ceiling raised to 1200 m so the whole encounter fits above the 30 m floor.
name: uav-vertical-25
origin: {lat_deg: 47.3977, lon_deg: 8.5456, alt_m: 488.0}
sim: {dt_s: 0.01, duration_s: 50.0, telemetry_hz: 50, adsb_hz: 2, lockstep: true, offboard_timeout_s: 1.0}
vehicle:
  initial: {position_ned_m: [0, 0, -550], roll_deg: 0, pitch_deg: 0, yaw_deg: 90, speed_mps: 25}
  radius_m: 1.5
  limits:
    accel_mps2: [-3, 3]
    roll_rate_dps: [-60, 60]
    pitch_rate_dps: [-20, 20]
    speed_mps: [15, 35]
    bank_deg: 45
    pitch_deg: 25
    altitude_m: [30, 1200]
  thrust: {trim: 0.45, accel_at_zero_mps2: -3, accel_at_full_mps2: 3}
mission:
  speed_mps: 25
  waypoints_ned_m: [[0, 0, -550], [0, 5000, -550]]
traffic:
  - {icao: 0xB20003, callsign: UAVVRT, position_ned_m: [0, 0, -109], velocity_ned_mps: [0, 25, -19.1], radius_m: 15}
rta: {filter: c3bf, gamma: 1.0, lambda: 1.0e-4, margin_m: 13.5, traffic_radius_m: 15, weights: [1, 1, 1], slack_weight: 1.0e+6, horizon_s: 30, stale_after_s: 0.5, track_timeout_s: 5.0}

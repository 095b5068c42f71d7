# Seed paper, oncoming intruder: own aircraft east-bound at 170 m/s, intruder head-on at 100 m/s.
# Collision radius r = 60 (traffic) + 10 (own) + 30 (margin) = 100 m. Altitudes shifted by -1000 m.
name: seed-oncoming-170
origin: {lat_deg: 13.0213, lon_deg: 77.5670, alt_m: 900.0}
sim: {dt_s: 0.01, duration_s: 50.0, telemetry_hz: 50, adsb_hz: 2, lockstep: true, offboard_timeout_s: 1.0}
vehicle:
  initial: {position_ned_m: [0, 0, -999], roll_deg: 0, pitch_deg: 0, yaw_deg: 90, speed_mps: 170}
  radius_m: 10
  limits:
    accel_mps2: [-10, 10]
    roll_rate_dps: [-90, 90]
    pitch_rate_dps: [-30, 30]
    speed_mps: [90, 250]
    bank_deg: 60
    pitch_deg: 30
    altitude_m: [100, 6000]
  thrust: {trim: 0.5, accel_at_zero_mps2: -10, accel_at_full_mps2: 10}
mission:
  speed_mps: 170
  waypoints_ned_m: [[0, 0, -999], [0, 20000, -999]]
traffic:
  - {icao: 0xA10001, callsign: ONCOMING, position_ned_m: [0, 3000, -1001], velocity_ned_mps: [0, -100, 0], radius_m: 60}
rta: {filter: c3bf, gamma: 1.0, lambda: 1.0e-4, margin_m: 30, traffic_radius_m: 60, weights: [1, 1, 1], slack_weight: 1.0e+6, horizon_s: 60, stale_after_s: 0.5, track_timeout_s: 5.0}

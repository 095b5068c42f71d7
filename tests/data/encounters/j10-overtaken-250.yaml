# overtaken by a 250 m/s aircraft
name: j10-overtaken-250
origin: {lat_deg: 13.0213, lon_deg: 77.567, alt_m: 900.0}
sim: {dt_s: 0.01, duration_s: 40.0, telemetry_hz: 50, adsb_hz: 2, lockstep: true,
  offboard_timeout_s: 1.0}
vehicle:
  initial:
    position_ned_m: &id001 [0.0, 0.0, -3000]
    roll_deg: 0
    pitch_deg: 0
    yaw_deg: 90
    speed_mps: 120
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
  speed_mps: 120
  waypoints_ned_m:
  - *id001
  - [0.0, 14400, -3000]
traffic:
- icao: 12582913
  position_ned_m: [3.0, -2600.0, -3002.0]
  velocity_ned_mps: [0.0, 250.0, 0.0]
  radius_m: 60
obstacles: []
rta: {filter: c3bf, margin_m: 30, traffic_radius_m: 60, horizon_s: 60}

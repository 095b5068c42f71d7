# waypoint turn north at 500 m onto southbound traffic
name: s13-turn-traffic-25
origin: {lat_deg: 47.3977, lon_deg: 8.5456, alt_m: 488.0}
sim: {dt_s: 0.01, duration_s: 45.0, telemetry_hz: 50, adsb_hz: 2, lockstep: true,
  offboard_timeout_s: 1.0}
vehicle:
  initial:
    position_ned_m: [0.0, 0.0, -150]
    roll_deg: 0
    pitch_deg: 0
    yaw_deg: 90
    speed_mps: 25
  radius_m: 1.5
  limits:
    accel_mps2: [-3, 3]
    roll_rate_dps: [-60, 60]
    pitch_rate_dps: [-20, 20]
    speed_mps: [12, 40]
    bank_deg: 45
    pitch_deg: 25
    altitude_m: [30, 400]
  thrust: {trim: 0.45, accel_at_zero_mps2: -3, accel_at_full_mps2: 3}
mission:
  speed_mps: 25
  waypoints_ned_m:
  - [0, 0, -150]
  - [0, 500, -150]
  - [3000, 500, -150]
traffic:
- icao: 12648449
  position_ned_m: [736, 540, -153]
  velocity_ned_mps: [-15, 0, 0]
  radius_m: 15
obstacles: []
rta: {filter: c3bf, margin_m: 13.5, traffic_radius_m: 15, horizon_s: 30}

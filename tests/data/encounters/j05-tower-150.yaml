# tower r100, 30 m left, not over-flyable
name: j05-tower-150
origin: {lat_deg: 13.0213, lon_deg: 77.567, alt_m: 900.0}
sim: {dt_s: 0.01, duration_s: 40.0, telemetry_hz: 50, adsb_hz: 2, lockstep: true,
  offboard_timeout_s: 1.0}
vehicle:
  initial:
    position_ned_m: &id001 [0.0, 0.0, -1500]
    roll_deg: 0
    pitch_deg: 0
    yaw_deg: 90
    speed_mps: 150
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
  speed_mps: 150
  waypoints_ned_m:
  - *id001
  - [0.0, 18000, -1500]
traffic: []
obstacles:
- kind: cylinder
  center_ne_m: [30, 3000]
  radius_m: 100
  top_m: 7000
rta: {filter: c3bf, margin_m: 30, traffic_radius_m: 100, horizon_s: 60}

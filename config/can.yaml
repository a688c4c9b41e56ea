# CAN configuration of the autopilot (boat side). docs/can.md describes every key;
# docs/deployment.md the bus on the boat. Unknown keys are errors.
bus:
  # socketcan (can0 on the boat, vcan0 in SITL) | remote (local gateway) | virtual (one process)
  interface: socketcan
  channel: can0
dbc: explorer.dbc            # relative to this file
thruster_driver:
  command_period_s: 0.05     # 20 Hz command frames (>= controller rate, 5 inside the watchdog)
  status_timeout_s: 0.3      # a drive without valid status for this long is in fault
  max_delta_counter: 1       # E2E: any counter gap rejects the frame (docs/can.md)
  heartbeat_period_s: 1.0
nav_driver:
  time_base: receiver        # boat: time of validity = arrival time - latency_s
  sim_epoch_utc: "2026-01-01T00:00:00Z"
  cog_sog_window_s: 0.3      # pair a 129025 with a 129026 at most this far apart
  # Not carried by the rapid-update PGNs: the GNSS receiver's data-sheet claims.
  gnss:
    fix_type: FIX_3D
    satellites_used: 12
    hdop: 0.9
    eph_m: 1.5
    sigma_sog_m_s: 0.05
    sigma_cog_rad: 0.02
  heading_sigma_rad: 0.01
  yaw_rate_sigma_rad_s: 0.005
  position:     {latency_s: 0.0, stale_after_s: 0.5, source_address: null}
  cog_sog:      {latency_s: 0.0, stale_after_s: 0.5, source_address: null}
  heading:      {latency_s: 0.0, stale_after_s: 0.5, source_address: null}
  rate_of_turn: {latency_s: 0.0, stale_after_s: 0.5, source_address: null}
  system_time:  {latency_s: 0.0, stale_after_s: 2.0, source_address: null}

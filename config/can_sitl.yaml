# CAN configuration of the autopilot when it runs against the usv-sitl plant process on the
# local gateway: the same keys as can.yaml; simulation time comes from System Time frames.
bus:
  interface: remote
  host: 127.0.0.1
  port: 54701
dbc: explorer.dbc
thruster_driver:
  command_period_s: 0.05
  status_timeout_s: 0.3
  max_delta_counter: 1
  heartbeat_period_s: 1.0
nav_driver:
  time_base: system_time     # t_s from the SID-matched System Time (docs/can.md)
  sim_epoch_utc: "2026-01-01T00:00:00Z"
  cog_sog_window_s: 0.3

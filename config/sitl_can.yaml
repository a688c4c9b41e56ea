# CAN configuration of the usv-sitl plant process (docs/can.md). Unknown keys are errors.
bus:
  interface: remote          # the local gateway; socketcan + channel vcan0 where the kernel has CAN
  host: 127.0.0.1
  port: 54701
dbc: explorer.dbc
drives:
  watchdog_period_s: 0.25    # thrust -> 0 this long after the last valid command (<= 0.3 s)
  status_period_s: 0.05      # each drive's status frame, 20 Hz
  max_delta_counter: 1       # E2E: any counter gap rejects the frame
sensors:
  sim_epoch_utc: "2026-01-01T00:00:00Z"   # must equal nav_driver.sim_epoch_utc (can_sitl.yaml)
  gnss_address: 0x40
  compass_address: 0x41
  gyro_address: 0x42

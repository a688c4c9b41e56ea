# Example open-loop schedule for `usv-sim open-loop config/schedules/example.yaml`.
# Piecewise-constant commands; every key required, unknown keys are errors (sitl/schedule.py).
# Rudder angles are thrust-vector angles, positive towards starboard (turns the bow to port).
duration_s: 120.0          # s
sample_period_s: 0.1       # s; command and record period (multiple of integration_step_s)
initial_surge_m_s: 0.0     # m/s
segments:
  - t_start_s: 0.0         # accelerate straight at half thrust
    thrust_port_N: 3000.0
    thrust_stbd_N: 3000.0
    rudder_port_deg: 0.0
    rudder_stbd_deg: 0.0
  - t_start_s: 40.0        # differential thrust: a slow turn to port (no rudder)
    thrust_port_N: 2000.0
    thrust_stbd_N: 4000.0
    rudder_port_deg: 0.0
    rudder_stbd_deg: 0.0
  - t_start_s: 70.0        # rudders 15° to starboard: a tighter turn to port
    thrust_port_N: 3000.0
    thrust_stbd_N: 3000.0
    rudder_port_deg: 15.0
    rudder_stbd_deg: 15.0
  - t_start_s: 95.0        # stop: reverse thrust, rudders centred
    thrust_port_N: -2500.0
    thrust_stbd_N: -2500.0
    rudder_port_deg: 0.0
    rudder_stbd_deg: 0.0

# Baseline tracking controllers of issue 3 (docs/baselines.md). PROVISIONAL values before tuning.
controller_baselines:
  asmc:
    period_s: 0.1
    approach_speed_along_m_s: 1.5
    approach_distance_along_m: 10.0
    approach_speed_cross_m_s: 1.0
    approach_distance_cross_m: 10.0
    ahead_speed_floor_nondim: 0.3
    sideslip_speed_floor_m_s: 0.5
    surge_lambda_per_s: 0.2
    heading_lambda_per_s: 0.5
    surge_reaching_gain_per_s: 0.5
    yaw_reaching_gain_per_s: 0.5
    surge_boundary_layer_m_s: 0.2
    yaw_boundary_layer_rad_s: 0.05
    surge_switch_gain_min_m_s2: 0.01
    surge_switch_gain_max_m_s2: 0.5
    yaw_switch_gain_min_rad_s2: 0.001
    yaw_switch_gain_max_rad_s2: 0.05
    surge_adapt_rate_per_s2: 1.0
    yaw_adapt_rate_per_s2: 0.5
    adapt_leakage_per_s: 0.05
    surge_integral_limit_m: 50.0
    heading_integral_limit_rad_s: 20.0
  los_pid:
    period_s: 0.1
    lookahead_min_m: 5.0
    lookahead_time_s: 2.0
    ilos_gain_nondim: 0.2
    ilos_integral_limit_m: 50.0
    along_track_gain_per_s: 0.2
    along_track_integral_time_s: 50.0
    along_track_speed_limit_m_s: 1.0
    max_speed_m_s: 9.0
    speed_bandwidth_rad_s: 0.5
    speed_integral_time_s: 10.0
    speed_integral_limit_N: 5000.0
    heading_gain_per_s: 0.3
    max_lateral_accel_m_s2: 0.3
    max_turn_accel_rad_s2: 1.0
    yaw_rate_bandwidth_rad_s: 1.0
    yaw_rate_integral_time_s: 5.0
    yaw_rate_integral_limit_Nm: 40000.0
    sideslip_gain_kg: 9000.0

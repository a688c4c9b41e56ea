# Guidance: mission items → the reference vessel the RDO-MPC (or the LOS + PID fallback) tracks.
# autopilot/guidance/config.py validates every key; docs/guidance.md derives the choices. The
# paper (Section 2.2) only says the controller tracks a virtual reference vessel; everything here
# is ours.

turning:
  # Share of the attainable yaw moment (Table 2 ∩ the thrusters, the controller's box) a planned
  # steady turn may use; the rest is left to the feedback, which must hold the directionally
  # unstable sway–yaw mode and the disturbances (docs/guidance.md, "Minimum turn radius").
  yaw_moment_fraction: 0.5
  min_radius_m: 10.0        # m; never tighter than about one hull length (9.65 m)
  max_yaw_rate_rad_s: 0.3   # rad/s; scan limit of the steady-turn table (and a hard cap)
  # Lateral acceleration in a planned turn, U²/R ≤ this: slows the reference in tight turns.
  max_lateral_accel_m_s2: 0.4
  # deg; steady-turn sideslip the reference (v_d = 0) may leave to the controller as a heading
  # error. Measured: with only the yaw-moment and lateral-acceleration bounds the 2 m/s corners
  # are 10 m (β ≈ 19°) and both controllers overshoot them by ≈ 9 m in calm water.
  max_sideslip_deg: 8.0
  # Option: the reference heading carries the hull's steady-turn sideslip β (ψ_d = χ − β,
  # v_d = U sin β), smoothed over this time at the planned speed. Off: measured, the RDO-MPC
  # (tuned on v_d = 0 references) loses a calm 3 m/s mission with it (RMS 6.6 m vs 0.43 m over
  # the first 300 s; docs/guidance.md), so the reference vessel keeps v_d = 0 as in the paper.
  sideslip_feedforward: false
  sideslip_smoothing_s: 4.0

speed:
  min_speed_m_s: 0.5        # m/s; slowest planned cruise/turn speed (the hull steers poorly below)
  max_speed_m_s: 5.0        # m/s; the fastest the guidance plans (DO_CHANGE_SPEED is clipped here)
  # Share of the surge force left after the drag at the planned speed that the profile may use
  # to accelerate/decelerate (Table 2 ∩ thrusters; docs/guidance.md, "Speed profile").
  accel_force_fraction: 0.25
  decel_force_fraction: 0.25
  # Hard deceleration allowed when a stop is closer than the planned profile can manage.
  emergency_decel_m_s2: 0.6

path:
  grid_step_m: 0.25         # m; arc-length step of the sampled path
  max_lookahead_items: 30   # navigation items planned ahead (a DO_JUMP loop is unrolled this far)
  # The sequencer counts a waypoint reached within its acceptance radius, or (a plain waypoint
  # on a leg with a known start) once the boat crosses the line through it perpendicular to
  # the leg. That line is crossed by the fillet of a turn up to about 90° only at its end,
  # along the line for 90° itself: for turns sharper than passed_rule_max_turn_deg, and for
  # waypoints without the rule (the first leg when the mission starts without a position),
  # the fillet passes the waypoint within corner_acceptance_share × its acceptance radius
  # (the rest is left to the tracking error), at the speed that radius allows.
  corner_acceptance_share: 0.6
  passed_rule_max_turn_deg: 75.0
  # m, or null: no limit. The largest distance a corner's fillet may pass inside the legs,
  # R (1 - cos(turn/2)) for a fillet of radius R (ArduPilot Rover's old WP_OVERSHOOT played this
  # part); a smaller radius and the slower corner speed it needs, or a stop where even the
  # smallest radius cuts more. For narrow waters: the planned path then stays within this of
  # the lines the operator drew (the boat's own tracking error comes on top). Off by default.
  # Measured on usv-demo's mission (60-degree corners, seeds 1-10, rdo-mpc, 3 m/s, distance
  # from the path, docs/guidance.md "Why 3 m/s in the sea is hard"): with 3 m, calm water
  # 1.22 / 3.48 m median RMS / max (the issue's 3 m/s target met on 7 of 10 seeds, against
  # 1.69 / 6.08 m and 1 of 10 without), the mission 313 s against 206 s; in the default sea
  # 4.01 / 12.1 against 5.23 / 15.1 m, but seed 1 lost its heading (max 75 m), so not the
  # default.
  max_corner_offset_m: null

reference:
  window_s: 8.0             # s; how far ahead each reference window reaches (MPC horizon ≤ 6 s)
  step_s: 0.1               # s; grid of the window
  # The reference vessel waits for a boat that lags behind: full speed while the along-track lag
  # is below wait_start_m, stopped at wait_start_m + wait_span_m (continuous in between).
  wait_start_m: 3.0
  wait_span_m: 12.0

rejoin:
  # A boat further than this from the reference (position) or heading off by more than the
  # angle starts a new plan from its own pose instead of from the reference's (start, after RTL
  # or a failsafe): the reference never jumps, it rejoins the path with a Dubins curve.
  replan_distance_m: 10.0
  replan_heading_deg: 45.0
  # A boat further than this from the reference while following a plan (pushed off, or a
  # controller that lost it) gets a new plan from its own pose (at most every 5 s).
  far_distance_m: 25.0
  min_join_distance_m: 5.0  # m; the join point is at least this far along the path
  along_track_weight: 0.6   # cost of a join: Dubins length − this × path length it skips
  # A plan from the boat (a mission start, a mode change) that finds it this close to the path
  # and its course this close to the path's starts *on* the path, at the boat's projection, and
  # leaves the offset to the tracking controller (the paper's tests start 2 m off). Within the
  # receiver's own uncertainty (eph 1.8 m: 95 % of fixes within ≈ 3.7 m) an offset is not one to
  # steer round: the Dubins S-curve at R_min(min speed) = 10 m it got before slowed the start
  # to 0.5 m/s on two 5° arcs (measured: demo mission at 3 m/s, 0.4 m off at AUTO).
  direct_join_distance_m: 3.0
  direct_join_heading_deg: 20.0

station_keeping:
  # How the hold heading is found (docs/guidance.md, "Station keeping"):
  #   pendulum: the boat's own offset from the hold axis turns the hold heading, so the bow
  #     swings into whatever pushes it, like a pendulum hanging in the disturbance (Fossen and
  #     Strand's weather-optimal positioning: a hull that cannot push sideways is at rest only
  #     bow-on to the resultant force, and needs no estimate of that force). Measured in the
  #     default sea, LOITER 300 s (usv-demo --inprocess --loiter-s 300): p95 2.1–5.5 m, median
  #     2.85 m, seeds 1–10 (2.9–5.1 m with the earlier turn rate 0.15 rad/s).
  #   force: turn towards the direction of an estimated force (the caller's, or the current
  #     the integral estimate below learns) with the gains below; the earlier law, kept as an
  #     option (p95 13–19 m on seeds 1–5: its current estimate overshoots to 1.3 m/s).
  heading_law: pendulum
  # LOITER entered at or below this ground speed within 2 m of its point (as "LOITER where the
  # boat is" always is) holds the point at once: the station keeper brakes the drift. Faster,
  # guidance first plans to the point. It was 0.3 m/s: a boat drifting in the default current
  # (0.4–0.5 m/s) got a plan from its pose back to the point it was on, went round a Dubins
  # loop and kept circling about 20 m off (usv-demo --inprocess --loiter-s 300
  # --loiter-after-s 10, seeds 1–5: p95 19.6–22.5 m on four, 2.8 m on the one slower than
  # 0.3 m/s; with 1.0: 2.8–4.0 m). The station keeper brakes 1 m/s within about a metre.
  direct_entry_speed_m_s: 1.0
  # Faster than that, with the point ahead (the vehicle's stopping point: LOITER/GUIDED entered
  # by a mode change, |V|²/(2 × ATC_DECEL_MAX) along the course over ground), the reference
  # brakes straight along its course to abeam of the point, and station keeping takes the
  # rest: the point may lie up to this share of its distance along the course off it (at
  # least 2 m; 0.3 ≈ 17°, the reference's course and the boat's differ by the sideslip in a
  # turn). Further off (a LOITER item's location, a GUIDED target) guidance plans to the point.
  # docs/guidance.md, "LOITER entered under way".
  brake_lateral_share: 0.3
  pendulum:
    # ψ̇_h = sat(k · c, ±r_max), c = −atan((e + T_e ė) / lookahead_m) clipped to
    # ±max_correction_deg, e the offset from the axis through P along ψ_h (starboard +), ė its
    # rate over ground; the rate ψ̇_h reaches a new value within rate_slew_time_s.
    # Linearised about the rest point (a bow δ off the force drifts the boat at ė ≈ a δ, a ≈
    # 0.3 m/s per rad in the default sea) with the reference heading ψ_h + c followed:
    # s² + (a/L)(1 + k T_e) s + k a/L = 0, ω = √(k a/L) ≈ 0.12 rad/s (a ≈ 60 s period, the
    # limit cycle measured with T_e = 0) and ζ = (a/L)(1 + k T_e)/(2ω) ≈ 0.7 at T_e = 10 s.
    heading_gain_per_s: 0.5
    # rad/s; a turn on the spot that differential thrust alone sustains: N_r r + N_|r|r r²
    # = 5.9 kN·m at 0.35 rad/s, against (6500 + 5000) N × 0.85 m = 9.8 kN·m at rest (Table 1,
    # config/explorer.yaml). It was 0.15 (150° in ≈ 20 s, the boat drifting meanwhile). Chosen
    # among 0.15 / 0.2 / 0.25 / 0.35 / 0.5 on seeds 1–5 (LOITER 300 s from rest and after 10 s
    # adrift), checked on seeds 6–10 and after 60 s adrift: docs/guidance.md, "LOITER".
    max_turn_rate_rad_s: 0.35
    rate_slew_time_s: 1.0      # s; 10 s (the force law's) put a lag in the loop: 5–6.5 m p95
    lateral_rate_time_s: 10.0  # s; T_e above (0: a lightly damped loop, ζ ≈ 0.12)
    # Integral action along the hold axis: the reference point moves ahead of P by I,
    # İ = −k_a · (the boat's offset ahead of P along ψ_h), |I| ≤ max_along_shift_m, I = 0 at
    # every new hold. On the navigation filter's estimate the MPC settled 2.1–2.6 m behind its
    # point in current and wind (on the true state 0.1 m; the filter's velocity error moves the
    # MPC's along-axis balance, the more the heavier its surge-error weight: 1.35 m with
    # q_u_error 1e4). Measured (docs/guidance.md, "LOITER: integral action along the hold
    # axis"), usv-demo --inprocess --loiter-s 300, seeds 1–10, true p95: without waves median
    # 3.39 → 2.75 m (≤ 3 m on 4 → 7 of 10; the estimate held within 0.75–2.0 m after the first
    # minute instead of 2.8–3.2 m); in the default sea 2.85 → 2.92 m (7 → 6), the receiver's
    # drift deciding which seeds gain. 0 turns it off.
    along_integral_gain_per_s: 0.03   # s⁻¹
    max_along_shift_m: 5.0            # m
    # rad/s; the integral is frozen while the hold heading turns faster (the first swing into
    # the current at up to max_turn_rate_rad_s, a wind shift): "along" turns with the axis, and
    # without the freeze the shifted point circling P drove the kinematic hull of
    # tests/test_guidance.py round and round. 0.02 (below the heading's noise) froze it half the
    # time: the estimate stayed 0.3–0.6 m behind.
    along_integral_max_turn_rate_rad_s: 0.1
    # m; the integral runs only while the boat is within this distance of P along the axis
    # (conditional integration, the anti-windup): beyond it the offset is a transient (a push,
    # an overrun while braking) the MPC closes, not the steady 2–3 m the integral is for.
    # Without the band, the MPC on the truth in calm water, 15 m behind its point, wound the
    # shift up to 5 m on the way in and ran 3.1 m past P, back within 1 m only after 50 s.
    along_integral_band_m: 4.0
  # Return to the point (pendulum law): a boat more than start_distance_m behind its point
  # along the hold axis (pushed off, or overrun while braking into LOITER) gets a reference
  # that sails up the axis to the point at most speed_m_s, within the planned acceleration and
  # deceleration, instead of a still point that far off: the MPC, whose surge-error weight
  # (mission_mpc.q_u_error) holds it back from a reference at rest, closes a large offset
  # slowly (on the truth in calm water, 15 m at about d / 16 s;
  # in the default sea, seed 7 entered from AUTO at 2 m/s sat 8–20 m off for two minutes).
  # docs/guidance.md, "LOITER: the return to the point". speed_m_s stays below the mission
  # MPC's tracking_options_min_speed_m_s, so the station keeper's MPC is the same.
  # start_distance_m may not exceed pendulum.along_integral_band_m: between the two neither
  # the integral nor the return would act (6 m left seed 7 sitting 5 m off for 30 s).
  return_to_point:
    enabled: true
    start_distance_m: 4.0
    speed_m_s: 0.8
  # The force law's gains (heading_law: force):
  # Weathervane: the hold heading turns towards the direction the resultant disturbance comes
  # from at rate gain × error, at most max_turn_rate (rad/s), with a slow filter on the force.
  heading_gain_per_s: 0.05
  max_turn_rate_rad_s: 0.05
  force_filter_time_s: 20.0
  min_force_N: 50.0         # N; below this the heading is kept (no disturbance to face)
  # Lateral loop of the underactuated hull (autopilot/guidance/guidance.py, station_reference):
  # ferry gliding, heading correction −atan((e + k_i ∫e dt)/Δ) towards the hold axis, at most
  # max_correction_deg; the integral takes the steady side force of the wind.
  lookahead_m: 10.0
  max_correction_deg: 30.0
  integral_gain_per_s: 0.02
  # Current estimate from holding: the boat's offset from the hold point across its heading
  # (m) feeds the equivalent-current estimate (m/s per m per s) the weathervane turns into.
  current_gain_per_s2: 0.002

crab:
  # Crab into the current (issue 13): the reference heading on a path is ψ_d = χ − asin(c⊥/U),
  # c⊥ the estimated current across the path (the navigation state's current estimate plus an
  # integral of the cross-track error, a current that explains the persistent deviation: ĉ +=
  # gain · e · n̂ · dt, n̂ the path's starboard normal), U the reference speed (at least
  # min_speed_m_s). Without it the hull must slide sideways through the water to hold the line,
  # which it cannot do (τ_v = 0). v_d stays 0: the incremental MPC absorbs the constant sway.
  enabled: true
  integral_gain_per_s2: 0.002   # (m/s) per m of cross-track per s
  max_current_m_s: 1.5          # m/s; bound of the integral estimate
  max_angle_deg: 30.0           # deg; largest crab angle
  min_speed_m_s: 1.0            # m/s; below it the crab is computed at this speed
  max_cross_track_m: 15.0       # m; the integral pauses beyond (a rejoin, not a current)

pivot:
  # A plan that starts at rest (after a stop at a sharp corner, a hold, or the start) with the
  # next leg more than min_turn_deg off the heading first turns the reference on the spot
  # (twin thrusters turn the hull in place): a plan from rest would otherwise start with a
  # Dubins loop of R_min at the slowest speed (≈ 10 m) around the stop — an overshoot of the
  # corner by about that much (measured ≈ 9 m at the 90° corners of the demo mission).
  enabled: true
  max_speed_m_s: 0.3        # m/s; "at rest" for this rule
  min_turn_deg: 20.0
  rate_rad_s: 0.1           # rad/s; yaw rate of the turn on the spot (trapezoid)
  accel_rad_s2: 0.02        # rad/s²
  on_origin_m: 3.0          # m; a start this close to the leg origin turns onto the leg's course

mission_mpc:
  # The mission controller (autopilot/mission_mpc.py) runs config/controller.yaml's "ours" set
  # with this weight on the surge-speed error u − u_d ((m/s)⁻²; "ours" has 0). Measured
  # (docs/guidance.md, "Station keeping"): holding a point at u_d = 0 in the default sea, the
  # MPC without it chases the waves until it sprints off (1.6 m/s, heading lost after ~140 s);
  # with 1e5 it holds heading and position along its axis.
  q_u_error: 100000.0
  # s; low-pass on the MPC's model residual (the composite option of "ours", 0 there): 0 = off.
  residual_filter_time_constant_s: 0.0
  # s; the notch wave filter on the fed-back (ψ_e, u, v, r) ("ours": 0 = off).
  wave_notch_period_s: 0.0
  # The drives' first-order lag (thrusters.time_constant_s, 0.3 s) inside the MPC's prediction
  # (ours; the paper's model has the input act at once). The MPC then knows that a yaw moment
  # it asks for arrives over the next 0.3 s. Measured (docs/guidance.md, "The calm-water swing"):
  # on the true state at 3 m/s in calm water the loop held the plan with 0.1 s of delay in the
  # fed-back state and fell into a heading swing with 0.2 s; with a drive lag of 0.03 s it held
  # with 0.2 s — the unmodelled lag took the loop's delay margin.
  model_actuator_lag: true
  # ΔX_k as the model's own step from this sample plus the low-passed residual of the measured
  # increments (ours; the paper's Eq. 28 differences two samples). The difference of two noisy
  # estimates is one period's noise, which the incremental model carries on as a trend over the
  # horizon: 0.037 m/s of white noise on v then turned a 0.5 m plan RMS into 3.7 m.
  model_increments: true
  # s; the residual's low-pass: the noise it lets through against how fast a disturbance
  # comes in. Measured at 3 m/s in the default sea (seeds 1–10): 2 s slowed the answer to the
  # waves (median RMS 9.91 m, 3 lost), 0.5 s did not (6.70 m, none lost); calm water holds the
  # plan with either (docs/guidance.md, "The calm-water swing").
  increment_residual_time_constant_s: 0.5
  # m/s; both options only while the reference moves at least this fast (above the hull's
  # neutral speed, 0.91 m/s, where the sway–yaw mode is unstable and the loop marginal).
  # Station keeping (u_d = 0) keeps the paper's increments and the instant-input prediction:
  # LOITER in the default sea needs the waves' increments at once (seeds 1–10 from rest, with
  # both options at every speed: median p95 6.76 m, against 2.92 m without them).
  tracking_options_min_speed_m_s: 1.0
  # The MPC's rate limits while tracking (u_d ≥ tracking_options_min_speed_m_s; holding a
  # point, and with null here, Table 2's, config/explorer.yaml limits, which the lockstep
  # scenarios keep). τ_r: what the drives deliver, not Table 2's 5 kN·m/s. The allocation
  # makes yaw moment by differential thrust first (rudders only beyond it), so τ_r can change
  # at 2 drives × thrusters.thrust_rate_limit_N_s (4000 N/s) × B_d / 2 (0.85 m) = 6.8 kN·m/s
  # (less, 4–6 kN·m/s, where the rudders take over above ≈ 9 kN·m). Measured at 3 m/s in the
  # default sea (scripts/tracking_study.py --controllers rdo-mpc --cruise 3 --seeds 1-30,
  # docs/guidance.md, "The yaw moment's rate"): median RMS 7.87 m with 9 of 30 lost at
  # 5 kN·m/s, 6.10 m with 2 lost at 6.8, 4.81 m with none lost at 10 (beyond the drives).
  # In station keeping too it was slightly worse (LOITER from rest in the default sea, seeds
  # 1–10: median p95 3.04 m, 4 within 3 m, against 2.92 m, 6), so there it keeps Table 2's.
  # τ_u: Table 2's 3 kN/s (the drives would give 8 kN/s; not measured).
  tau_u_rate_N_s: null
  tau_r_rate_Nm_s: 6800.0
  # The MPC's moves share the drives' thrust rate (ours, an option; the paper's rate limits
  # are a box): |Δτ_u|/2 + |Δτ_r|/B_d ≤ thrust_rate_limit_N_s × T_s on every move
  # (autopilot/mission_mpc.py thrust_rate_coupling). The box lets the MPC plan the full yaw
  # rate above, which takes both thrusters' whole rate, and a surge change at once; the
  # yaw-first allocation then leaves the surge where it was (docs/guidance.md, "The brake
  # starved by the yaw ramps"). Measured (seeds 1–10, default sea, path RMS / max medians):
  # on, the 3 m/s mission loses no heading (worst max 19.3 m against 42.6) and GUIDED holds
  # better (p95 after the first minute 2.45 m against 3.30), but the missions' medians are
  # worse at every speed (2.90 / 8.67, 5.84 / 17.0, 8.46 / 21.3 m at 2 / 3 / 4 m/s against
  # 2.38 / 6.60, 5.23 / 15.1, 7.01 / 19.6 m), and LOITER entered from AUTO holds a little
  # worse (after the first minute 2.88 / 2.66 m at 2 / 3 m/s against 2.45 / 2.60). So off.
  coupled_thrust_rates: false
  # The MPC's prediction (ours, an option): "incremental" is the paper's (Section 3.1, Eq. 27:
  # the model linearised once per step, about the reference, and that one (A, B) used over the
  # whole horizon); "rti" re-linearises it period by period along the shifted last plan, run
  # through the nonlinear model from the present state (a real-time iteration: still one QP per
  # step, the same QP; autopilot/control/rti_mpc.py). Measured at 3 m/s in the default sea,
  # seeds 1-10 (docs/guidance.md, "The prediction re-linearised along the plan"): told the true
  # state, the true current (ours.composite.current_aware) and the waves over its horizon, "rti"
  # tracks guidance's plan at 1.51 m median RMS against 3.51 m for "incremental"; told none of
  # them, as Explorer's autopilot is (no current log, no wave predictor), it is worse: 6.14
  # against the incremental's 4.83 m from the path (median RMS). It also holds LOITER worse
  # (from rest in the default sea, median p95 3.60 against 2.92 m), though it brings GUIDED's
  # approach closer (max over the first 40 s 5.86 against 7.55 m). So incremental.
  prediction: incremental

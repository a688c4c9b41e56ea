# Controller parameter sets for the MPC family (autopilot/control/params.py).
#
# as_printed: the paper's values (Table 3, Section 3.2), with only the interpretation choices the
#   text forces. ours: the product's RDO-MPC; each change from as_printed says why and is measured
#   in docs/controller.md (ablation). Every key is required; unknown keys are errors.

as_printed:
  mpc:
    period_s: 0.1          # Table 3, T_s
    horizon_np: 30         # Table 3
    move_blocks: [1, 1, 1, 1, 1]   # Table 3, N_c = 5 single moves, then the input is held
    q_x_e: 1000.0          # Table 3, Q = diag(1e3, 1e3, 5e3)
    q_y_e: 1000.0
    q_psi_e: 5000.0
    q_r_error: 0.0         # outputs are [x_e, y_e, ψ_e] only (Eq. 30)
    q_u_error: 0.0
    r_tau_u: 0.1           # Table 3, R = diag(0.1, 0.1) on ΔU in N and N·m
    r_tau_r: 0.1
    r_tau_r_catch_up: null # the paper has no catch-up (its governor is off)
    # ρ_ζ is not given in Table 3; Section 4.3 sweeps {0, 1, 10, 100} and calls the weight
    # "large". We take the largest swept value.
    rho_zeta: 100.0
    scale_variables: false          # the paper's QP is in newtons
    linearize_about: reference      # Section 2.4: linearised about the reference trajectory
    riccati_iterations: 0           # no terminal cost in Eq. 33
    prestabilise: false             # open-loop prediction Y = Ψξ + ΘΔU (Eq. 32)
    prestabiliser_r_factor: 1.0     # (unused without prestabilise)
    constrained_steps: 5            # (unused without prestabilise: all N_c moves constrained)
    osqp_eps_abs: 1.0e-3            # OSQP defaults: the paper names no solver settings
    osqp_eps_rel: 1.0e-3
    osqp_max_iter: 4000
    osqp_polishing: false
    active_set_refinement: false    # the paper: OSQP's answer as it comes
    osqp_retry_eps: 1.0e-6          # (unused without active_set_refinement)
    qp_solver: osqp                 # the paper's set keeps OSQP (ours: daqp)
  observer:
    enabled: true
    substeps: 1            # explicit Euler at T_s (the paper gives the continuous law only)
    # 9 hidden nodes; centres printed as "[-5, 5] x [-5, 5]" for a 3-D input (u, v, r): we put
    # node j at (c_j, c_j, c_j) with c_j evenly spaced over [-5, 5] (Notes, observer).
    centres: [-5.0, -3.75, -2.5, -1.25, 0.0, 1.25, 2.5, 3.75, 5.0]
    width_u: 1.5           # "widths 1.5 and 1": 1.5 for the surge network, 1 for yaw
    width_r: 1.0
    input_scale_u_m_s: 1.0 # raw inputs, as printed
    input_scale_v_m_s: 1.0
    input_scale_r_rad_s: 1.0
    k_u: 5.0               # Section 4 (4 in Test 3, set by the scenario)
    k_r: 5.0
    k_s1: 0.01
    k_s2: 0.01
    beta1: 0.1
    beta2: 0.1
    gamma_u: 0.5           # Γ_u printed as diag(0.5, …) (3×3 for 9 nodes): 0.5 on all 9
    gamma_r: 0.2
    sigma_u: 1.0e-4
    sigma_r: 2.5e-5
    lowpass_time_constant_s: 0.0   # no filter in the paper
    estimate: rbf                  # d̂ = Ŵᵀh (Eq. 48)
  composite:
    compensation: true
    reconstruction: symmetric      # Eq. 54: τ_lim − |τ_comp| − U_safe
    # U_safe is not given ("a safety threshold to prevent numerical errors"): 1 % of the limit.
    u_safe_N: 100.0
    u_safe_Nm: 466.0
    comp_rate_fraction: 0.0        # the paper does not rate-limit the compensation
    comp_max_fraction: 0.0
    rate_aware: false              # Section 3.3 reconstructs magnitude bounds only
    project_total: false           # U_total = U_mpc + U_comp is applied as is (Eq. 58)
    # Wave filter on the model residual (the part of ΔX_k the model does not explain enters the
    # prediction through a first-order low-pass). Measured: a 1–5 s filter raises Test 1's cost
    # 30× under the default sea (its lag costs more than the wave motion), so it is off; the
    # observer's own low-pass (above) does the wave filtering for the compensation.
    residual_filter_time_constant_s: 0.0
    wave_notch_period_s: 0.0       # no wave filter on the feedback in the paper
    wave_notch_quality: 1.0        # (unused when the period is 0)
    current_aware: false           # the paper's model has no current
  # The paper's tests start the boat at rest beside a reference already at u_d; the paper gives
  # the controller that reference as it stands (Section 4). No governor.
  governor:
    enabled: false
    applies_to: []
    min_speed_deficit_m_s: 2.0
    natural_frequency_rad_s: 0.4   # (unused when disabled)
    accel_max_m_s2: 0.8
    decel_max_m_s2: 0.6
    speed_max_m_s: 6.0
    jerk_max_m_s3: 0.29

ours:
  mpc:
    period_s: 0.1
    # Longer horizon: the sway–yaw mode is open-loop unstable (+1.45 s^-1 at 5 m/s); a 3 s
    # horizon with Q/R as printed drifts (Notes, probe). 6 s sees the turn through.
    horizon_np: 60
    # N_c = 7 ramp blocks covering the horizon: the paper's N_c = 5 single moves change the
    # input by at most 5 × 300 N within the plan and hold it for the remaining 5.5 s, so the
    # plan cannot "accelerate, then ease off", and catching up at 5 m/s overshoots to 10 m/s.
    move_blocks: [1, 1, 1, 2, 4, 8, 13, 30]
    q_x_e: 1000.0
    q_y_e: 1000.0
    q_psi_e: 5000.0
    # Weight on the yaw-rate error r − r_d (rad/s), a fourth predicted output: damps the
    # open-loop-unstable sway–yaw mode before it needs more moment than the rate limit gives.
    q_r_error: 100000.0
    q_u_error: 0.0
    r_tau_u: 0.1           # Table 3 (a lighter R, 1e-2 or 1e-3, chatters at the rate limit)
    r_tau_r: 0.1
    # R on Δτ_r while the reference is the governor's catch-up (the first ≈ 60 s of Tests 2/3
    # from the paper's X(0); never in Test 1 or a mission). Accelerating from rest to 5–6 m/s
    # across a 0.5 m/s current, the boat meets a current yaw moment that rises by ≈ 3.5 kN·m/s
    # (7 → 28 kN·m in 6 s, Test 3 seed 1), 70 % of the 5 kN·m/s rate limit, while its sway–yaw
    # mode turns unstable; with R = 0.1 the MPC unwinds τ_r too slowly and the heading departs
    # at the end of the acceleration (t ≈ 10 s). Chosen from {0.03, 0.04, 0.05, 0.07} on seeds
    # 1–30 (0.03 and 0.04 held Tests 2 and 3 on 30/30, 0.05 and 0.07 lost Test 3 seed 19) as
    # the lightest change that held all; on seeds 31–60, not used to choose, Test 3 is held on
    # 30/30 (25/30 without). docs/controller.md, "The catch-up's weight on Δτ_r".
    r_tau_r_catch_up: 0.04
    rho_zeta: 100.0
    scale_variables: true           # ΔU in units of the per-step rate limit: O(1) variables
    # About the reference, as Section 2.4 prints. Measured (5 seeds, docs/controller.md):
    # linearising about the measured state instead costs 21–24 % more in Test 1 / 1-perturbed
    # without waves and 47–113 % more with waves, and it loses calm-water Test 2 (when the boat
    # accelerates to catch up, a model frozen at its present low speed does not see the sway–yaw
    # instability it is running into).
    linearize_about: reference
    # LQR terminal cost on ξ_N (Eq. 29 model, Q on Y, R on ΔU): the infinite-horizon tail an
    # open-loop-unstable plant needs; 3 Riccati steps per solve track the slowly varying P.
    riccati_iterations: 3
    # Pre-stabilised prediction ΔU = −Kξ + c (autopilot/control/mpc_closed_loop.py): the
    # open-loop prediction of the unstable sway–yaw mode over 6 s grows e^(1.45·6) ≈ 6000× at
    # 5 m/s. Its terminal LQR took scipy's non-stabilising DARE solutions until 2026-12-15; with
    # the stabilising check (seeds 1–5, Test 1): median J 7.5e7 with waves (off: 4.3e7) and
    # 1.91e6 without (off: 2.01e6); Test 2 with current + wind and the catch-up 2 of 3 seeds
    # (off: 3 of 3). Worse with waves, so it stays off.
    prestabilise: false
    prestabiliser_r_factor: 10000.0 # K from an LQR with R × 1e4: gentle enough for the rate limits
    constrained_steps: 3            # rate (hard) and magnitude (soft) limits on 3 moves
    # Measured on the 600 QPs of a recorded Test 1 run against a polished 1e-9 solve
    # (tests/test_mpc.py): eps 1e-5 → first move off by up to 8.7 N; eps 1e-6 with 1000
    # iterations → 133 N·m when the cap cuts a solve short; eps 1e-6 with 4000 → ≤ 0.9 N.
    # OSQP only has to find the active set: the move itself comes from the exact KKT solve
    # (active_set_refinement below). Measured on 600 recorded Test 1 QPs against a 1e-9 solve
    # (tests/test_mpc.py): without refinement, eps 1e-5 → first move off by up to 8.7 N and
    # eps 1e-6 → up to 27 N·m, with iteration spikes to ~1900; with it, eps 1e-4 → ≤ 3e-4 N
    # on all 600 (none retried), median 50 iterations.
    osqp_eps_abs: 1.0e-4
    osqp_eps_rel: 1.0e-4
    osqp_max_iter: 4000
    osqp_polishing: false           # OSQP's polish prints to stdout from C on every no-active-set solve
    # ...so the polish is done in numpy (autopilot/control/mpc.py, refine_active_set): OSQP at
    # a loose eps gives the active set, one exact KKT solve gives the move, and the point is kept
    # only if it passes the KKT check; otherwise OSQP finishes the solve at osqp_retry_eps.
    active_set_refinement: true
    osqp_retry_eps: 1.0e-6
    # QP solver: daqp (a dual active-set solver for small dense QPs: exact, so the osqp_* and
    # refinement keys above are unused) or osqp (with the refinement). Measured on Test 1
    # (docs/controller.md, Speed): the same closed loop within 1e-8 N / N·m over 200 s, the
    # QP 15× faster (median 4 µs against 55 µs for OSQP + refinement, p99 14 against 220 µs).
    qp_solver: daqp
  observer:
    enabled: true
    substeps: 5
    centres: [-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0]
    width_u: 0.5
    width_r: 0.5
    # Normalised inputs: the operating range maps onto the centres (Notes: raw inputs leave
    # h ≈ 0.02 and the network never adapts).
    input_scale_u_m_s: 8.0
    input_scale_v_m_s: 2.0
    input_scale_r_rad_s: 0.5
    k_u: 5.0
    k_r: 5.0
    k_s1: 0.01
    k_s2: 0.01
    beta1: 0.1
    beta2: 0.1
    gamma_u: 2.0
    gamma_r: 0.5
    sigma_u: 1.0e-4
    sigma_r: 2.5e-5
    # The observer cannot and should not chase first-order wave forces (Notes): compensate only
    # the slowly varying part. 5 s is well below the ~0.4–6 rad/s wave band's periods' inverse.
    lowpass_time_constant_s: 5.0
    # d̂ = Ŵᵀh as printed. "total" (Ŵᵀh + k_s tanh(βx̃) + k x̃, the whole correction) tracks the
    # true slow yaw disturbance far better in calm-sea runs (rel. RMS 0.05–0.11 with a 2 s
    # low-pass, against 0.24–0.35) but passes wave-frequency content to the compensation: Test 1
    # with waves, 4 seeds, median J 1.4–1.5e8 against 8.0e7 (docs/controller.md). Not used.
    estimate: rbf
  composite:
    compensation: true
    reconstruction: shifted         # exact bounds U_min − U_comp ≤ U_mpc ≤ U_max − U_comp
    u_safe_N: 100.0
    u_safe_Nm: 466.0
    comp_rate_fraction: 0.25        # compensation may use a quarter of the rate budget
    comp_max_fraction: 0.5          # and at most half of the magnitude range
    rate_aware: true                # MPC rate bounds shrink by the compensation's step
    project_total: true             # the thrusters never see an infeasible total
    # Wave filter on the model residual (the part of ΔX_k the model does not explain enters the
    # prediction through a first-order low-pass). Measured: a 1–5 s filter raises Test 1's cost
    # 30× under the default sea (its lag costs more than the wave motion), so it is off; the
    # observer's own low-pass (above) does the wave filtering for the compensation.
    residual_filter_time_constant_s: 0.0
    # Notch wave filter on the fed-back (ψ_e, u, v, r) at the peak wave period (Fossen §11.3).
    # Measured on Test 1, seeds 1–4, T_p = 3 s known (docs/controller.md): Q = 1 cuts the
    # median J with waves from 8.0e7 to 3.4e7 but raises it in calm seas from 1.9e6 to 2.2e7;
    # Q = 3 gives 4.8e7 / 2.3e6. The loop's bandwidth (open-loop-unstable yaw) overlaps the
    # wave band, so no setting helps in both; off.
    wave_notch_period_s: 0.0
    wave_notch_quality: 1.0
    current_aware: false
  # Feasible catch-up (ours; autopilot/guidance/catch_up.py, docs/controller.md "Why the earlier
  # design lost Tests 2 and 3"): the controller tracks a virtual vessel on the reference's path,
  # started at the boat (along the path, at its speed) and merging with the paper's reference
  # vessel within the hull's means; the scenarios still score the error against the paper's
  # reference (Eq. 33). Applied to every controller of a run (baselines too, so Table 4
  # compares controllers, not references); `usv-sim run --no-governor` switches it off.
  # Without it the RDO-MPC caught up at up to 8.3 m/s from rest and lost Test 2 on 3 of 5 seeds
  # with current and wind (waves off). The limits are the hull's:
  governor:
    enabled: true
    # Not asmc: its own Breivik–Fossen guidance is already a catch-up law (docs/baselines.md),
    # and given a reference that starts at rest its approach vector is ill-defined (calm Test 1,
    # 60 s: final error 66 m against 0.14 m; Test 1 waves off, seeds 1–3: J 4.9e6 against
    # 3.3e6). los-pid follows the path, not the clock: it gets the governed reference too, at no
    # change (J within 0.2 % on Test 1; Test 2 lost either way).
    applies_to: [rdo-mpc, mpc, mpc-wf, los-pid]
    # Engaged only when the reference starts at least this much faster than the boat: Tests 2
    # and 3 (5 m/s from rest) yes; Test 1 (1.28 m/s from rest: a transient the MPC's own 6 s
    # horizon absorbs) no. Engaged there too it changed little on the truth (median J +0.1 %,
    # seeds 1–5) but moved a marginal EKF run (seed 1, heading errors of 1.5 rad in the
    # default sea at 1 m/s even without it) from a cost ratio of 1.31 to 2.35.
    min_speed_deficit_m_s: 2.0
    # critically damped approach of the paper's vessel, time constant 1/ω = 2.5 s; 0.3 and 0.5
    # gave the same held counts on seeds 1–5 (docs/controller.md)
    natural_frequency_rad_s: 0.4
    # (12 kN − 3.4 kN drag at 5 m/s) / m11 10 290 kg = 0.84 m/s²: what the thrust sustains up to
    # the cruise speed. Measured: 0.3–0.5 hold every seed but lag far behind (J 7.6e7–4.5e8
    # against 2.7e7 on Test 2); 0.8 is the fastest that held Test 2 on seeds 1–10.
    accel_max_m_s2: 0.8
    # (2 kN reverse + 4.6 kN drag at 6 m/s) / m11 = 0.64 m/s² (never binds in Tests 1–3)
    decel_max_m_s2: 0.6
    # 20 % over the 5 m/s cruise: the sway–yaw mode grows faster with speed (+1.45 s⁻¹ at
    # 5 m/s); the offline bound itself reaches 7.6 m/s, the ungoverned RDO-MPC 8.3 m/s
    speed_max_m_s: 6.0
    # Table 2's τ_u rate 3000 N/s / m11: the thrust cannot ramp the acceleration faster
    jerk_max_m_s3: 0.29

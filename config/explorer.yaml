# Explorer USV — vessel, actuators, environment and simulation settings.
#
# Every key is required and every unknown key is an error (autopilot/config.py). Units are in the
# key names. "Paper" is ../shared/paper (J. Mar. Sci. Eng. 2026, 14(8), 757); "Notes" is
# ../shared/PAPER_NOTES.md. Where the paper is silent or inconsistent, the comment says what we
# chose and why; docs/vessel.md collects those choices.

vessel:
  mass_kg: 9800.0          # Table 1
  length_m: 9.65           # Table 1
  # Not in the paper. Section 2.1 says the thruster spacing is 45–60 % of the beam and picks
  # B_d = 1.7 m, so the beam is 1.7 / 0.53 ≈ 3.2 m.
  beam_m: 3.2
  draft_m: 0.64            # Table 1
  izz_kg_m2: 36574.0       # Table 1
  # Not given; Eq. 17 is written for x_g = 0 (origin of the body frame at the CG).
  x_g_m: 0.0
  added_mass:              # Table 1, magnitudes; M_A = diag(X_u̇, Y_v̇, N_ṙ), Y_ṙ = N_v̇ = 0 (not given)
    x_udot_kg: 490.0
    y_vdot_kg: 10972.0
    n_rdot_kg_m2: 7300.0
  linear_damping:          # Eq. 9, positive = dissipative
    x_u_kg_s: 200.0        # Table 1
    y_v_kg_s: 3500.0       # Table 1
    # Y_r and N_v are not given (Notes, "Vessel"). Passivity of D_L (the kinetic energy of the
    # unforced hull must never rise) bounds them: |Y_r + N_v| <= 2*sqrt(Y_v*N_r) = 7937.
    # Clarke et al. (1982) give a hydrodynamic N_v that opposes the Munk moment (m22-m11)uv; we
    # take the largest passive value of that sign, N_v = -7900, and Y_r = 0. With the paper's small
    # Y_v and N_r the sway–yaw mode remains open-loop unstable above ~1 m/s
    # (+0.04 s^-1 at 1 m/s, +1.45 s^-1 at 5 m/s; docs/vessel.md, `usv-sim modes`): the hull is
    # directionally unstable, as short, beamy hulls without a skeg are, and the controller must
    # stabilise it.
    y_r_kg_m_s: 0.0
    n_v_kg_m_s: -7900.0
    n_r_kg_m2_s: 4500.0    # Table 1
  quadratic_damping:       # Eq. 10 diagonal, Table 1; cross terms not given, taken as 0
    x_uu_kg_m: 95.0
    y_vv_kg_m: 3800.0
    n_rr_kg_m2: 35000.0

thrusters:
  spacing_m: 1.7           # B_d, Section 2.1 / Eq. 11
  # Longitudinal position of both thrusters (and their rudders) relative to the CG, negative aft.
  # Not in the paper; the printed Eq. 11 yaw row has no lever arm and cannot reach Table 2's
  # 46.6 kN·m (Notes, "Thrust allocation"). Thrusters sit at the transom, 0.4 m inside it:
  # x = -(9.65/2 - 0.4) = -4.4 m.
  x_position_m: -4.4
  # Per-thruster limits are not given. Table 2's τ_u range [-10 000, 13 000] N is the sum of two
  # thrusters, so each gives 6500 N forward and 5000 N reverse (reverse is weaker, as for any
  # fixed-pitch propeller).
  max_forward_thrust_N: 6500.0
  max_reverse_thrust_N: 5000.0
  # First-order lag of the delivered thrust (propeller spin-up), typical for 20–50 kW drives.
  time_constant_s: 0.3
  # Thrust slew of one drive; with two drives this allows twice Table 2's 3000 N/s in τ_u, so the
  # Table 2 rate limits bind, not the drives.
  thrust_rate_limit_N_s: 4000.0
  # Vector rudder: ±35° is the usual mechanical stop for rudders and jet nozzles; 20 °/s is
  # above the IMO minimum (2.3 °/s) and typical of small electro-hydraulic steering.
  rudder_max_angle_deg: 35.0
  rudder_max_rate_deg_s: 20.0

limits:                    # Table 2
  tau_u_min_N: -10000.0
  tau_u_max_N: 13000.0
  tau_r_max_Nm: 46600.0
  tau_u_rate_N_s: 3000.0
  tau_r_rate_Nm_s: 5000.0

environment:               # Eqs. 12–15; coefficients are ours (the paper gives none). docs/vessel.md
  water_density_kg_m3: 1025.0   # sea water
  air_density_kg_m3: 1.225      # ISA sea level
  gravity_m_s2: 9.81
  # The current acts through the hull's own hydrodynamics on the velocity relative to the water
  # (Fossen 2021, §10.3, irrotational current: autopilot/vessel.py, current_load), so a hull
  # drifting with the water feels nothing and a hull at rest in a beam current feels its own
  # sway damping (Y_v v_c + Y_|v|v |v_c| v_c = 2.7 kN at 0.5 m/s). Eq. 13's ½ρ C A |V_rc|²
  # patterns are not used: added to a hull whose damping acts on the ground velocity, they
  # charge a hull that moves with the water (docs/vessel.md, "Current"). (The paper prints ρ_a
  # in Eq. 13.)
  current:
    enabled: true
    speed_m_s: 0.5         # m/s; "constrained waters" (Notes, "Disturbances"), about 1 knot
    direction_deg: 45.0    # deg; direction the current flows towards, clockwise from north
    speed_variation_m_s: 0.05      # m/s; std of the slow Gauss–Markov speed drift (10 %)
    direction_variation_deg: 5.0   # deg; std of the slow direction drift (tidal veering)
    variation_time_constant_s: 300.0  # s; slow against any manoeuvre (quasi-constant, Sec. 2.1)
  # Eq. 14, same form on the relative wind (ρ_a); coefficients in Isherwood's (1972) range for a
  # small craft with a cabin. At 8 m/s on the beam: Y ≈ 0.5 kN; ahead: X ≈ 0.13 kN.
  wind:
    enabled: true
    mean_speed_m_s: 8.0    # m/s; "constrained waters" (Notes, "Disturbances"), Beaufort 4–5
    direction_deg: 120.0   # deg; direction the wind comes from, clockwise from north
    gust_std_m_s: 1.5      # m/s; std of seeded first-order Gauss–Markov gusts (turbulence ~19 %)
    gust_time_constant_s: 10.0  # s; gust correlation time
    coeff_x: 0.7           # -
    coeff_y: 0.9           # -
    coeff_n: 0.1           # -
    frontal_area_m2: 4.8   # m²; beam × 1.5 m freeboard + cabin
    lateral_area_m2: 14.5  # m²; length × 1.5 m
  # Eq. 15: JONSWAP spectrum; first-order forces from Froude–Krylov transfer functions of the
  # L × B × draft box, second-order drift by Newman's approximation (sitl/environment.py).
  waves:
    enabled: true
    significant_height_m: 0.5   # m; H_s, "constrained waters"
    peak_period_s: 3.0          # s; short fetch-limited sea (λ_p ≈ 14 m, steepness 1/28)
    gamma: 3.3                  # -; standard JONSWAP peak enhancement
    direction_deg: 150.0        # deg; direction the waves come from, clockwise from north
    n_components: 60            # -; one per frequency bin, frequency jittered inside its bin
    omega_min_rad_s: 0.8        # rad/s; band holds 98.8 % of H_s²/16 at T_p = 3 s
    omega_max_rad_s: 6.0        # rad/s
    # Scale on the box's Froude–Krylov force, per DOF = C_b (1 + A_ii/M_ii): the hull displaces
    # C_b = ∇/(L B T) = 9.56/(9.65·3.2·0.64) = 0.48 of the box, and diffraction adds the added
    # mass to the displaced mass in the long-wave limit (G. I. Taylor): surge (1 + 490/9800),
    # sway (1 + 10972/9800), yaw (1 + 7300/36574). Resulting RMS at H_s 0.5 m: docs/vessel.md.
    first_order_scale_x: 0.51
    first_order_scale_y: 1.03
    first_order_scale_n: 0.58
    # Drift coefficient D per DOF, N/m² (N·m/m² for yaw) of wave amplitude squared; mean drift
    # = D H_s²/8. Beam seas: ½ρ g L R² with reflection R² ≈ 0.09 (λ ≈ 4.4 B, kd ≈ 0.3: most of the
    # wave passes under the hull) → 4400; head seas: ½ρ g B R² with R² ≈ 0.05 (fine bow) → 800;
    # yaw: the beam-sea drift with a 0.1 L lever → 4200.
    mean_drift_coeff_x_N_m2: 800.0
    mean_drift_coeff_y_N_m2: 4400.0
    mean_drift_coeff_n_Nm_m2: 4200.0

simulation:
  integration_step_s: 0.01     # RK4 step of the plant, independent of the controller period
  seed: 1
  # Relative change of the plant's hydrodynamic parameters against the nominal model
  # (Test 1 of Section 4 uses 10 %). 0 = nominal. Sign pattern: sitl/plant.py.
  parameter_perturbation: 0.0

vehicle:                   # MAVLink vehicle (autopilot/vehicle_config.py, docs/mavlink.md)
  system_id: 1             # MAVLink system id; 1 is what every ground station expects by default
  component_id: 1          # MAV_COMP_ID_AUTOPILOT1
  mission_capacity: 700    # items (home excluded); ArduPilot Rover's 724 on a 4 kB FRAM, rounded
  home:                    # default home = origin of the local NED frame until DO_SET_HOME
    latitude_deg: 31.2000  # deg; Taihu Lake, China: open fresh water, "constrained waters"
    longitude_deg: 120.2000  # deg
    altitude_m: 3.0        # m AMSL, the lake's surface
  navigation:
    # Mission controller: "rdo-mpc" = guidance (config/guidance.yaml) + the RDO-MPC ("ours" in
    # config/controller.yaml), autopilot/mission_mpc.py; "los-pid" = the LOS guidance + speed/
    # heading PID below (autopilot/waypoint_nav.py), the simple fallback. usv-autopilot
    # --controller overrides it. Default rdo-mpc (issue 10: the RDO-MPC sails the uploaded
    # mission, the LOS + PID the selectable fallback). Measured on the navigation filter's
    # estimate in the default sea (the 6-waypoint demo, seeds 1-10, scripts/tracking_study.py and
    # loiter_study.py, docs/guidance.md "The default mission controller"): at this file's
    # 2 m/s cruise median RMS / max distance from the path 2.38 / 6.60 m against the LOS + PID's
    # 4.07 / 9.31 (RMS smaller on 9 of 10 seeds); at 4 m/s 7.01 / 19.6 against 9.37 / 26.6 m;
    # at 3 m/s level (5.23 / 15.1 against 5.47 / 15.2 m) with a worse worst seed (42.6 against
    # 16.2 m: one turn lost in following waves); LOITER median p95 2.75-2.92 m against the LOS +
    # PID's hysteresis loiter at 13-14 m. Until 2026-12-16 the default was los-pid, by the rule "the
    # RDO-MPC must beat it at every speed"; the 3 m/s tie kept the product's own speed and its
    # station keeping on the weaker controller, so the rule now weighs the default cruise and
    # station keeping. Cruising at 3 m/s in a following sea, los-pid has the smaller worst case.
    controller: rdo-mpc
    # m/s; the hull is directionally unstable and the growth rate rises with speed
    # (docs/vessel.md): at 3 m/s in calm water the PID below settles into a heading limit cycle
    # (swings of 60-130° on a 200 m square, seed 1); at 2 m/s it holds a 200 m leg within
    # 3.4-4.2 m (mean 1.0-1.2 m) in the default sea (docs/mavlink.md,
    # scripts/bench_waypoint_nav.py; measured at commit 3904527).
    cruise_speed_m_s: 2.0
    max_speed_m_s: 6.0     # m/s; upper bound DO_CHANGE_SPEED may set (Fn ≈ 0.62)
    acceptance_radius_m: 5.0   # m; about half a hull length, used when an item gives 0
    loiter_radius_m: 10.0  # m; LOITER/HOLD-at-point: drive back once drifted this far
    los_lookahead_m: 25.0  # m; ≈ 2.5 L, Fossen's advice for LOS on a directionally unstable hull
    # Integral LOS gain κ (dimensionless): integrates the cross-track error so current and
    # wind do not leave a steady offset; 0 = plain LOS.
    los_integral_gain: 1.0
    # Speed loop: τ_u = drag feed-forward + kp·e_u + ki·∫e_u. kp = m11/τ with τ ≈ 5 s:
    # 10 290 kg / 5 s ≈ 2000 N·s/m. ki small, it only removes the current/wind bias.
    speed_kp_N_s_m: 2000.0     # N per m/s
    speed_ki_N_m: 100.0        # N per m (of integrated speed error)
    # Heading loop on m33 = 43 874 kg·m²: ωn ≈ 0.58 rad/s → kp = m33 ωn² ≈ 15 000; kd = 60 000
    # (ζ ≈ 1.3, overdamped) because the rate feedback is what stabilises the open-loop unstable
    # sway–yaw mode. Chosen from a sweep on a 200 m square (kp 1000–20 000, kd 8000–80 000).
    heading_kp_Nm_rad: 15000.0     # N·m per rad
    heading_kd_Nm_s_rad: 60000.0   # N·m per rad/s
    heading_ki_Nm_rad_s: 100.0     # N·m per rad·s; trims the steady yaw moment of the wind
    turn_slowdown_deg: 45.0    # deg; speed demand falls as cos(error) beyond this heading error
    # LOITER (and GUIDED) entered by a mode change hold the boat's stopping point,
    # (|V|² − v₀²)/(2a) ahead along its course over ground, as ArduPilot Rover's Loiter does
    # (ATC_DECEL_MAX; ArduPilot has v₀ = 0). Before, they held the point where the mode changed,
    # and a boat under way turned back to it (held 48–78 m from it, docs/guidance.md, "LOITER
    # entered under way"). a: the controller box's 2 kN of reverse thrust plus the drag
    # decelerate the hull by 0.19 m/s² at rest and 0.34 m/s² at 3 m/s; 0.15 leaves the feedback
    # a margin at every speed (27 m at 3 m/s).
    stop_decel_m_s2: 0.15      # m/s²
    # m/s; v₀, guidance's station_keeping.direct_entry_speed_m_s: slower than that the station
    # keeper holds where the boat is and brakes the drift itself. Measured (LOITER after 10 s
    # adrift at 0.4–0.5 m/s, seeds 1–10): with v₀ = 0 the point 0.5–0.8 m downstream raised the
    # median p95 from 2.80 to 3.15 m (a point as far upstream: 2.51 m).
    stop_min_speed_m_s: 1.0
  failsafe:                # docs/mavlink.md "Failsafes"; actions: 0 report only, 1 RTL (HOLD if
                           # it cannot), 2 HOLD, 5 HOLD + disarm, 6 LOITER (HOLD if it cannot),
                           # numbered as ArduPilot Rover's FENCE_ACTION / FS_ACTION
    gcs_enabled: true      # on: a 9.8 t boat must not keep going blind, AUTO included (issue 10)
    gcs_timeout_s: 5.0     # s without a GCS HEARTBEAT (ArduPilot's FS_GCS_TIMEOUT default)
    gcs_action: 2          # HOLD (allowed 1, 2, 6): stop where the station last saw the boat
    # Drive fault or lost drive status on CAN. The driver calls a drive stale after 0.3 s without
    # status (config/can.yaml); 0.5 s more rides out one stall of a loaded autopilot process
    # (the drives' own watchdog trips at 0.25 s without commands) without stopping the boat.
    drive_timeout_s: 0.5
    drive_action: 2        # HOLD (allowed 2, 5): zero thrust demand; 5 also disables the drives
    # Estimator unhealthy this long, armed in a mode that moves (ArduPilot: 1 s of bad variance,
    # EKF_CHECK_ITERATIONS_MAX at 10 Hz). A rejected measurement makes the filter unhealthy
    # until the sensor's next one passes (0-0.1 % of ticks, runs of up to 0.2 s over 3 x 150 s
    # of AUTO in the default sea: docs/mavlink.md); 1.5 s keeps a wide margin over that. The filter calls itself unhealthy
    # 2 s into a GNSS outage (estimator.health.gnss_timeout_s): HOLD 3.5 s after the last fix.
    estimator_timeout_s: 1.5
    estimator_action: 2    # HOLD (allowed 0, 2, 5), ArduPilot's FS_EKF_ACTION default
    fence_enabled: true    # enforce the uploaded fence (no fence uploaded: nothing to enforce)
    fence_action: 2        # HOLD (allowed 0, 1, 2, 5, 6): stop at the line rather than cross it
    mission_done_action: 2 # HOLD after the last item (allowed 1, 2, 5, 6), as before
    # Off-track alarm (a marine track-control system's cross-track alarm, IEC 62065): the boat
    # farther than this from the path guidance planned, for track_delay_s, while AUTO, GUIDED or
    # RTL sail it. 25 m, 2.5 hull lengths: above the RDO-MPC's largest distance from its plan
    # on the demonstration mission in the default sea (seeds 1-10: 18 / 20 / 22 m at 2 / 3 /
    # 4 m/s, no alarm in the 30 runs; docs/mavlink.md "Failsafes"), so it sounds when the track
    # is lost rather than at every wave's swing.
    track_limit_m: 25.0    # m; 0 = off
    track_delay_s: 2.0     # s beyond the limit before it sounds (the waves' swing is ~7 s)
    track_action: 0        # report only (allowed 0, 2, 6): the operator decides
  telemetry:               # default stream rates, Hz (0 = off); SET_MESSAGE_INTERVAL overrides
    sys_status_hz: 1.0     # Hz; health bits change slowly
    gps_raw_int_hz: 2.0    # Hz; a 5 Hz receiver is typical, 2 Hz keeps a 57 600 Bd radio light
    global_position_int_hz: 5.0   # Hz; map icon update rate QGC animates smoothly
    local_position_ned_hz: 5.0    # Hz
    attitude_hz: 10.0      # Hz; heading indicator
    vfr_hud_hz: 4.0        # Hz; speed/heading instruments
    nav_controller_output_hz: 2.0 # Hz; bearing/xtrack to the current target
    servo_output_raw_hz: 2.0      # Hz; thrusts and rudder angles
    mission_current_hz: 1.0       # Hz; ArduPilot streams it at 1 Hz as well
    home_position_hz: 0.1         # Hz; QGC also requests it, a slow stream catches late joiners
    # B/s the streams may take of each link, whatever a station asks (SET_MESSAGE_INTERVAL,
    # REQUEST_DATA_STREAM, SR_* parameters): a 57 600 Bd SiK radio carries ~5.7 kB/s both ways
    # together, so 3 kB/s leaves room for the uplink and for replies. The defaults above need
    # ~1.4 kB/s. Raise it for a wired or Wi-Fi link.
    link_budget_bytes_s: 3000.0
  signing:                 # MAVLink 2 signing policy (docs/mavlink.md)
    loopback_exempt: false # unsigned commands from 127.0.0.1 are refused too (the issue's default)
    accept_setup_signing: true  # SETUP_SIGNING sets the key; once signing is on it must be signed
    # While signing is off, an (unsigned) SETUP_SIGNING only from a station on this host: over
    # a radio or the network anyone in range could otherwise set a key and take the vehicle
    # (ArduPilot, with no key set, takes it on any link; only USB bypasses a key once set).
    # none | loopback | any.
    unsigned_setup_signing_from: loopback

# Simulated navigation sensors (sitl/sensors.py, docs/estimation.md). Not in the paper (it
# feeds the controller the true state); values are those of typical small-craft sensors.
# Each sensor samples at the first simulation step at or after its epoch; a measurement is
# stamped with that time of validity and delivered `latency_s` later.
sensors:
  gnss:                    # single-frequency receiver with SBAS (u-blox M8 class), 5 Hz
    rate_hz: 5.0           # Hz
    latency_s: 0.2         # s; solution + NMEA 2000 gateway
    dropout_probability: 0.02   # each fix lost independently
    position_noise_m: 1.0  # m, white, 1σ per axis
    # m, 1σ per axis of the slowly wandering part (multipath, ionosphere): first-order
    # Gauss–Markov. White + bias = 1.8 m per axis, CEP ≈ 2.1 m: "a few metres" (issue 8).
    bias_sigma_m: 1.5
    bias_time_constant_s: 120.0  # s
    sog_noise_m_s: 0.05    # m/s, 1σ (Doppler velocity, the receiver's datasheet class)
    cog_noise_at_1_m_s_deg: 2.9  # deg at 1 m/s, ∝ 1/SOG: 0.05 m/s across the track
    satellites_used: 14    # reported with a good fix
    hdop: 0.9              # reported with a good fix
  heading:                 # dual-antenna GNSS compass / fluxgate, 10 Hz
    rate_hz: 10.0          # Hz
    latency_s: 0.05        # s
    dropout_probability: 0.01
    noise_deg: 0.5         # deg, 1σ (issue 8: "~0.5°")
  yaw_rate:                # MEMS rate-of-turn sensor (PGN 127251), 20 Hz
    rate_hz: 20.0          # Hz
    latency_s: 0.01        # s
    dropout_probability: 0.01
    noise_deg_s: 0.3       # deg/s, 1σ white
    bias_initial_sigma_deg_s: 0.2   # deg/s, 1σ of the turn-on bias
    bias_random_walk_deg_s_rt_s: 0.005  # deg/s/√s, in-run bias instability
  faults:                  # injected faults by time of validity (tests and scenario studies)
    gnss_outages: []       # [{start_s, duration_s}]: NO_FIX reports
    gnss_jumps: []         # [{start_s, duration_s, north_m, east_m}]: offset positions
    heading_glitches: []   # [{start_s, duration_s, offset_deg}]: offset headings

# Navigation filter (autopilot/estimation, docs/estimation.md): an EKF on the 3-DOF kinematic
# model in local NED about home; states n, e, ψ, u, v, r, gyro bias, GNSS bias n, e.
estimator:
  max_delay_s: 1.0         # s; a measurement older than the newest by more is dropped as late
  max_predict_step_s: 0.05 # s; longest single prediction step
  gate_probability: 0.9999 # χ² gate: NIS above chi2.ppf(0.9999, dof) is rejected (≈ 3.9σ in 1-D)
  # kinetic: the body velocities follow the hull model (autopilot/vessel.py) driven by the wrench
  # the allocation commanded, with the current as states (docs/estimation.md, "Process model");
  # kinematic: the random-walk model of the first filter (for comparison; and the fallback while
  # no wrench is known)
  process_model: kinetic
  # White-noise densities driving the body velocities, kinematic model. Chosen so the 3σ band
  # holds the error over a 10 s GNSS outage on Tests 1 and 2 in the default sea (NEES).
  q_surge_m2_s3: 0.05      # m²/s³
  q_sway_m2_s3: 0.05       # m²/s³
  q_yaw_rad2_s3: 0.01      # rad²/s³
  # The kinetic model's unmodelled loads as white accelerations. First-order waves dominate
  # (docs/vessel.md, H_s 0.5 m: 9.4 kN RMS beam on m22 = 20.8 t is 0.45 m/s²; 1.7 kN head on
  # m11 = 10.3 t is 0.16 m/s²; 7.5 kN·m on m33 = 43.9 t·m² is 0.17 rad/s²): over the 0.2 s between
  # GNSS fixes they move ν as a random walk of density q ≈ a_rms² × 0.2 s. Physical values, not
  # tuned to the cost (docs/estimation.md has the cost for 0.2×, 1× and 5× the first guess).
  kinetic_q_surge_m2_s3: 0.005 # m²/s³
  kinetic_q_sway_m2_s3: 0.04   # m²/s³
  # yaw raised from the waves' 0.006 to 0.01: the model has no slow yaw moment (the current's
  # Munk moment, wind; the load bias below is off), and the 20 Hz gyro must carry r past it
  # (Test 2 seed 1, 30 s: heading RMS 0.0036 rad with 0.006, 0.0028 with 0.01)
  kinetic_q_yaw_rad2_s3: 0.01  # rad²/s³
  # Water current as two states (the relative-velocity hull model). Off: without a speed-through-
  # water sensor it cannot be told from a slow force — in surge the hull's damping is so small
  # (≈ 500 N per m/s at 1.5 m/s) that the 0.1 kN of wind reads as a 0.2–0.3 m/s current; in the
  # default sea its RMS error was 0.26–0.42 m/s on a 0.5 m/s current and the cost no lower
  # (docs/estimation.md, "Current or force bias"). The RBF observer owns it with the rest.
  estimate_current: false
  # 0.05 m/s drift over 300 s in the environment is 2σ²/τ ≈ 2e-5 m²/s³; more for the slow wind
  # and wave-drift load the state takes as well
  q_current_m2_s3: 1.0e-4  # m²/s³
  initial_current_sigma_m_s: 0.5  # m/s; "about 1 knot" (environment.current)
  # A slowly varying load in body axes, as accelerations, instead (the filter's own; the RBF
  # observer keeps its d̂ for the controller). Off: Test 1 cost the same with it (1.28/1.30/1.23
  # against 1.29/1.32/1.20), but in a 10 s GNSS outage the noisy load estimate is integrated
  # twice: peak errors 7.8 m against 4.4 m, NEES 12.6 beyond the 3σ quantile 11.8
  # (docs/estimation.md, "Current or force bias"). What it stands for: the
  # current through the hull (0.5 m/s: up to 2.7 kN sway, 3 kN·m yaw at rest; the Munk moment of
  # a crabbing hull, 3–23 kN·m), wind 0.1–0.5 kN, wave drift 0.1–0.2 kN. Its body-frame value
  # turns with the hull (r ≈ 0.1 rad/s in Test 1): a load a rotating at r changes at a·r, so
  # q ≈ (a r)² × 10 s: surge (0.013·0.1)² · 10 ≈ 2e-5, sway (0.06·0.1)² · 10 ≈ 4e-4,
  # yaw (0.1·0.1)² · 10 = 1e-3; surge raised to 1e-4 for the thrust model's error.
  estimate_force_bias: false
  force_bias_q_surge_m2_s5: 1.0e-4
  force_bias_q_sway_m2_s5: 4.0e-4
  force_bias_q_yaw_rad2_s5: 1.0e-3
  initial_force_bias_sigma_surge_m_s2: 0.05   # 0.5 kN on m11
  initial_force_bias_sigma_sway_m_s2: 0.1     # 2 kN on m22
  initial_force_bias_sigma_yaw_rad_s2: 0.2    # 9 kN·m on m33
  wrench_timeout_s: 0.5    # s; five control periods without a wrench → kinematic prediction
  gyro_bias_random_walk_deg_s_rt_s: 0.005   # deg/s/√s
  initial_gyro_bias_sigma_deg_s: 0.5        # deg/s
  gnss_bias_sigma_m: 1.5   # m; the receiver's slowly wandering error (bias state)
  gnss_bias_time_constant_s: 120.0          # s
  # s of continuous rejection before the position is reset to GNSS, the heading to the heading
  # sensor (PX4 style); longer than any glitch the gate should ride through
  position_reset_after_s: 5.0
  heading_reset_after_s: 5.0
  # s of continuous rejection of GNSS velocity or yaw rate before that state is reset to the
  # measurement (the random-walk model fell behind a hard manoeuvre: without it, a lock-out)
  measured_state_reset_after_s: 1.0
  output_smoothing_time_constant_s: 1.0     # s; corrections reach the controller smoothly
  health:
    max_eph_m: 10.0        # m; xy_valid while eph (= √(σ_n² + σ_e²)) is below
    max_heading_sigma_deg: 5.0   # deg; heading_valid below
    max_velocity_sigma_m_s: 1.0  # m/s; velocity_valid below
    gnss_timeout_s: 2.0    # s without a fused GNSS position: unhealthy (dead reckoning)
    heading_timeout_s: 1.0 # s without a fused heading
    yaw_rate_timeout_s: 1.0  # s without a fused yaw rate
    max_test_ratio: 1.0    # latest innovation beyond its gate: unhealthy

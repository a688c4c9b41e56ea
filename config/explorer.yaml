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

environment:               # Eqs. 12–15; coefficients are ours (the paper gives none)
  water_density_kg_m3: 1025.0
  air_density_kg_m3: 1.225
  gravity_m_s2: 9.81
  current:                 # Eq. 13: ½ ρ_w V_c² C A (cos γ, sin γ, sin 2γ), γ = current angle rel. to bow
    enabled: true
    speed_m_s: 0.5         # "constrained waters" (Notes, "Disturbances")
    direction_deg: 45.0    # direction the current flows towards, clockwise from north
    speed_variation_m_s: 0.05
    direction_variation_deg: 5.0
    variation_time_constant_s: 300.0
    coeff_x: 0.6           # blunt-ended hull, frontal
    coeff_y: 0.9           # flat-plate-like lateral drag of a shallow-draft hull
    coeff_n: 0.1           # yaw moment coefficient (moment arm in units of L)
    frontal_area_m2: 2.0   # beam × draft = 3.2 × 0.64
    lateral_area_m2: 6.2   # length × draft = 9.65 × 0.64
  wind:                    # Eq. 14: ½ ρ_a V_w² C A (cos γ, sin γ, sin 2γ)
    enabled: true
    mean_speed_m_s: 8.0    # "constrained waters" (Notes, "Disturbances")
    direction_deg: 120.0   # direction the wind comes from, clockwise from north
    gust_std_m_s: 1.5      # seeded first-order Gauss–Markov gusts
    gust_time_constant_s: 10.0
    coeff_x: 0.7           # Isherwood-range values for a small craft with a cabin
    coeff_y: 0.9
    coeff_n: 0.1
    frontal_area_m2: 4.8   # beam × 1.5 m freeboard + cabin
    lateral_area_m2: 14.5  # length × 1.5 m
  waves:                   # Eq. 15: JONSWAP spectrum, force patterns (cos β, sin β, sin 2β)
    enabled: true
    significant_height_m: 0.5   # "constrained waters"
    peak_period_s: 3.0          # short fetch-limited sea
    gamma: 3.3                  # standard JONSWAP peak enhancement
    direction_deg: 150.0        # direction the waves come from, clockwise from north
    n_components: 60
    omega_min_rad_s: 0.8
    omega_max_rad_s: 6.0
    # First-order (wave-frequency) force per metre of component amplitude. Chosen so that, at
    # H_s = 0.5 m, the RMS forces are of the order found in the Notes' probe (~0.2 kN surge,
    # ~0.5 kN sway, ~1 kN·m yaw): a 9.65 m hull in short waves feels only part of the
    # Froude–Krylov pressure because the wavelength (~14 m) is close to its length.
    force_coeff_x_N_m: 2000.0
    force_coeff_y_N_m: 4500.0
    force_coeff_n_Nm_m: 9000.0
    # Second-order mean drift per m² of component amplitude (slowly varying part).
    mean_drift_coeff_x_N_m2: 800.0
    mean_drift_coeff_y_N_m2: 2000.0
    mean_drift_coeff_n_Nm_m2: 2000.0

simulation:
  integration_step_s: 0.01     # RK4 step of the plant, independent of the controller period
  seed: 1
  # Relative change of the plant's hydrodynamic parameters against the nominal model
  # (Test 1 of Section 4 uses 10 %). 0 = nominal. Sign pattern: sitl/plant.py.
  parameter_perturbation: 0.0

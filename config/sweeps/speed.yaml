# The speed frontier with current and wind (waves off): Test 2 with u_d from 2 to 5 m/s (the
# same r_d(t)), every controller, seeds 1-10 (docs/limits.md, "The robustness frontier").
#   usv-sim sweep config/sweeps/speed.yaml --out speed.csv [--scheduler tcp://127.0.0.1:8786]
name: speed
scenarios: [test2]
controllers: [rdo-mpc, mpc, mpc-wf, asmc, los-pid]
seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]
scales:
  - {current: 1.0, wind: 1.0, waves: 0.0}
params:
  reference_speed_m_s: [2.0, 3.0, 4.0, 5.0]

# Where the observer should earn its place (issue 12, docs/limits.md): RDO-MPC vs MPC vs
# MPC + wave filter on the four observer scenarios, waves on and off, per seed.
#   usv-sim sweep config/sweeps/observer.yaml --out observer.csv
name: observer
scenarios: [obs-current-turn, obs-gust-front, obs-hull-20, obs-thrust-loss]
controllers: [rdo-mpc, mpc, mpc-wf]
seeds: [1, 2, 3, 4, 5]
scales:
  - {current: 1.0, wind: 1.0, waves: 1.0}
  - {current: 1.0, wind: 1.0, waves: 0.0}

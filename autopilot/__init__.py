"""Explorer USV autopilot: estimation, guidance, RDO-MPC, allocation and the vehicle logic."""

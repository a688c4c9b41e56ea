"""Trajectory-tracking controllers: RDO-MPC (ours and as printed), MPC, MPC-WF, ASMC, LOS-PID."""

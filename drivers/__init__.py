"""Transports: the only code that knows MAVLink links and the CAN bus. Imports nothing of ours."""

"""Mission items, plan files, durable storage and the MAVLink protocol state machines."""

"""Child process for the two-process gateway test: the simulated drives on the remote bus.

Runs :class:`sitl.can_drives.SimulatedDrives` on its own monotonic clock: reads commands,
applies the watchdog, and reports the applied setpoints as the delivered values (an ideal
actuator) until it is terminated or ``--run-s`` passes.
Usage: python -m tests.can_drives_worker PORT [--run-s 60]   (remote gateway on 127.0.0.1:PORT)
       python -m tests.can_drives_worker vcan0 [--run-s 60]  (SocketCAN interface)
"""

from __future__ import annotations

import argparse
import sys
import time

from drivers.can_bus import CanEndpoint, RemoteBusConfig, SocketCanBusConfig, open_bus
from drivers.can_dbc import load_database
from sitl.can_drives import SimDrivesConfig, SimulatedDrives


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("bus", help="gateway port on 127.0.0.1, or a SocketCAN interface")
    parser.add_argument("--run-s", type=float, default=60.0)
    args = parser.parse_args(argv)
    db = load_database()
    if args.bus.isdigit():
        cfg = RemoteBusConfig(interface="remote", port=int(args.bus))
    else:
        cfg = SocketCanBusConfig(interface="socketcan", channel=args.bus)
    ep = CanEndpoint(open_bus(cfg))
    t0 = time.monotonic()
    drives = SimulatedDrives(SimDrivesConfig(watchdog_period_s=0.25), db, ep.send, start_s=0.0)
    print("drives ready", flush=True)
    try:
        while (now := time.monotonic() - t0) < args.run_s:
            for msg in ep.poll(timeout_s=0.005):
                drives.handle(msg, time.monotonic() - t0)
            sp = drives.setpoints(now)
            drives.publish_status(now, sp.thrust_port_N, sp.thrust_stbd_N, sp.rudder_port_rad,
                                  sp.rudder_stbd_rad)
    finally:
        ep.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""A local CAN gateway: python-can-remote's server over a python-can virtual bus.

Every client (``interface: remote`` in the bus config) gets its own virtual-bus handle on one
channel inside the gateway process, so a frame one client sends reaches every other client
(not itself). The server binds only loopback addresses; it has no authentication.

Run it as ``python -m drivers.can_gateway [--host 127.0.0.1] [--port 54701]``; ``--port 0``
picks a free port. It prints one line ``can-gateway listening on ws://HOST:PORT/`` when it
accepts connections, which :class:`GatewayProcess` waits for.
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from drivers.can_bus import DEFAULT_GATEWAY_PORT, RemoteBusConfig

READY_PREFIX = "can-gateway listening on "


def _check_loopback(host: str) -> None:
    if host == "localhost":
        return
    if not ipaddress.ip_address(host).is_loopback:
        raise SystemExit(f"--host must be a loopback address, got {host!r}")


def main(argv: list[str] | None = None) -> int:
    """Serve the gateway until SIGTERM/SIGINT."""
    parser = argparse.ArgumentParser(prog="python -m drivers.can_gateway",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1", help="loopback address to bind")
    parser.add_argument("--port", type=int, default=DEFAULT_GATEWAY_PORT,
                        help="TCP port (0: any free port)")
    parser.add_argument("--channel", default="explorer", help="virtual-bus channel name")
    args = parser.parse_args(argv)
    _check_loopback(args.host)
    # can_remote logs every connection at INFO; keep the gateway quiet unless it fails.
    logging.basicConfig(level=logging.WARNING, format="can-gateway %(levelname)s %(message)s")
    from can_remote.server import RemoteServer

    server = RemoteServer(args.host, args.port, interface="virtual", channel=args.channel,
                          receive_own_messages=False)

    def _stop(signum: int, frame: object) -> None:
        threading.Thread(target=server.shutdown, daemon=True).start()

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    host = f"[{args.host}]" if ":" in args.host else args.host
    print(f"{READY_PREFIX}ws://{host}:{server.server_port}/", flush=True)
    try:
        server.serve_forever(poll_interval=0.1)
    finally:
        server.server_close()
    return 0


class GatewayProcess:
    """Start/stop the gateway as a subprocess (tests, launchers).

    Parameters
    ----------
    host : str
        Loopback address.
    port : int
        TCP port; 0 picks a free one (read back from :attr:`port`).

    Examples
    --------
    >>> with GatewayProcess() as gw:                      # doctest: +SKIP
    ...     bus = open_bus(gw.bus_config)
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        _check_loopback(host)
        self.host = host
        self.requested_port = port
        self.port: int | None = None
        self.url: str | None = None
        self._proc: subprocess.Popen[str] | None = None
        self._stderr: tempfile._TemporaryFileWrapper[str] | None = None

    @property
    def bus_config(self) -> RemoteBusConfig:
        """A ``remote`` bus config pointing at this gateway (after :meth:`start`)."""
        if self.port is None:
            raise RuntimeError("gateway not started")
        return RemoteBusConfig(interface="remote", host=self.host, port=self.port)

    def start(self, timeout_s: float = 15.0) -> GatewayProcess:
        """Spawn the gateway and wait until it listens (RuntimeError after ``timeout_s``)."""
        if self._proc is not None:
            raise RuntimeError("gateway already started")
        root = Path(__file__).resolve().parent.parent
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH"))
                                            if p)
        # stderr to a file, not a pipe: a chatty gateway must never block on a full pipe.
        self._stderr = tempfile.NamedTemporaryFile("w+", prefix="can-gateway-", suffix=".err")
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "drivers.can_gateway", "--host", self.host,
             "--port", str(self.requested_port)],
            stdout=subprocess.PIPE, stderr=self._stderr, text=True, env=env,
        )
        assert self._proc.stdout is not None
        deadline = time.monotonic() + timeout_s
        line = ""
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self._proc.stdout], [], [], 0.1)
            if ready:
                line = self._proc.stdout.readline()
                if line.startswith(READY_PREFIX):
                    self.url = line[len(READY_PREFIX):].strip()
                    self.port = int(self.url.rstrip("/").rsplit(":", 1)[1])
                    return self
                if line == "":
                    break
            if self._proc.poll() is not None:
                break
        self._stderr.seek(0)
        err = self._stderr.read()
        self.stop()
        raise RuntimeError(f"gateway did not start within {timeout_s} s: {line!r} {err}")

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Terminate the gateway (SIGTERM, then SIGKILL after ``timeout_s``); its exit code."""
        proc, self._proc = self._proc, None
        if proc is None:
            return None
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout_s)
        if proc.stdout is not None:
            proc.stdout.close()
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None
        return proc.returncode

    @property
    def running(self) -> bool:
        """True while the subprocess lives."""
        return self._proc is not None and self._proc.poll() is None

    def __enter__(self) -> GatewayProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


if __name__ == "__main__":
    sys.exit(main())

"""candump-format bus logs (``(ts) can0 ID#DATA R|T``) that can.Player, can-utils and
``cantools decode`` read back.

Either process attaches a :class:`CandumpLogger` to its :class:`drivers.can_bus.CanEndpoint`
and gets every frame it sent (``T``) and received (``R``). python-can's
:class:`can.CanutilsLogWriter` writes the lines; the interface name in the log is fixed
(``channel``, default ``can0``) whatever the bus is, so ``cantools decode`` and ``canplayer``
(``canplayer vcan0=can0 -I file.log``) take the file as is.
"""

from __future__ import annotations

from pathlib import Path

import can

from drivers.can_bus import CanEndpoint


class CandumpLogger:
    """Write frames to a candump ``.log``.

    Parameters
    ----------
    path : str or Path
        Output file (created or truncated; parent directories are created).
    channel : str
        Interface name written on each line.
    """

    def __init__(self, path: str | Path, channel: str = "can0") -> None:
        self.path = Path(path)
        if not channel or any(c.isspace() for c in channel):
            raise ValueError(f"log channel must be a non-empty name without spaces, got "
                             f"{channel!r}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.channel = channel
        self._writer = can.CanutilsLogWriter(self.path, channel=channel)
        self.frames = 0

    def __call__(self, msg: can.Message) -> None:
        """Log one frame (``msg.is_rx`` picks R or T)."""
        if msg.is_error_frame:
            return
        # The writer takes the frame's own channel if it has one; pin the log's name.
        line_msg = can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id, is_rx=msg.is_rx,
                               is_remote_frame=msg.is_remote_frame, data=bytes(msg.data),
                               dlc=msg.dlc, channel=None)
        self._writer.on_message_received(line_msg)
        self.frames += 1

    def attach(self, endpoint: CanEndpoint) -> CandumpLogger:
        """Log every frame ``endpoint`` sends or receives from now on."""
        endpoint.add_listener(self)
        return self

    def flush(self) -> None:
        """Push buffered lines to the file."""
        self._writer.file.flush()

    def close(self) -> None:
        """Flush and close the file."""
        self._writer.stop()

    def __enter__(self) -> CandumpLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

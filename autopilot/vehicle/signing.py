"""The signing policy: which received messages are acted on while MAVLink 2 signing is on.

The driver classifies each packet's signature (:class:`drivers.mavlink_signing.SignatureStatus`);
this module decides. With signing **off** everything is accepted. With signing **on**:

* a message that could change the vehicle — anything not in :data:`READ_ONLY_MESSAGES`, and any
  COMMAND_LONG/COMMAND_INT whose command is not in :data:`READ_ONLY_COMMANDS` (so arming, modes,
  mission upload/clear/set-current, PARAM_SET, SET_MESSAGE_INTERVAL, SETUP_SIGNING, manual
  control, guided targets …) — is acted on only if its signature is GOOD (right key, timestamp
  newer than anything seen on its stream). Unsigned, badly signed and replayed ones are dropped
  without an answer and counted per link and per reason;
* reads (HEARTBEAT, PARAM_REQUEST_LIST/READ, MISSION_REQUEST_LIST/_INT, the download's
  MISSION_ACK, REQUEST_MESSAGE …) are answered whatever their signature, so a station without
  the key can still watch — but an unsigned station HEARTBEAT does not count for the GCS
  failsafe (:meth:`SigningPolicy.trusted`), or a spoofer could keep the failsafe from firing;
* ``loopback_exempt`` (config, off by default) accepts unsigned packets from 127.0.0.1/::1 as if
  signed — badly signed or replayed ones are still refused.

It is a whitelist: a message type we have never heard of is treated as "could change the vehicle".
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from pymavlink.dialects.v20 import all as mavlink2

from drivers.mavlink_signing import SignatureStatus

READ_ONLY_MESSAGES = frozenset(
    {
        "HEARTBEAT",
        "PARAM_REQUEST_LIST",
        "PARAM_REQUEST_READ",
        "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ACK",
        "TIMESYNC",
        "SYSTEM_TIME",
        "RADIO_STATUS",
    }
)
READ_ONLY_COMMANDS = frozenset(
    {
        mavlink2.MAV_CMD_REQUEST_MESSAGE,
        mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION,
        mavlink2.MAV_CMD_GET_HOME_POSITION,
        mavlink2.MAV_CMD_GET_MESSAGE_INTERVAL,
    }
)


def is_read_only(msg: Any) -> bool:
    kind = msg.get_type()
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        return msg.command in READ_ONLY_COMMANDS
    return kind in READ_ONLY_MESSAGES


class SigningPolicy:
    """Decides per message; counts refusals by link and by reason."""

    def __init__(self, *, enabled: bool = False, loopback_exempt: bool = False) -> None:
        self.enabled = enabled
        self.loopback_exempt = loopback_exempt
        self.rejected: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))

    def trusted(self, signature: SignatureStatus, loopback: bool) -> bool:
        """Would a vehicle-changing message with this signature be acted on?"""
        if not self.enabled or signature is SignatureStatus.GOOD:
            return True
        return self.loopback_exempt and loopback and signature is SignatureStatus.UNSIGNED

    def accept(self, msg: Any, signature: SignatureStatus, loopback: bool, link: str = "") -> bool:
        """True to act on ``msg``; False (and counted) to drop it."""
        if self.trusted(signature, loopback) or is_read_only(msg):
            return True
        self.rejected[link][signature.value] += 1
        return False

    @property
    def rejected_total(self) -> int:
        return sum(sum(d.values()) for d in self.rejected.values())

    def rejected_by_reason(self) -> dict[str, int]:
        out: dict[str, int] = defaultdict(int)
        for d in self.rejected.values():
            for k, v in d.items():
                out[k] += v
        return dict(out)

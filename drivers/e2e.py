"""AUTOSAR E2E profile 2 protection of CAN frames: rolling counter + CRC-8H2F.

Layout (profile 2, as cantools implements it in ``cantools.autosar``): byte 0 is the CRC,
the low nibble of byte 1 the counter 0..15. The CRC is CRC-8H2F (polynomial 0x2F, initial
value 0xFF, final XOR 0xFF — "CRC-8/AUTOSAR") over bytes 1..7 followed by one *data ID* byte
chosen from the message's 16-entry DataIDList by the counter, so a frame of one message can
never pass as another's, and a frame replayed from 16 frames ago has the wrong data ID for a
counter that wrapped differently. The DataIDList of each message is in ``config/explorer.dbc``.

Receiver-side acceptance (:class:`E2EChecker`), decided here and documented in docs/can.md:

* **wrong length** (DLC ≠ 8): rejected, counted; the counter reference is kept.
* **CRC mismatch**: rejected, counted; the reference is kept (the counter nibble of a
  corrupted frame cannot be trusted).
* **repeated counter** (Δ = 0 mod 16): rejected, counted — stale or replayed data.
* **skipped counter** (Δ > MaxDeltaCounter, default MaxDeltaCounter = 1): rejected, counted,
  and the checker *resynchronises* on it (its CRC proved it authentic), so the next in-sequence
  frame is accepted again. One lost command frame therefore costs one further frame period
  (50 ms at the 20 Hz command rate), well inside the drives' 0.3 s watchdog; frames that keep
  skipping are all rejected and the watchdog trips. AUTOSAR's own profile 2 accepts Δ up to a
  configured MaxDeltaCounter and then needs a configured number of in-sequence frames; with
  MaxDeltaCounter = 1 and a one-frame resync this checker is the strict end of that range.
  A larger ``max_delta_counter`` (≤ 14) accepts up to that many lost frames and counts them.
* **first valid frame** after start: accepted (there is nothing to compare with).

Repeated and skipped need 2 ≤ MaxDeltaCounter ≤ 14 distinguishable from wrap-around: with a
4-bit counter a Δ of 15 is indistinguishable from "one behind", so it counts as skipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import cantools
import cantools.autosar

COUNTER_MODULO = 16


def _e2e_data_ids(message: cantools.database.can.Message) -> list[int]:
    if message.autosar is None or message.autosar.e2e is None \
            or message.autosar.e2e.data_ids is None or len(message.autosar.e2e.data_ids) != 16:
        raise ValueError(f"message {message.name} is not E2E profile 2 protected in the DBC "
                         "(needs E2EProfile 'P02' and a 16-entry E2EDataIDList)")
    return list(message.autosar.e2e.data_ids)


def protect(message: cantools.database.can.Message, payload: bytes, counter: int) -> bytes:
    """Write ``counter`` and the profile 2 CRC into an 8-byte payload.

    Parameters
    ----------
    message : cantools Message
        An E2E-protected message from :func:`drivers.can_dbc.load_database`.
    payload : bytes
        The encoded frame; bytes 0 and the low nibble of byte 1 are overwritten.
    counter : int
        0..15.

    Returns
    -------
    bytes
        The protected payload.
    """
    _e2e_data_ids(message)
    if not 0 <= counter < COUNTER_MODULO:
        raise ValueError(f"E2E counter must be 0..15, got {counter!r}")
    if len(payload) != message.length:
        raise ValueError(f"{message.name}: payload must be {message.length} bytes, got "
                         f"{len(payload)}")
    data = bytearray(payload)
    data[1] = (data[1] & 0xF0) | counter
    out = cantools.autosar.apply_profile2_crc(bytes(data), message)
    assert out is not None  # guaranteed by the checks above
    return bytes(out)


class E2EResult(Enum):
    """Verdict of the receiver-side check on one frame."""

    OK = "ok"
    INITIAL = "initial"  # first valid frame: accepted, reference set
    WRONG_LENGTH = "wrong_length"
    CRC = "crc"
    REPEATED = "repeated"
    SKIPPED = "skipped"

    @property
    def accepted(self) -> bool:
        """True for OK and INITIAL."""
        return self in (E2EResult.OK, E2EResult.INITIAL)


@dataclass(slots=True)
class E2ECounts:
    """How many frames got each verdict, plus frames inferred lost from counter jumps."""

    ok: int = 0
    initial: int = 0
    wrong_length: int = 0
    crc: int = 0
    repeated: int = 0
    skipped: int = 0
    lost: int = 0  # frames missing between accepted/resynchronised counters

    @property
    def accepted(self) -> int:
        """Frames accepted (OK + INITIAL)."""
        return self.ok + self.initial

    @property
    def rejected(self) -> int:
        """Frames rejected for any reason."""
        return self.wrong_length + self.crc + self.repeated + self.skipped


@dataclass(slots=True)
class E2EChecker:
    """Receiver-side profile 2 check of one message stream (one sender, one message).

    Parameters
    ----------
    message : cantools Message
        The E2E-protected message this checker guards.
    max_delta_counter : int
        Largest accepted counter increment, 1..14 (1: every gap is rejected).
    """

    message: cantools.database.can.Message
    max_delta_counter: int = 1
    counts: E2ECounts = field(default_factory=E2ECounts)
    _last_counter: int | None = None

    def __post_init__(self) -> None:
        _e2e_data_ids(self.message)
        if not (isinstance(self.max_delta_counter, int) and 1 <= self.max_delta_counter <= 14):
            raise ValueError(f"max_delta_counter must be an integer 1..14, got "
                             f"{self.max_delta_counter!r}")

    def check(self, data: bytes) -> E2EResult:
        """Check one received payload, update the counts and the counter reference."""
        if len(data) != self.message.length:
            self.counts.wrong_length += 1
            return E2EResult.WRONG_LENGTH
        if not cantools.autosar.check_profile2_crc(bytes(data), self.message):
            self.counts.crc += 1
            return E2EResult.CRC
        counter = data[1] & 0x0F
        if self._last_counter is None:
            self._last_counter = counter
            self.counts.initial += 1
            return E2EResult.INITIAL
        delta = (counter - self._last_counter) % COUNTER_MODULO
        if delta == 0:
            self.counts.repeated += 1
            return E2EResult.REPEATED
        self.counts.lost += delta - 1
        self._last_counter = counter
        if delta > self.max_delta_counter:
            self.counts.skipped += 1
            return E2EResult.SKIPPED
        self.counts.ok += 1
        return E2EResult.OK

    def reset(self) -> None:
        """Forget the counter reference (the next valid frame is accepted as INITIAL)."""
        self._last_counter = None

"""The MAVLink mission protocol as a transport-free state machine (messages in → messages out).

Public API (stable)
-------------------
``MissionProtocol(store, *, capacity=None, our_sysid=1, our_compid=1, item_timeout_s=1.5,
retries=5, overall_timeout_s=120.0, sequencer=None, on_change=None)``

- ``handle(t_s, msg, src_system, src_component) -> list[MAVLink_message]``: feed one received
  message (any type; non-mission messages and messages addressed to another system/component
  give ``[]``). Replies are addressed to the requester (``target_system``/``target_component``
  set to ``src_system``/``src_component``). STATUSTEXT replies are broadcast.
- ``tick(t_s) -> list``: re-requests on item timeout, ends transfers on overall timeout or when
  the retries are used up; also returns messages queued by :meth:`set_current`.
- ``set_current(seq, reset_mission, t_s=None) -> MAV_RESULT``: for MAV_CMD_DO_SET_MISSION_CURRENT
  (ACCEPTED, or FAILED when out of range / no mission, as the MAVLink spec says); the
  MISSION_CURRENT it causes is returned by the next ``tick``/``handle``.
- ``mission_current_message() -> MISSION_CURRENT`` (for periodic telemetry).
- ``messages_for_events(events) -> list``: sequencer events → MISSION_ITEM_REACHED and
  MISSION_CURRENT.
- ``update_mission(t_s, lat_deg, lon_deg) -> (events, messages)``: run the sequencer one step.
- ``opaque_id(mission_type) -> int``: CRC32 of the stored plan (PX4-style mission_id / fence_id /
  rally_points_id). pymavlink 2.4.50's dialect has no opaque-id fields in MISSION_CURRENT /
  MISSION_COUNT / MISSION_ACK, so the ids are computed and exposed but not on the wire.
- Attributes: ``store``, ``sequencer`` (a :class:`~mission.sequencer.MissionSequencer` on the
  stored mission, reloaded when a new mission is committed or cleared), ``mission_mode``
  (MISSION_CURRENT.mission_mode: 0 unknown, 1 in a mission mode, 2 suspended; the vehicle sets
  it), ``busy`` (a transfer is in progress).

Behaviour for each input
------------------------
Upload: MISSION_COUNT → MISSION_REQUEST_INT(0) → MISSION_ITEM_INT (or legacy MISSION_ITEM) → …
→ MISSION_ACK ACCEPTED. The plan is committed to the store only when the last item arrived and
the whole plan validated; any failure ends the transfer with the result below and the stored
plan, the sequencer and MISSION_CURRENT are untouched.

- COUNT 0: clears that plan type, ACK ACCEPTED (ArduPilot and PX4 do the same).
- COUNT over ``capacity[type]``: ACK NO_SPACE. Unknown mission type (or ALL): ACK UNSUPPORTED.
- COUNT from the same station mid-transfer: the old transfer is abandoned, a new one starts.
- Any transfer request (COUNT, REQUEST_LIST, CLEAR_ALL, items, requests) from another station
  (other sysid/compid) while a transfer runs: ACK DENIED to it; the running transfer continues.
- Item with seq below the expected one (a duplicate): harmless, the expected item is requested.
- Item with seq above the expected one: ACK INVALID_SEQUENCE (informational, as ArduPilot; the
  transfer stays open) and the expected item is requested again.
- Item of another mission type than the upload: not part of it; the expected item is requested.
- Invalid item: ACK with its MAV_MISSION_RESULT (see :mod:`mission.items`) + STATUSTEXT with the
  reason; transfer over, old plan kept. Whole-plan problems (DO_JUMP loops, fence polygons) are
  checked after the last item with the same effect.
- Store write failure: ACK ERROR, old plan kept.
- No item for ``item_timeout_s``: the request is repeated up to ``retries`` times, then ACK
  OPERATION_CANCELLED; ``overall_timeout_s`` after COUNT the transfer is cancelled likewise.
- MISSION_ACK from the uploading station (it cancelled): transfer over, old plan kept.
- Items when no upload runs: the very last item of the upload just committed, from the same
  station, before it sent anything else that changes plans → ACK ACCEPTED again (it missed our
  ACK); items with ``current`` 2 or 3 (ArduPilot's guided-mode convention) →
  ``[]`` (left to the vehicle); anything else → ACK ERROR.

Download: MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT / MISSION_REQUEST →
MISSION_ITEM_INT / MISSION_ITEM (the request type picks the reply type) → … → MISSION_ACK from
the station ends it. Items are returned exactly as uploaded (including seq 0 = home and the
``current`` flags). A request beyond the count: ACK INVALID_SEQUENCE. No request for
``item_timeout_s × (retries + 1)`` or ``overall_timeout_s``: the download ends quietly (the
station retries by itself). Requests outside a download are answered too (read-only).

MISSION_CLEAR_ALL (one type or MAV_MISSION_TYPE_ALL): ACK ACCEPTED after the empty plan is
durably stored (ERROR if that fails). MISSION_SET_CURRENT: MISSION_CURRENT always; out of range →
STATUSTEXT error and MISSION_CURRENT with the unchanged seq. MISSION_CURRENT carries ``total``
(items excluding home; UINT16_MAX when there is no mission), ``mission_state`` and
``mission_mode``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import ClassVar

from pymavlink.dialects.v20 import common as mavlink2

from mission.items import (
    MISSION_TYPE_NAMES,
    MISSION_TYPES,
    MissionItem,
    MissionItemError,
    check_item,
    item_from_message,
    item_to_message,
    plan_home_seq0,
    result_name,
    validate_mission,
)
from mission.sequencer import (
    CurrentChanged,
    ItemReached,
    MissionEvent,
    MissionFinished,
    MissionSequencer,
)
from mission.statustext import needs_chunks, next_text_id, statustext_messages
from mission.storage import MissionStore

DEFAULT_CAPACITY: dict[int, int] = {
    mavlink2.MAV_MISSION_TYPE_MISSION: 700,
    mavlink2.MAV_MISSION_TYPE_FENCE: 100,
    mavlink2.MAV_MISSION_TYPE_RALLY: 20,
}
UINT16_MAX = 65535

Message = mavlink2.MAVLink_message
Source = tuple[int, int]


@dataclass
class _Transfer:
    kind: str  # "upload" | "download"
    mission_type: int
    partner: Source
    count: int
    started_s: float
    last_s: float  # upload: last request sent; download: last request received
    retries_left: int
    next_seq: int = 0
    items: list[MissionItem] = field(default_factory=list)


class MissionProtocol:
    """Mission upload/download/clear/current for one vehicle (see the module docstring).

    Parameters
    ----------
    store : MissionStore
        Where plans live; it is changed only by a complete valid upload or a clear.
    capacity : dict[int, int], optional
        Maximum item count per MAV_MISSION_TYPE (default :data:`DEFAULT_CAPACITY`). A type
        missing from the dict gets capacity 0 (every non-empty upload: NO_SPACE).
    our_sysid, our_compid : int
        This vehicle's MAVLink address; messages addressed elsewhere are ignored.
    item_timeout_s : float
        Time without the expected item before it is requested again (s, > 0).
    retries : int
        Re-requests per item before the upload is cancelled (≥ 0).
    overall_timeout_s : float
        Longest a transfer may take from its start (s, > 0).
    sequencer : MissionSequencer, optional
        Executor of the stored mission (default: one with default radii and the store's home
        convention). It is loaded with the stored mission now and on every change.
    on_change : callable(mission_type), optional
        Called after a plan type was replaced or cleared in the store.
    """

    def __init__(
        self,
        store: MissionStore,
        *,
        capacity: dict[int, int] | None = None,
        our_sysid: int = 1,
        our_compid: int = 1,
        item_timeout_s: float = 1.5,
        retries: int = 5,
        overall_timeout_s: float = 120.0,
        sequencer: MissionSequencer | None = None,
        on_change: Callable[[int], None] | None = None,
    ) -> None:
        cap = dict(DEFAULT_CAPACITY if capacity is None else capacity)
        for t, n in cap.items():
            if t not in MISSION_TYPES:
                raise ValueError(f"capacity key {t!r}: allowed mission types are 0, 1, 2")
            if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= UINT16_MAX:
                raise ValueError(f"capacity[{t}]={n!r}: must be an int in [0, {UINT16_MAX}]")
        for name, v in (
            ("item_timeout_s", item_timeout_s),
            ("overall_timeout_s", overall_timeout_s),
        ):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r}: must be a finite number of seconds > 0")
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
            raise ValueError(f"retries={retries!r}: must be an int ≥ 0")
        for name, v in (("our_sysid", our_sysid), ("our_compid", our_compid)):
            if not 1 <= v <= 255:
                raise ValueError(f"{name}={v!r}: must be in [1, 255]")
        self.store = store
        self.capacity = {t: cap.get(t, 0) for t in MISSION_TYPES}
        self.our_sysid = our_sysid
        self.our_compid = our_compid
        self.item_timeout_s = float(item_timeout_s)
        self.retries = retries
        self.overall_timeout_s = float(overall_timeout_s)
        self.home_seq0 = store.home_seq0
        self.sequencer = sequencer or MissionSequencer(home_seq0=store.home_seq0)
        self.sequencer.load(store.items(mavlink2.MAV_MISSION_TYPE_MISSION))
        self.on_change = on_change
        self.mission_mode = 0
        self._transfer: _Transfer | None = None
        self._last_upload: tuple[Source, int, MissionItem] | None = None
        self._outbox: list[Message] = []
        self._now = -math.inf
        self._statustext_id = 0

    # --- public --------------------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        """True while an upload or download is in progress."""
        return self._transfer is not None

    def opaque_id(self, mission_type: int) -> int:
        """CRC32 of the stored plan of ``mission_type`` (0 when empty)."""
        return self.store.checksum(mission_type)

    def handle(
        self, t_s: float, msg: Message, src_system: int, src_component: int
    ) -> list[Message]:
        """Process one received message; return the replies."""
        self._now = max(self._now, float(t_s))
        out = self._drain()
        handler = self._HANDLERS.get(msg.get_type())
        if handler is None or not self._addressed_to_us(msg):
            return out
        out.extend(handler(self, msg, (int(src_system), int(src_component))))
        return out

    def tick(self, t_s: float) -> list[Message]:
        """Time passes: re-request, time out; also flush queued messages."""
        self._now = max(self._now, float(t_s))
        out = self._drain()
        tr = self._transfer
        if tr is None:
            return out
        now = self._now
        if tr.kind == "upload":
            if now - tr.started_s > self.overall_timeout_s:
                out += self._fail(
                    mavlink2.MAV_MISSION_OPERATION_CANCELLED,
                    f"{MISSION_TYPE_NAMES[tr.mission_type]} upload timed out after "
                    f"{self.overall_timeout_s:g} s; old plan kept",
                )
            elif now - tr.last_s >= self.item_timeout_s:
                if tr.retries_left > 0:
                    tr.retries_left -= 1
                    tr.last_s = now
                    out.append(self._request(tr))
                else:
                    out += self._fail(
                        mavlink2.MAV_MISSION_OPERATION_CANCELLED,
                        f"no item {tr.next_seq} after {self.retries} re-requests; old plan kept",
                    )
        else:
            idle_limit = self.item_timeout_s * (self.retries + 1)
            if now - tr.started_s > self.overall_timeout_s or now - tr.last_s > idle_limit:
                self._transfer = None
                out += self._statustext(
                    mavlink2.MAV_SEVERITY_WARNING,
                    f"{MISSION_TYPE_NAMES[tr.mission_type]} download abandoned (timeout)",
                )
        return out

    def set_current(self, seq: float, reset_mission: bool, t_s: float | None = None) -> int:
        """MAV_CMD_DO_SET_MISSION_CURRENT: MAV_RESULT_ACCEPTED or MAV_RESULT_FAILED.

        ``seq`` -1 keeps the current item (with ``reset_mission`` only the jump counters and a
        COMPLETE state are reset). A MISSION_CURRENT is queued either way.
        """
        if t_s is not None:
            self._now = max(self._now, float(t_s))
        now = self._now if math.isfinite(self._now) else 0.0
        try:
            s = float(seq)
        except (TypeError, ValueError):
            return mavlink2.MAV_RESULT_FAILED
        if not math.isfinite(s) or s != math.floor(s):
            self._outbox += self._statustext(
                mavlink2.MAV_SEVERITY_ERROR, f"set current: seq {seq!r} is not an integer"
            )
            return mavlink2.MAV_RESULT_FAILED
        ok, _events = self.sequencer.set_current(now, int(s), bool(reset_mission))
        if not ok:
            self._outbox += self._statustext(
                mavlink2.MAV_SEVERITY_ERROR, self._out_of_range_text(int(s))
            )
        self._outbox.append(self.mission_current_message())
        return mavlink2.MAV_RESULT_ACCEPTED if ok else mavlink2.MAV_RESULT_FAILED

    def mission_current_message(self) -> Message:
        """MISSION_CURRENT for the stored mission and the sequencer's state."""
        seq_ = self.sequencer
        no_mission = seq_.state == mavlink2.MISSION_STATE_NO_MISSION
        return mavlink2.MAVLink_mission_current_message(
            seq=seq_.current_seq,
            total=UINT16_MAX if no_mission else min(seq_.total, UINT16_MAX - 1),
            mission_state=seq_.state,
            mission_mode=self.mission_mode,
        )

    def messages_for_events(self, events: Iterable[MissionEvent]) -> list[Message]:
        """MISSION_ITEM_REACHED per reached item; one MISSION_CURRENT if the current changed."""
        out: list[Message] = []
        current_changed = False
        for ev in events:
            if isinstance(ev, ItemReached):
                out.append(mavlink2.MAVLink_mission_item_reached_message(ev.seq))
            elif isinstance(ev, CurrentChanged | MissionFinished):
                current_changed = True
        if current_changed:
            out.append(self.mission_current_message())
        return out

    def update_mission(
        self, t_s: float, lat_deg: float, lon_deg: float
    ) -> tuple[tuple[MissionEvent, ...], list[Message]]:
        """Run the sequencer with the boat at (lat_deg, lon_deg); return events and messages."""
        events = self.sequencer.update(t_s, lat_deg, lon_deg)
        return events, self.messages_for_events(events)

    # --- helpers -------------------------------------------------------------------------------

    def _drain(self) -> list[Message]:
        out, self._outbox = self._outbox, []
        return out

    def _addressed_to_us(self, msg: Message) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.our_sysid) and tc in (0, self.our_compid)

    def _ack(self, to: Source, result: int, mission_type: int) -> Message:
        return mavlink2.MAVLink_mission_ack_message(to[0], to[1], result, mission_type & 0xFF)

    def _request(self, tr: _Transfer) -> Message:
        return mavlink2.MAVLink_mission_request_int_message(
            tr.partner[0], tr.partner[1], tr.next_seq, tr.mission_type
        )

    def _statustext(self, severity: int, text: str) -> list[Message]:
        """STATUSTEXT, split into MAVLink 2 chunks (id, chunk_seq) when over 50 bytes."""
        raw = "Mission: " + text
        if not needs_chunks(raw):
            return statustext_messages(severity, raw)
        self._statustext_id = next_text_id(self._statustext_id)
        return statustext_messages(severity, raw, self._statustext_id)

    def _out_of_range_text(self, seq: int) -> str:
        n = len(self.sequencer.items)
        first = self.sequencer.first_seq
        if n <= first:
            return f"set current {seq}: no mission"
        return f"set current {seq} out of range; allowed {first}..{n - 1}"

    def _deny(self, src: Source, mission_type: int) -> list[Message]:
        assert self._transfer is not None
        p = self._transfer.partner
        return [
            self._ack(src, mavlink2.MAV_MISSION_DENIED, mission_type),
            *self._statustext(
                mavlink2.MAV_SEVERITY_WARNING, f"busy with a transfer for {p[0]}/{p[1]}; denied"
            ),
        ]

    def _other_partner(self, src: Source) -> bool:
        return self._transfer is not None and self._transfer.partner != src

    def _fail(self, result: int, reason: str) -> list[Message]:
        tr = self._transfer
        assert tr is not None
        self._transfer = None
        return [
            self._ack(tr.partner, result, tr.mission_type),
            *self._statustext(mavlink2.MAV_SEVERITY_ERROR, reason),
        ]

    def _plan_changed(self, mission_type: int) -> list[Message]:
        out: list[Message] = []
        if mission_type in (mavlink2.MAV_MISSION_TYPE_MISSION, mavlink2.MAV_MISSION_TYPE_ALL):
            self.sequencer.load(self.store.items(mavlink2.MAV_MISSION_TYPE_MISSION))
            out.append(self.mission_current_message())
        if self.on_change is not None:
            for t in (
                MISSION_TYPES if mission_type == mavlink2.MAV_MISSION_TYPE_ALL else (mission_type,)
            ):
                self.on_change(t)
        return out

    # --- handlers ------------------------------------------------------------------------------

    def _on_count(self, msg: Message, src: Source) -> list[Message]:
        t = int(msg.mission_type)
        if self._other_partner(src):
            return self._deny(src, t)
        if t not in MISSION_TYPES:
            return [
                self._ack(src, mavlink2.MAV_MISSION_UNSUPPORTED, t),
                *self._statustext(
                    mavlink2.MAV_SEVERITY_ERROR, f"upload of mission_type {t}: allowed 0, 1, 2"
                ),
            ]
        self._transfer = None  # the same station restarted: abandon its old transfer
        self._last_upload = None  # ...and it has moved on from its last upload
        count = int(msg.count)
        if count > self.capacity[t]:
            return [
                self._ack(src, mavlink2.MAV_MISSION_NO_SPACE, t),
                *self._statustext(
                    mavlink2.MAV_SEVERITY_ERROR,
                    f"{count} {MISSION_TYPE_NAMES[t]} items > capacity {self.capacity[t]}",
                ),
            ]
        if count == 0:
            return self._clear(src, t)
        self._transfer = _Transfer("upload", t, src, count, self._now, self._now, self.retries)
        return [self._request(self._transfer)]

    def _on_item(self, msg: Message, src: Source) -> list[Message]:
        tr = self._transfer
        t = int(getattr(msg, "mission_type", 0))
        if tr is not None and tr.partner != src:
            return self._deny(src, t)
        if tr is None or tr.kind != "upload":
            last = self._last_upload
            if last is not None and last[0] == src and last[1] == t and msg.seq == last[2].seq:
                try:
                    same = item_from_message(msg) == last[2]
                except MissionItemError:
                    same = False
                if same:  # the station missed our ACK of the upload just committed
                    return [self._ack(src, mavlink2.MAV_MISSION_ACCEPTED, t)]
            if msg.current in (2, 3):
                return []  # ArduPilot guided-mode / altitude-change request: the vehicle's business
            return [
                self._ack(src, mavlink2.MAV_MISSION_ERROR, t),
                *self._statustext(
                    mavlink2.MAV_SEVERITY_WARNING,
                    f"item {msg.seq} received but no upload in progress",
                ),
            ]
        if t != tr.mission_type or msg.seq < tr.next_seq:
            # Not part of this upload, or a duplicate of an item we have: ask for what we need.
            tr.last_s = self._now
            return [self._request(tr)]
        if msg.seq > tr.next_seq:
            tr.last_s = self._now
            return [self._ack(src, mavlink2.MAV_MISSION_INVALID_SEQUENCE, t), self._request(tr)]
        try:
            item = item_from_message(msg)
        except MissionItemError as e:
            return self._fail(e.result, f"item {msg.seq}: {e.reason}")
        # whether this plan's seq 0 is home is known once seq 0 is in (items arrive in order)
        home = plan_home_seq0(tr.items[0] if tr.items else item, home_seq0=self.home_seq0)
        problem = check_item(item, tr.count, home_seq0=home)
        if problem is not None:
            return self._fail(problem.result, f"item {problem.seq}: {problem.reason}")
        tr.items.append(item)
        tr.next_seq += 1
        tr.retries_left = self.retries
        tr.last_s = self._now
        if tr.next_seq < tr.count:
            return [self._request(tr)]
        problem = validate_mission(tr.items, home_seq0=self.home_seq0)
        if problem is not None:
            return self._fail(problem.result, f"item {problem.seq}: {problem.reason}")
        try:
            self.store.replace(t, tr.items)
        except (OSError, ValueError) as e:
            return self._fail(mavlink2.MAV_MISSION_ERROR, f"could not store the plan: {e}")
        self._transfer = None
        self._last_upload = (src, t, item)
        out = [self._ack(src, mavlink2.MAV_MISSION_ACCEPTED, t), *self._plan_changed(t)]
        if (t == mavlink2.MAV_MISSION_TYPE_MISSION and self.home_seq0
                and not plan_home_seq0(tr.items[0], home_seq0=True)):
            # Say so: a station that meant it as home (ArduPilot ignores seq 0's frame) sees
            # that its seq 0 will be sailed, and MAVSDK's user that the first waypoint counts.
            out += self._statustext(
                mavlink2.MAV_SEVERITY_INFO,
                "seq 0 is a waypoint in a relative-altitude frame, not a home: sailed as item 0",
            )
        return out

    def _on_request_list(self, msg: Message, src: Source) -> list[Message]:
        t = int(msg.mission_type)
        if self._other_partner(src):
            return self._deny(src, t)
        if t not in MISSION_TYPES:
            return [self._ack(src, mavlink2.MAV_MISSION_UNSUPPORTED, t)]
        self._transfer = None
        count = self.store.count(t)
        if count > 0:
            self._transfer = _Transfer("download", t, src, count, self._now, self._now, 0)
        return [mavlink2.MAVLink_mission_count_message(src[0], src[1], count, t)]

    def _on_request(self, msg: Message, src: Source) -> list[Message]:
        t = int(msg.mission_type)
        tr = self._transfer
        if tr is not None and tr.partner != src:
            return self._deny(src, t)
        if tr is not None and tr.kind == "upload":
            return []  # the uploading station asks for items: confused; the upload goes on
        if t not in MISSION_TYPES:
            return [self._ack(src, mavlink2.MAV_MISSION_UNSUPPORTED, t)]
        items = self.store.items(t)
        if not 0 <= msg.seq < len(items):
            return [self._ack(src, mavlink2.MAV_MISSION_INVALID_SEQUENCE, t)]
        if tr is not None:
            tr.last_s = self._now
        legacy = msg.get_type() == "MISSION_REQUEST"
        return [item_to_message(items[msg.seq], src[0], src[1], legacy=legacy)]

    def _on_ack(self, msg: Message, src: Source) -> list[Message]:
        tr = self._transfer
        if tr is not None and tr.partner == src:
            self._transfer = None  # download finished, or the station cancelled its upload
        return []

    def _clear(self, src: Source, t: int) -> list[Message]:
        try:
            self.store.clear(t)
        except (OSError, ValueError) as e:
            return [
                self._ack(src, mavlink2.MAV_MISSION_ERROR, t),
                *self._statustext(mavlink2.MAV_SEVERITY_ERROR, f"could not clear: {e}"),
            ]
        self._last_upload = None
        return [self._ack(src, mavlink2.MAV_MISSION_ACCEPTED, t), *self._plan_changed(t)]

    def _on_clear_all(self, msg: Message, src: Source) -> list[Message]:
        t = int(msg.mission_type)
        if self._other_partner(src):
            return self._deny(src, t)
        if t not in MISSION_TYPES and t != mavlink2.MAV_MISSION_TYPE_ALL:
            return [self._ack(src, mavlink2.MAV_MISSION_UNSUPPORTED, t)]
        self._transfer = None
        return self._clear(src, t)

    def _on_set_current(self, msg: Message, src: Source) -> list[Message]:
        now = self._now if math.isfinite(self._now) else 0.0
        ok, _events = self.sequencer.set_current(now, int(msg.seq), False)
        out: list[Message] = []
        if not ok:
            out += self._statustext(mavlink2.MAV_SEVERITY_ERROR, self._out_of_range_text(msg.seq))
        out.append(self.mission_current_message())
        return out

    _HANDLERS: ClassVar[dict[str, Callable[[MissionProtocol, Message, Source], list[Message]]]] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_ACK": _on_ack,
        "MISSION_CLEAR_ALL": _on_clear_all,
        "MISSION_SET_CURRENT": _on_set_current,
    }


def result_text(result: int) -> str:
    """Name of a MAV_MISSION_RESULT (re-exported for the vehicle's logs)."""
    return result_name(result)

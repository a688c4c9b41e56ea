"""Mission items: the model, conversion to and from MAVLink, and validation.

Public API (stable; the vehicle side imports it)
------------------------------------------------
``MissionItem``
    Frozen item. ``x``/``y`` are *always* integers: latitude/longitude in degrees × 1e7 for
    commands that carry a position, whatever frame or message they arrived in (a legacy
    ``MISSION_ITEM`` carries float degrees; they are converted). For commands without a position
    ``x``/``y`` are the raw PARAM5/PARAM6 integers, exactly as MAVProxy and ArduPilot treat them.
    ``param1..4`` and ``z`` are floats rounded to float32 (the wire type), so an item survives a
    wire round trip unchanged. Equality treats every NaN as equal to every other NaN (NaN means
    "unused" in MAVLink), so ``item == item`` holds for items with unused NaN params.
``item_from_message(msg) -> MissionItem``
    From ``MISSION_ITEM_INT`` or ``MISSION_ITEM``; raises :class:`MissionItemError` (with a
    ``result`` MAV_MISSION_RESULT) for a position that cannot be represented.
``item_to_message(item, target_system, target_component, *, legacy=False)``
    To ``MISSION_ITEM_INT`` (default) or ``MISSION_ITEM`` (``legacy=True``).
``validate_item(item, count, *, home_seq0=True) -> MAV_MISSION_RESULT | None``
    ``None`` when the item is acceptable as item ``item.seq`` of a plan with ``count`` items.
``check_item(...) -> ItemProblem | None``
    The same check with a human-readable reason (used for STATUSTEXT and plan-file errors).
``validate_mission(items, *, home_seq0=True) -> ItemProblem | None``
    Whole-plan checks that need every item: DO_JUMP loops that never navigate, fence polygons
    whose vertex runs disagree with their vertex count.
``plan_home_seq0(first, *, home_seq0=True) -> bool``
    Whether seq 0 of a mission plan whose seq 0 is ``first`` is its home, under the vehicle's
    convention ``home_seq0`` (below).
``mission_crc32(items) -> int``
    CRC32 over a canonical binary packing of the items (the PX4-style opaque mission id).
``position_deg(item) -> (lat_deg, lon_deg)``, ``make_item(...)`` helper constructor.

Home / seq 0 convention (ArduPilot)
-----------------------------------
For the MISSION plan type, seq 0 is the home position (ArduPilot, Mission Planner, MAVProxy
``.waypoints`` files, QGroundControl when talking to ArduPilot). It is stored and downloaded
verbatim (ground stations round-trip what they uploaded) but never executed; DO_JUMP targets
must be ≥ 1. ``home_seq0=False`` selects the PX4 convention (seq 0 is the first real item).
Fence and rally plans have no home item in either convention.

One exception, per plan (:func:`plan_home_seq0`): a NAV_WAYPOINT at seq 0 in a relative-altitude
frame (GLOBAL_RELATIVE_ALT, GLOBAL_RELATIVE_ALT_INT) is the plan's first real item. Every
station that knows the convention writes its home there in an absolute frame: QGroundControl's
planned home is MAV_FRAME_GLOBAL, Mission Planner's and MAVProxy's row 0 is frame 0, MAVSDK's
MissionRaw import adds a GLOBAL_INT home for ArduPilot. MAVSDK's Mission plugin does not know
it: it writes its first waypoint at seq 0 in a relative-altitude frame (GLOBAL_RELATIVE_ALT in
MAVSDK 4), and ArduPilot, taking that as home, never sails it. Here it is sailed.

Validation rules (what each result means here)
----------------------------------------------
- ``MAV_MISSION_UNSUPPORTED``: a command that is not in :data:`SUPPORTED_COMMANDS` for the item's
  mission type (e.g. NAV_TAKEOFF, or a fence vertex in the MISSION plan); unknown mission type.
- ``MAV_MISSION_UNSUPPORTED_FRAME``: frame other than GLOBAL(0), GLOBAL_RELATIVE_ALT(3),
  GLOBAL_INT(5), GLOBAL_RELATIVE_ALT_INT(6); MISSION(2) only for commands without a position.
- ``MAV_MISSION_INVALID_PARAM5_X`` / ``_PARAM6_Y``: |lat| > 90°, |lon| > 180° (or NaN/inf in a
  legacy float item) for a command that needs a position.
- ``MAV_MISSION_INVALID_PARAM1..4`` / ``_PARAM7``: ±inf anywhere; NaN or out-of-range values in
  a param the command uses (negative hold/loiter/delay time, negative speed other than the
  -1/-2 markers, a DO_JUMP to a missing item, ...). NaN in an unused param is accepted, as the
  MAVLink spec says; NaN in a param that has a default (acceptance radius, loiter radius) means
  "use the default".
- ``MAV_MISSION_INVALID``: ``current`` or ``autocontinue`` not 0/1.
- ``MAV_MISSION_INVALID_SEQUENCE``: ``item.seq`` ≥ ``count``.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

# --- Constants ---------------------------------------------------------------------------------

MISSION_TYPES: tuple[int, ...] = (
    mavlink2.MAV_MISSION_TYPE_MISSION,
    mavlink2.MAV_MISSION_TYPE_FENCE,
    mavlink2.MAV_MISSION_TYPE_RALLY,
)
MISSION_TYPE_NAMES: dict[int, str] = {
    mavlink2.MAV_MISSION_TYPE_MISSION: "mission",
    mavlink2.MAV_MISSION_TYPE_FENCE: "fence",
    mavlink2.MAV_MISSION_TYPE_RALLY: "rally",
}

GLOBAL_FRAMES: frozenset[int] = frozenset(
    {
        mavlink2.MAV_FRAME_GLOBAL,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink2.MAV_FRAME_GLOBAL_INT,
        mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    }
)
#: Frames accepted for commands that carry no position.
NO_POSITION_FRAMES: frozenset[int] = GLOBAL_FRAMES | {mavlink2.MAV_FRAME_MISSION}

NAV_COMMANDS: frozenset[int] = frozenset(
    {
        mavlink2.MAV_CMD_NAV_WAYPOINT,
        mavlink2.MAV_CMD_NAV_LOITER_UNLIM,
        mavlink2.MAV_CMD_NAV_LOITER_TIME,
        mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    }
)

#: Longest time accepted for a hold, loiter or delay (one day): longer is surely a typo.
MAX_DURATION_S = 86_400.0
#: Largest acceptance/loiter radius accepted.
MAX_RADIUS_M = 10_000.0
#: Largest fence circle radius accepted.
MAX_FENCE_RADIUS_M = 1_000_000.0
#: Largest DO_CHANGE_SPEED speed accepted (the vehicle clamps to its own limit).
MAX_SPEED_M_S = 100.0

_F32 = struct.Struct("<f")
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


class MissionItemError(ValueError):
    """A message cannot become a :class:`MissionItem`; ``result`` is the MAV_MISSION_RESULT."""

    def __init__(self, result: int, reason: str) -> None:
        super().__init__(reason)
        self.result = result
        self.reason = reason


@dataclass(frozen=True, slots=True)
class ItemProblem:
    """Why an item or plan was rejected."""

    result: int  # MAV_MISSION_RESULT
    seq: int  # the offending item
    reason: str  # human-readable, names the field and what is allowed


def f32(value: float) -> float:
    """Round ``value`` to the nearest float32 (the MAVLink wire type), keeping NaN/inf."""
    v = float(value)
    if math.isnan(v):
        return math.nan
    try:
        return _F32.unpack(_F32.pack(v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


def _float_key(v: float) -> bytes:
    # Bit pattern as identity, with one canonical NaN: NaN means "unused" whatever its payload.
    return b"nan!" if math.isnan(v) else _F32.pack(v)


@dataclass(frozen=True, slots=True, eq=False)
class MissionItem:
    """One mission / fence / rally item, as stored and as sent on the wire.

    Parameters
    ----------
    seq : int
        Position in its plan, 0-based (0..65535).
    frame : int
        MAV_FRAME as received (kept so that download returns what upload sent).
    command : int
        MAV_CMD.
    current, autocontinue : int
        MAVLink flags (0/1), stored verbatim.
    param1, param2, param3, param4 : float
        Command parameters (float32 values, NaN = unused).
    x, y : int
        Latitude/longitude in degrees × 1e7 for commands with a position; raw PARAM5/6 otherwise.
    z : float
        Altitude in metres (ignored by the boat, kept for the round trip).
    mission_type : int
        MAV_MISSION_TYPE (0 mission, 1 fence, 2 rally).
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("seq", 0, 65535),
            ("frame", 0, 255),
            ("command", 0, 65535),
            ("current", 0, 255),
            ("autocontinue", 0, 255),
            ("x", _INT32_MIN, _INT32_MAX),
            ("y", _INT32_MIN, _INT32_MAX),
            ("mission_type", 0, 255),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise TypeError(f"MissionItem.{name} must be an int, got {type(v).__name__} {v!r}")
            if not lo <= v <= hi:
                raise ValueError(f"MissionItem.{name}={v} is outside the wire range [{lo}, {hi}]")
        for name in ("param1", "param2", "param3", "param4", "z"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise TypeError(f"MissionItem.{name} must be a float, got {type(v).__name__}")
            object.__setattr__(self, name, f32(v))

    def _key(self) -> tuple:
        return (
            self.seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            _float_key(self.param1),
            _float_key(self.param2),
            _float_key(self.param3),
            _float_key(self.param4),
            self.x,
            self.y,
            _float_key(self.z),
            self.mission_type,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def replace(self, **changes: object) -> MissionItem:
        """A copy with some fields changed (re-validated)."""
        fields = {name: getattr(self, name) for name in _FIELDS}
        fields.update(changes)
        return MissionItem(**fields)  # type: ignore[arg-type]

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)


_FIELDS = (
    "seq",
    "frame",
    "command",
    "current",
    "autocontinue",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "mission_type",
)


# --- Command table -----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Param:
    """How a command uses one float param."""

    used: bool = False
    lo: float = -math.inf
    hi: float = math.inf
    nan_ok: bool = False  # NaN means "default" (only for used params)
    integer: bool = False
    special: tuple[float, ...] = ()  # values allowed besides [lo, hi] (e.g. -1 / -2 markers)
    what: str = ""

    def allowed(self) -> str:
        rng = f"[{self.lo:g}, {self.hi:g}]"
        parts = [("an integer in " if self.integer else "a number in ") + rng]
        if self.special:
            parts.append("or " + " or ".join(f"{s:g}" for s in self.special))
        if self.nan_ok:
            parts.append("or NaN (default)")
        return " ".join(parts)


_UNUSED = _Param()


@dataclass(frozen=True, slots=True)
class _Command:
    name: str
    mission_type: int
    position: str  # "required" | "none" | "param1==0" (DO_SET_HOME)
    params: tuple[_Param, _Param, _Param, _Param]


def _cmd(name: str, mtype: int, position: str, *params: _Param) -> _Command:
    p = list(params) + [_UNUSED] * (4 - len(params))
    return _Command(name, mtype, position, (p[0], p[1], p[2], p[3]))


_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
_FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
_RALLY = mavlink2.MAV_MISSION_TYPE_RALLY

_RADIUS = _Param(True, -MAX_RADIUS_M, MAX_RADIUS_M, nan_ok=True, what="loiter radius (m)")

#: The commands the boat can execute, by MAV_CMD id.
SUPPORTED_COMMANDS: dict[int, _Command] = {
    mavlink2.MAV_CMD_NAV_WAYPOINT: _cmd(
        "NAV_WAYPOINT",
        _MISSION,
        "required",
        _Param(True, 0.0, MAX_DURATION_S, what="hold time (s)"),
        _Param(True, 0.0, MAX_RADIUS_M, nan_ok=True, what="acceptance radius (m)"),
    ),
    mavlink2.MAV_CMD_NAV_LOITER_UNLIM: _cmd(
        "NAV_LOITER_UNLIM", _MISSION, "required", _UNUSED, _UNUSED, _RADIUS
    ),
    mavlink2.MAV_CMD_NAV_LOITER_TIME: _cmd(
        "NAV_LOITER_TIME",
        _MISSION,
        "required",
        _Param(True, 0.0, MAX_DURATION_S, what="loiter time (s)"),
        _UNUSED,
        _RADIUS,
    ),
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: _cmd("NAV_RETURN_TO_LAUNCH", _MISSION, "none"),
    mavlink2.MAV_CMD_DO_CHANGE_SPEED: _cmd(
        "DO_CHANGE_SPEED",
        _MISSION,
        "none",
        # SPEED_TYPE: 0 airspeed (speed through water for a boat), 1 ground speed.
        _Param(True, 0.0, 1.0, integer=True, what="speed type (SPEED_TYPE)"),
        _Param(True, 0.0, MAX_SPEED_M_S, special=(-1.0, -2.0), what="speed (m/s)"),
    ),
    mavlink2.MAV_CMD_DO_JUMP: _cmd(
        "DO_JUMP",
        _MISSION,
        "none",
        _Param(True, 0.0, 65535.0, integer=True, what="target sequence number"),
        _Param(True, -1.0, 65535.0, integer=True, what="repeat count (-1 = forever)"),
    ),
    mavlink2.MAV_CMD_DO_SET_HOME: _cmd(
        "DO_SET_HOME",
        _MISSION,
        "param1==0",
        _Param(True, 0.0, 1.0, integer=True, what="use current location (1) or given one (0)"),
    ),
    mavlink2.MAV_CMD_CONDITION_DELAY: _cmd(
        "CONDITION_DELAY",
        _MISSION,
        "none",
        _Param(True, 0.0, MAX_DURATION_S, what="delay (s)"),
    ),
    mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: _cmd(
        "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
        _FENCE,
        "required",
        _Param(True, 3.0, 65535.0, integer=True, what="polygon vertex count"),
        _Param(True, 0.0, 255.0, integer=True, what="inclusion group"),
    ),
    mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: _cmd(
        "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
        _FENCE,
        "required",
        _Param(True, 3.0, 65535.0, integer=True, what="polygon vertex count"),
    ),
    mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: _cmd(
        "NAV_FENCE_CIRCLE_INCLUSION",
        _FENCE,
        "required",
        _Param(True, 0.0, MAX_FENCE_RADIUS_M, what="radius (m, > 0)"),
        _Param(True, 0.0, 255.0, integer=True, what="inclusion group"),
    ),
    mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: _cmd(
        "NAV_FENCE_CIRCLE_EXCLUSION",
        _FENCE,
        "required",
        _Param(True, 0.0, MAX_FENCE_RADIUS_M, what="radius (m, > 0)"),
    ),
    mavlink2.MAV_CMD_NAV_RALLY_POINT: _cmd("NAV_RALLY_POINT", _RALLY, "required"),
}

_POLYGON_COMMANDS = frozenset(
    {
        mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    }
)
_CIRCLE_COMMANDS = frozenset(
    {mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION}
)
_PARAM_RESULTS = (
    mavlink2.MAV_MISSION_INVALID_PARAM1,
    mavlink2.MAV_MISSION_INVALID_PARAM2,
    mavlink2.MAV_MISSION_INVALID_PARAM3,
    mavlink2.MAV_MISSION_INVALID_PARAM4,
)


def command_name(command: int) -> str:
    """``"NAV_WAYPOINT"`` for 16; pymavlink's name for other known ids; the number otherwise."""
    if command in SUPPORTED_COMMANDS:
        return SUPPORTED_COMMANDS[command].name
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else str(command)


def result_name(result: int) -> str:
    """``"MAV_MISSION_INVALID_PARAM1"`` for 6."""
    entry = mavlink2.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else str(result)


def supported_commands_text(mission_type: int) -> str:
    """``"16 (NAV_WAYPOINT), 17 (...)"``: the commands allowed in a plan type, for errors."""
    return ", ".join(
        f"{cid} ({c.name})"
        for cid, c in SUPPORTED_COMMANDS.items()
        if c.mission_type == mission_type
    )


def has_position(command: int, param1: float = 0.0) -> bool:
    """True when ``command`` (with this param1) carries a lat/lon in x/y."""
    spec = SUPPORTED_COMMANDS.get(command)
    if spec is None:
        entry = mavlink2.enums["MAV_CMD"].get(command)
        return bool(getattr(entry, "has_location", False))
    if spec.position == "param1==0":
        return not (param1 == 1.0)
    return spec.position == "required"


# --- Conversion --------------------------------------------------------------------------------


def _deg_to_e7(value: float, command: int, axis: str) -> int:
    """Float degrees (legacy MISSION_ITEM) → int degrees × 1e7."""
    v = float(value)
    result = (
        mavlink2.MAV_MISSION_INVALID_PARAM5_X
        if axis == "x"
        else mavlink2.MAV_MISSION_INVALID_PARAM6_Y
    )
    limit = 90.0 if axis == "x" else 180.0
    if not math.isfinite(v) or abs(v) > limit:
        raise MissionItemError(
            result,
            f"{command_name(command)} {'latitude' if axis == 'x' else 'longitude'} {v!r} deg is "
            f"not a finite value in [-{limit:g}, {limit:g}]",
        )
    return round(v * 1e7)


def _raw_to_int(value: float) -> int:
    """Unused/raw float PARAM5/6 → int, as MAVProxy does (int()); unrepresentable → 0."""
    v = float(value)
    if not math.isfinite(v) or not _INT32_MIN <= v <= _INT32_MAX:
        return 0  # the param is unused by this command; NaN there means "unused"
    return int(v)


def item_from_message(msg: object) -> MissionItem:
    """Build a :class:`MissionItem` from a ``MISSION_ITEM_INT`` or legacy ``MISSION_ITEM``.

    Raises
    ------
    MissionItemError
        For a legacy float item whose position is NaN/inf or beyond ±90°/±180° (result
        INVALID_PARAM5_X / INVALID_PARAM6_Y).
    TypeError
        If ``msg`` is neither message type.
    """
    mtype = msg.get_type()  # type: ignore[attr-defined]
    m = msg
    common = dict(
        seq=int(m.seq),  # type: ignore[attr-defined]
        frame=int(m.frame),  # type: ignore[attr-defined]
        command=int(m.command),  # type: ignore[attr-defined]
        current=int(m.current),  # type: ignore[attr-defined]
        autocontinue=int(m.autocontinue),  # type: ignore[attr-defined]
        param1=float(m.param1),  # type: ignore[attr-defined]
        param2=float(m.param2),  # type: ignore[attr-defined]
        param3=float(m.param3),  # type: ignore[attr-defined]
        param4=float(m.param4),  # type: ignore[attr-defined]
        z=float(m.z),  # type: ignore[attr-defined]
        mission_type=int(getattr(m, "mission_type", 0) or 0),
    )
    if mtype == "MISSION_ITEM_INT":
        x, y = int(m.x), int(m.y)  # type: ignore[attr-defined]
    elif mtype == "MISSION_ITEM":
        if has_position(common["command"], f32(common["param1"])):
            x = _deg_to_e7(m.x, common["command"], "x")  # type: ignore[attr-defined]
            y = _deg_to_e7(m.y, common["command"], "y")  # type: ignore[attr-defined]
        else:
            x, y = _raw_to_int(m.x), _raw_to_int(m.y)  # type: ignore[attr-defined]
    else:
        raise TypeError(f"expected MISSION_ITEM_INT or MISSION_ITEM, got {mtype}")
    return MissionItem(x=x, y=y, **common)  # type: ignore[arg-type]


def item_to_message(
    item: MissionItem, target_system: int, target_component: int, *, legacy: bool = False
) -> mavlink2.MAVLink_message:
    """``MISSION_ITEM_INT`` (or ``MISSION_ITEM`` with ``legacy=True``) for ``item``."""
    if legacy:
        if has_position(item.command, item.param1):
            x, y = item.x / 1e7, item.y / 1e7
        else:
            x, y = float(item.x), float(item.y)
        return mavlink2.MAVLink_mission_item_message(
            target_system, target_component, item.seq, item.frame, item.command, item.current,
            item.autocontinue, item.param1, item.param2, item.param3, item.param4, x, y, item.z,
            item.mission_type,
        )  # fmt: skip
    return mavlink2.MAVLink_mission_item_int_message(
        target_system, target_component, item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y,
        item.z, item.mission_type,
    )  # fmt: skip


def make_item(
    seq: int,
    command: int,
    *,
    lat_deg: float | None = None,
    lon_deg: float | None = None,
    z_m: float = 0.0,
    params: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    frame: int | None = None,
    mission_type: int = mavlink2.MAV_MISSION_TYPE_MISSION,
    current: int = 0,
    autocontinue: int = 1,
) -> MissionItem:
    """Convenience constructor taking degrees; frame defaults to GLOBAL_RELATIVE_ALT for items
    with a position and MISSION for the others."""
    if len(params) > 4:
        raise ValueError(f"params has {len(params)} values; at most 4 (param1..param4) allowed")
    p = [float(v) for v in params] + [0.0] * (4 - len(params))
    if (lat_deg is None) != (lon_deg is None):
        raise ValueError("give both lat_deg and lon_deg or neither")
    x = 0 if lat_deg is None else round(float(lat_deg) * 1e7)
    y = 0 if lon_deg is None else round(float(lon_deg) * 1e7)
    if frame is None:
        frame = (
            mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
            if lat_deg is not None
            else mavlink2.MAV_FRAME_MISSION
        )
    return MissionItem(
        seq=seq, frame=frame, command=command, current=current, autocontinue=autocontinue,
        param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z_m,
        mission_type=mission_type,
    )  # fmt: skip


def position_deg(item: MissionItem) -> tuple[float, float]:
    """(lat_deg, lon_deg) of an item with a position."""
    return item.x / 1e7, item.y / 1e7


# --- Validation --------------------------------------------------------------------------------


def _check_param(spec: _Param, value: float, index: int, item: MissionItem) -> ItemProblem | None:
    result = _PARAM_RESULTS[index]
    label = f"{command_name(item.command)} param{index + 1}"
    if math.isinf(value):
        return ItemProblem(result, item.seq, f"{label} is {value}; infinite values are not allowed")
    if not spec.used:
        return None  # any finite value or NaN ("unused") is fine
    if math.isnan(value):
        if spec.nan_ok:
            return None
        return ItemProblem(
            result, item.seq, f"{label} ({spec.what}) is NaN; allowed: {spec.allowed()}"
        )
    if value in spec.special:
        return None
    if not spec.lo <= value <= spec.hi or (spec.integer and value != math.floor(value)):
        return ItemProblem(
            result, item.seq, f"{label} ({spec.what}) = {value:g}; allowed: {spec.allowed()}"
        )
    return None


def check_item(item: MissionItem, count: int, *, home_seq0: bool = True) -> ItemProblem | None:
    """Check one item as item ``item.seq`` of a plan of ``count`` items.

    ``home_seq0``: whether *this plan's* seq 0 is its home (:func:`plan_home_seq0` of its seq 0;
    :func:`validate_mission` works it out itself).

    Returns
    -------
    ItemProblem | None
        ``None`` if acceptable, else the MAV_MISSION_RESULT, the seq and a reason that names the
        field and what is allowed.
    """
    seq = item.seq
    if item.mission_type not in MISSION_TYPES:
        return ItemProblem(
            mavlink2.MAV_MISSION_UNSUPPORTED,
            seq,
            f"mission_type {item.mission_type} not supported; allowed: 0 mission, 1 fence, 2 rally",
        )
    if seq >= count:
        return ItemProblem(
            mavlink2.MAV_MISSION_INVALID_SEQUENCE, seq, f"seq {seq} is beyond the count {count}"
        )
    spec = SUPPORTED_COMMANDS.get(item.command)
    if spec is None or spec.mission_type != item.mission_type:
        return ItemProblem(
            mavlink2.MAV_MISSION_UNSUPPORTED,
            seq,
            f"command {item.command} ({command_name(item.command)}) is not supported in a "
            f"{MISSION_TYPE_NAMES[item.mission_type]} plan; supported: "
            f"{supported_commands_text(item.mission_type)}",
        )
    if item.current not in (0, 1) or item.autocontinue not in (0, 1):
        return ItemProblem(
            mavlink2.MAV_MISSION_INVALID,
            seq,
            f"current={item.current}, autocontinue={item.autocontinue}; both must be 0 or 1",
        )
    for i, (pspec, value) in enumerate(zip(spec.params, item.params, strict=True)):
        problem = _check_param(pspec, value, i, item)
        if problem is not None:
            return problem
    if math.isinf(item.z):
        return ItemProblem(
            mavlink2.MAV_MISSION_INVALID_PARAM7,
            seq,
            f"{spec.name} altitude (param7) is {item.z}; infinite values are not allowed",
        )
    positioned = has_position(item.command, item.param1)
    allowed_frames = GLOBAL_FRAMES if positioned else NO_POSITION_FRAMES
    if item.frame not in allowed_frames:
        return ItemProblem(
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
            seq,
            f"{spec.name} frame {item.frame} not supported; allowed: "
            + ", ".join(str(f) for f in sorted(allowed_frames)),
        )
    if positioned:
        if not -900_000_000 <= item.x <= 900_000_000:
            return ItemProblem(
                mavlink2.MAV_MISSION_INVALID_PARAM5_X,
                seq,
                f"{spec.name} latitude {item.x / 1e7:g} deg outside [-90, 90]",
            )
        if not -1_800_000_000 <= item.y <= 1_800_000_000:
            return ItemProblem(
                mavlink2.MAV_MISSION_INVALID_PARAM6_Y,
                seq,
                f"{spec.name} longitude {item.y / 1e7:g} deg outside [-180, 180]",
            )
    if item.command == mavlink2.MAV_CMD_DO_JUMP:
        target = int(item.param1)
        first = 1 if home_seq0 else 0
        if not first <= target < count or target == seq:
            return ItemProblem(
                mavlink2.MAV_MISSION_INVALID_PARAM1,
                seq,
                f"DO_JUMP target {target} does not exist; allowed: {first}..{count - 1} "
                f"except the jump itself ({seq})",
            )
    if item.command in _CIRCLE_COMMANDS and not item.param1 > 0.0:
        return ItemProblem(
            mavlink2.MAV_MISSION_INVALID_PARAM1, seq, f"{spec.name} radius must be > 0 m"
        )
    return None


_RELATIVE_ALT_FRAMES = frozenset(
    {mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)


def plan_home_seq0(first: MissionItem | None, *, home_seq0: bool = True) -> bool:
    """Whether seq 0 of a mission plan is its home (stored, never executed).

    ``first`` is the plan's seq-0 item (``None``: an empty plan); ``home_seq0`` the vehicle's
    convention (ArduPilot's, ``True``, or PX4's). Under ArduPilot's convention seq 0 is home
    except when it is a NAV_WAYPOINT in a relative-altitude frame: what MAVSDK's Mission plugin
    sends as its first waypoint, and no station as a home (see the module doc). Fence and
    rally plans never have a home item.
    """
    if not home_seq0:
        return False
    if first is None:
        return True
    if first.mission_type != _MISSION:
        return False
    return not (first.command == mavlink2.MAV_CMD_NAV_WAYPOINT
                and first.frame in _RELATIVE_ALT_FRAMES)


def validate_item(item: MissionItem, count: int, *, home_seq0: bool = True) -> int | None:
    """MAV_MISSION_RESULT for an unacceptable item, ``None`` when it is fine (see module doc)."""
    problem = check_item(item, count, home_seq0=home_seq0)
    return None if problem is None else problem.result


def _jump_successor(items: Sequence[MissionItem], i: int) -> int:
    """Where execution eventually goes from non-nav item i (finite jumps fall through)."""
    item = items[i]
    if item.command == mavlink2.MAV_CMD_DO_JUMP and int(item.param2) == -1:
        return int(item.param1)
    return i + 1


def validate_mission(items: Sequence[MissionItem], *, home_seq0: bool = True) -> ItemProblem | None:
    """Whole-plan checks (run after every item passed :func:`check_item`).

    ``home_seq0`` is the vehicle's convention; whether this plan's seq 0 is home follows from it
    and the plan's seq 0 (:func:`plan_home_seq0`).

    - seq numbers are 0..n-1 in order and one mission type throughout (INVALID_SEQUENCE);
    - every item passes :func:`check_item` with ``count=len(items)``;
    - mission: no loop of DO_/CONDITION_ items closed by a forever DO_JUMP (``repeat -1``) without
      a navigation command in it — it would spin forever without moving (INVALID_PARAM1 at the
      jump); finite jumps always fall through eventually and are fine;
    - fence: each polygon is a run of consecutive vertices of one command whose length equals the
      vertex count in param1 and whose inclusion group (param2) is the same (INVALID_PARAM1/2).
    """
    n = len(items)
    if n == 0:
        return None
    mtype = items[0].mission_type
    home_seq0 = plan_home_seq0(items[0], home_seq0=home_seq0)
    for i, item in enumerate(items):
        if item.seq != i or item.mission_type != mtype:
            return ItemProblem(
                mavlink2.MAV_MISSION_INVALID_SEQUENCE,
                item.seq,
                f"item {i} has seq {item.seq} / mission_type {item.mission_type}; expected seq {i}"
                f" and mission_type {mtype}",
            )
        problem = check_item(item, n, home_seq0=home_seq0)
        if problem is not None:
            return problem
    if mtype == _MISSION:
        # Deterministic "eventual successor" graph over non-nav items; a cycle = endless spin.
        state = [0] * n  # 0 unvisited, 1 on current path, 2 done
        for start in range(n):
            path: list[int] = []
            i = start
            while 0 <= i < n and state[i] == 0 and items[i].command not in NAV_COMMANDS:
                state[i] = 1
                path.append(i)
                i = _jump_successor(items, i)
            if 0 <= i < n and state[i] == 1:
                jumps = [
                    j for j in path[path.index(i) :] if items[j].command == mavlink2.MAV_CMD_DO_JUMP
                ]
                seq = jumps[0] if jumps else i
                return ItemProblem(
                    mavlink2.MAV_MISSION_INVALID_PARAM1,
                    seq,
                    f"DO_JUMP at {seq} repeats forever over items without a navigation command "
                    f"({path[path.index(i)]}..): the boat would never move on",
                )
            for j in path:
                state[j] = 2
    elif mtype == _FENCE:
        i = 0
        while i < n:
            item = items[i]
            if item.command in _POLYGON_COMMANDS:
                want = int(item.param1)
                run = items[i : i + want]
                for k, v in enumerate(run):
                    if v.command != item.command or int(v.param1) != want:
                        return ItemProblem(
                            mavlink2.MAV_MISSION_INVALID_PARAM1,
                            v.seq,
                            f"polygon starting at {i} declares {want} vertices but item {v.seq} "
                            f"(vertex {k + 1}) is not one of them",
                        )
                    if _float_key(v.param2) != _float_key(item.param2):
                        return ItemProblem(
                            mavlink2.MAV_MISSION_INVALID_PARAM2,
                            v.seq,
                            f"polygon starting at {i}: all vertices must share inclusion group "
                            f"{item.param2:g}",
                        )
                if len(run) < want:
                    return ItemProblem(
                        mavlink2.MAV_MISSION_INVALID_PARAM1,
                        item.seq,
                        f"polygon starting at {i} declares {want} vertices but the plan ends "
                        f"after {len(run)}",
                    )
                i += want
            else:
                i += 1
    return None


# --- Checksum ----------------------------------------------------------------------------------

_PACK = struct.Struct("<HBHBBffffiifB")
_CANONICAL_NAN = struct.unpack("<f", b"\x00\x00\xc0\x7f")[0]


def _canon(v: float) -> float:
    return _CANONICAL_NAN if math.isnan(v) else v


def pack_item(item: MissionItem) -> bytes:
    """Canonical little-endian binary packing (NaN canonicalised) used for checksums."""
    return _PACK.pack(
        item.seq, item.frame, item.command, item.current, item.autocontinue,
        _canon(item.param1), _canon(item.param2), _canon(item.param3), _canon(item.param4),
        item.x, item.y, _canon(item.z), item.mission_type,
    )  # fmt: skip


def mission_crc32(items: Iterable[MissionItem]) -> int:
    """CRC32 of the canonical packing of ``items`` (0 for an empty plan)."""
    crc = 0
    for item in items:
        crc = zlib.crc32(pack_item(item), crc)
    return crc

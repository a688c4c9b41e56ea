"""Plan files: QGroundControl ``.plan`` JSON and the ``QGC WPL 110`` text format.

Public API (stable)
-------------------
``MissionPlan(mission=(), fence=(), rally=(), cruise_speed_m_s=None, hover_speed_m_s=None)``
    The three plan types as :class:`~mission.items.MissionItem` tuples ready to upload or store.
``parse_plan(text, source) / load_plan(path) -> MissionPlan``,
``dump_plan(plan, *, home=None) -> str / save_plan(path, plan)``
    QGC ``.plan`` (fileType "Plan", version 1; mission version 2; geoFence version 2; rallyPoints
    version 2), as documented in the QGC developer guide "Plan File Format".
``parse_waypoints(text, source) / load_waypoints(path) -> tuple[MissionItem, ...]``,
``dump_waypoints(items) -> str / save_waypoints(path, items)``
    ``QGC WPL 110`` (MAVProxy, Mission Planner): one tab-separated line per item,
    ``INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z AUTOCONTINUE``; line 0 is home.
``load_plan_file(path) -> MissionPlan``: either format, by content.
``PlanFileError(ValueError)``: every parse error names the file, the line or JSON field, what
was found and what is allowed.

Conventions
-----------
- The mission keeps the ArduPilot layout: seq 0 = home. In ``.plan`` home is
  ``mission.plannedHomePosition`` and SimpleItems become seq 1…n; in ``.waypoints`` it is line 0.
  An empty ``items`` list imports as an empty mission (the planned home alone is not a mission);
  ``.plan`` keeps home only as a position, so a seq-0 item's other fields are not preserved.
  A mission whose seq 0 is its first waypoint (a NAV_WAYPOINT in a relative-altitude frame,
  MAVSDK's layout: :func:`mission.items.plan_home_seq0`) is exported with every item a
  SimpleItem, seq k as ``doJumpId`` k + 1, and ``home`` (else that first waypoint's position)
  as ``plannedHomePosition``: it imports in the ArduPilot layout, the same items one seq later,
  none lost.
- ``.plan`` DO_JUMP param1 is the target's ``doJumpId`` (QGC's rule); on import it is mapped to
  the target's seq, on export ``doJumpId`` = seq so the two agree.
- QGC geofence polygons/circles become NAV_FENCE_POLYGON_VERTEX_* (param1 = vertex count) and
  NAV_FENCE_CIRCLE_* (param1 = radius) items in MAV_FRAME_GLOBAL, rally points
  NAV_RALLY_POINT in MAV_FRAME_GLOBAL_RELATIVE_ALT — what QGC uploads.
- Parsing is strict: unknown keys, ComplexItems (survey, corridor and structure scans: QGC
  expands those only when uploading), wrong types and every item that
  :func:`mission.items.check_item` / :func:`mission.items.validate_mission` rejects are errors.
- Floats are written with the fewest digits that give back the same float32, lat/lon with the
  7 decimals of the int 1e7 storage, so export → import returns the same items.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from mission.items import (
    MissionItem,
    MissionItemError,
    check_item,
    f32,
    has_position,
    item_from_message,
    plan_home_seq0,
    result_name,
    validate_mission,
)
from mission.storage import atomic_write_bytes

_MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
_FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
_RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
_POLY_IN = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
_POLY_OUT = mavlink2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
_CIRC_IN = mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
_CIRC_OUT = mavlink2.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION

WPL_HEADER = "QGC WPL 110"
WPL_COLUMNS = "INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 X Y Z AUTOCONTINUE"


class PlanFileError(ValueError):
    """A plan file that cannot be used; the message names file, line/field and what is allowed."""


@dataclass(frozen=True, slots=True)
class MissionPlan:
    """Mission (seq 0 = home), fence and rally items, plus QGC's planning speeds."""

    mission: tuple[MissionItem, ...] = ()
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()
    cruise_speed_m_s: float | None = None  # QGC mission.cruiseSpeed (planning only)
    hover_speed_m_s: float | None = None  # QGC mission.hoverSpeed (planning only)

    def by_type(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The items of a MAV_MISSION_TYPE."""
        return {_MISSION: self.mission, _FENCE: self.fence, _RALLY: self.rally}[mission_type]


# --- shared helpers ----------------------------------------------------------------------------


def _short_float(v: float) -> float:
    """The float with the fewest significant digits that rounds to the same float32 as ``v``."""
    if not math.isfinite(v):
        return v
    target = f32(v)
    for digits in range(1, 10):
        cand = float(f"{target:.{digits}g}")
        if f32(cand) == target:
            return cand
    return target


def _fmt_float(v: float) -> str:
    return "nan" if math.isnan(v) else repr(_short_float(v))


def _check_plan(items: Sequence[MissionItem], where_of, source: str) -> None:
    """Run item and whole-plan validation; raise PlanFileError naming the offending entry."""
    for it in items:
        problem = check_item(it, len(items))
        if problem is not None:
            raise PlanFileError(
                f"{source}: {where_of(it.seq)}: {problem.reason} ({result_name(problem.result)})"
            )
    problem = validate_mission(items)
    if problem is not None:
        raise PlanFileError(
            f"{source}: {where_of(problem.seq)}: {problem.reason} ({result_name(problem.result)})"
        )


# --- QGC .plan ---------------------------------------------------------------------------------

_TOP_KEYS = {"fileType", "geoFence", "groundStation", "mission", "rallyPoints", "version"}
_MISSION_KEYS = {
    "cruiseSpeed",
    "firmwareType",
    "globalPlanAltitudeMode",
    "hoverSpeed",
    "items",
    "plannedHomePosition",
    "vehicleType",
    "version",
}
_SIMPLE_KEYS_REQUIRED = {"autoContinue", "command", "frame", "params", "type"}
_SIMPLE_KEYS_OPTIONAL = {"doJumpId", "AMSLAltAboveTerrain", "Altitude", "AltitudeMode"}
_FENCE_KEYS = {"circles", "polygons", "version", "breachReturn"}
_RALLY_KEYS = {"points", "version"}


class _Json:
    """Typed accessors that raise PlanFileError naming the JSON path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, msg: str) -> PlanFileError:
        return PlanFileError(f"{self.source}: {path}: {msg}")

    def obj(self, v: object, path: str, required: set[str], optional: set[str] = frozenset()):
        if not isinstance(v, dict):
            raise self.fail(path, f"expected an object, got {type(v).__name__}")
        missing = sorted(required - set(v))
        if missing:
            raise self.fail(path, f"missing key(s) {missing}; required: {sorted(required)}")
        unknown = sorted(set(v) - required - optional)
        if unknown:
            raise self.fail(
                path, f"unknown key(s) {unknown}; allowed: {sorted(required | optional)}"
            )
        return v

    def num(self, v: object, path: str, *, null_ok: bool = False) -> float:
        if v is None and null_ok:
            return math.nan
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(path, f"expected a number{' or null' if null_ok else ''}, got {v!r}")
        return float(v)

    def integer(self, v: object, path: str, lo: int, hi: int) -> int:
        f = self.num(v, path)
        if f != math.floor(f) or not lo <= f <= hi:
            raise self.fail(path, f"expected an integer in [{lo}, {hi}], got {v!r}")
        return int(f)

    def lst(self, v: object, path: str, length: int | None = None) -> list:
        if not isinstance(v, list):
            raise self.fail(path, f"expected a list, got {type(v).__name__}")
        if length is not None and len(v) != length:
            raise self.fail(path, f"expected {length} values, got {len(v)}")
        return v

    def latlon(self, lat: object, lon: object, path: str) -> tuple[int, int]:
        la, lo = self.num(lat, f"{path}[0]"), self.num(lon, f"{path}[1]")
        if not (math.isfinite(la) and -90.0 <= la <= 90.0):
            raise self.fail(f"{path}[0]", f"latitude {la!r} outside [-90, 90] deg")
        if not (math.isfinite(lo) and -180.0 <= lo <= 180.0):
            raise self.fail(f"{path}[1]", f"longitude {lo!r} outside [-180, 180] deg")
        return round(la * 1e7), round(lo * 1e7)

    def version(self, d: dict, path: str, want: int) -> None:
        if d.get("version") != want:
            raise self.fail(
                f"{path}.version", f"{d.get('version')!r} not supported; allowed: {want}"
            )


def parse_plan(text: str, source: str = "<plan>") -> MissionPlan:
    """Parse QGroundControl ``.plan`` JSON text (see module doc). Raises :class:`PlanFileError`."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise PlanFileError(
            f"{source}: line {e.lineno} column {e.colno}: not valid JSON ({e.msg})"
        ) from e
    j = _Json(source)
    j.obj(doc, "(top level)", {"fileType", "version"}, _TOP_KEYS)
    if doc["fileType"] != "Plan":
        raise j.fail("fileType", f"{doc['fileType']!r}; a QGC plan file has 'Plan'")
    j.version(doc, "(top level)", 1)

    mission: list[MissionItem] = []
    cruise = hover = None
    if "mission" in doc:
        m = j.obj(
            doc["mission"], "mission", {"items", "plannedHomePosition", "version"}, _MISSION_KEYS
        )
        j.version(m, "mission", 2)
        if "cruiseSpeed" in m:
            cruise = j.num(m["cruiseSpeed"], "mission.cruiseSpeed")
        if "hoverSpeed" in m:
            hover = j.num(m["hoverSpeed"], "mission.hoverSpeed")
        mission = _parse_mission_items(j, m)
    fence = _parse_fence(j, doc["geoFence"]) if "geoFence" in doc else []
    rally = _parse_rally(j, doc["rallyPoints"]) if "rallyPoints" in doc else []

    def where_mission(seq: int) -> str:
        return "mission.plannedHomePosition" if seq == 0 else f"mission.items[{seq - 1}]"

    _check_plan(mission, where_mission, source)
    _check_plan(fence, lambda s: f"geoFence (fence item {s})", source)
    _check_plan(rally, lambda s: f"rallyPoints.points[{s}]", source)
    return MissionPlan(tuple(mission), tuple(fence), tuple(rally), cruise, hover)


def _parse_mission_items(j: _Json, m: dict) -> list[MissionItem]:
    raw_items = j.lst(m["items"], "mission.items")
    home = j.lst(m["plannedHomePosition"], "mission.plannedHomePosition", 3)
    hx, hy = j.latlon(home[0], home[1], "mission.plannedHomePosition")
    halt = j.num(home[2], "mission.plannedHomePosition[2]", null_ok=True)
    if not raw_items:
        return []
    items = [
        MissionItem(
            seq=0,
            frame=mavlink2.MAV_FRAME_GLOBAL,
            command=mavlink2.MAV_CMD_NAV_WAYPOINT,
            x=hx,
            y=hy,
            z=halt,
        )
    ]
    jump_ids: dict[int, int] = {}
    jumps: list[tuple[int, str]] = []
    for i, raw in enumerate(raw_items):
        path = f"mission.items[{i}]"
        if isinstance(raw, dict) and raw.get("type") == "ComplexItem":
            kind = raw.get("complexItemType", "?")
            raise j.fail(
                path,
                f"ComplexItem {kind!r} is not supported; only SimpleItem (let QGC convert "
                "surveys and scans to waypoints, or upload them from QGC directly)",
            )
        d = j.obj(raw, path, _SIMPLE_KEYS_REQUIRED, _SIMPLE_KEYS_OPTIONAL)
        if d["type"] != "SimpleItem":
            raise j.fail(f"{path}.type", f"{d['type']!r}; allowed: 'SimpleItem'")
        if not isinstance(d["autoContinue"], bool):
            raise j.fail(f"{path}.autoContinue", f"expected true/false, got {d['autoContinue']!r}")
        command = j.integer(d["command"], f"{path}.command", 0, 65535)
        frame = j.integer(d["frame"], f"{path}.frame", 0, 255)
        params = j.lst(d["params"], f"{path}.params", 7)
        p = [j.num(v, f"{path}.params[{k}]", null_ok=True) for k, v in enumerate(params)]
        seq = i + 1
        if has_position(command, f32(p[0])):
            x, y = j.latlon(params[4], params[5], f"{path}.params[4:6]")
        else:
            x, y = (
                0 if math.isnan(v) else j.integer(v, f"{path}.params[{k}]", -(2**31), 2**31 - 1)
                for k, v in ((4, p[4]), (5, p[5]))
            )
        jump_id = seq
        if "doJumpId" in d:
            jump_id = j.integer(d["doJumpId"], f"{path}.doJumpId", 0, 65535)
            if jump_id in jump_ids:
                raise j.fail(f"{path}.doJumpId", f"{jump_id} is used twice; each must be unique")
        jump_ids[jump_id] = seq
        if command == mavlink2.MAV_CMD_DO_JUMP:
            jumps.append((seq, f"{path}.params[0]"))
        try:
            items.append(
                MissionItem(
                    seq=seq,
                    frame=frame,
                    command=command,
                    current=0,
                    autocontinue=int(d["autoContinue"]),
                    param1=p[0],
                    param2=p[1],
                    param3=p[2],
                    param4=p[3],
                    x=x,
                    y=y,
                    z=p[6],
                )
            )
        except (TypeError, ValueError) as e:
            raise j.fail(path, str(e)) from e
    for seq, path in jumps:
        it = items[seq]
        target_id = it.param1
        if not math.isfinite(target_id) or int(target_id) not in jump_ids:
            raise j.fail(
                path,
                f"DO_JUMP target doJumpId {target_id:g} matches no item; "
                f"doJumpIds present: {sorted(jump_ids)}",
            )
        items[seq] = it.replace(param1=float(jump_ids[int(target_id)]))
    return items


def _parse_fence(j: _Json, g: object) -> list[MissionItem]:
    g = j.obj(g, "geoFence", {"version"}, _FENCE_KEYS)
    j.version(g, "geoFence", 2)
    if "breachReturn" in g:
        br = j.lst(g["breachReturn"], "geoFence.breachReturn", 3)
        vals = [j.num(v, f"geoFence.breachReturn[{k}]", null_ok=True) for k, v in enumerate(br)]
        if any(v != 0 and not math.isnan(v) for v in vals):
            raise j.fail(
                "geoFence.breachReturn",
                "a fence return point is not supported (allowed: absent or [0, 0, 0])",
            )
    items: list[MissionItem] = []
    for i, raw in enumerate(j.lst(g.get("polygons", []), "geoFence.polygons")):
        path = f"geoFence.polygons[{i}]"
        d = j.obj(raw, path, {"inclusion", "polygon"}, {"version"})
        if "version" in d:
            j.version(d, path, 1)
        if not isinstance(d["inclusion"], bool):
            raise j.fail(f"{path}.inclusion", f"expected true/false, got {d['inclusion']!r}")
        verts = j.lst(d["polygon"], f"{path}.polygon")
        if len(verts) < 3:
            raise j.fail(f"{path}.polygon", f"{len(verts)} vertices; a polygon needs at least 3")
        cmd = _POLY_IN if d["inclusion"] else _POLY_OUT
        for k, v in enumerate(verts):
            vv = j.lst(v, f"{path}.polygon[{k}]", 2)
            x, y = j.latlon(vv[0], vv[1], f"{path}.polygon[{k}]")
            items.append(
                MissionItem(
                    seq=len(items),
                    frame=mavlink2.MAV_FRAME_GLOBAL,
                    command=cmd,
                    param1=float(len(verts)),
                    x=x,
                    y=y,
                    mission_type=_FENCE,
                )
            )
    for i, raw in enumerate(j.lst(g.get("circles", []), "geoFence.circles")):
        path = f"geoFence.circles[{i}]"
        d = j.obj(raw, path, {"circle", "inclusion"}, {"version"})
        if "version" in d:
            j.version(d, path, 1)
        if not isinstance(d["inclusion"], bool):
            raise j.fail(f"{path}.inclusion", f"expected true/false, got {d['inclusion']!r}")
        c = j.obj(d["circle"], f"{path}.circle", {"center", "radius"})
        center = j.lst(c["center"], f"{path}.circle.center", 2)
        x, y = j.latlon(center[0], center[1], f"{path}.circle.center")
        radius = j.num(c["radius"], f"{path}.circle.radius")
        if not (math.isfinite(radius) and radius > 0):
            raise j.fail(f"{path}.circle.radius", f"{radius!r}; must be > 0 m")
        items.append(
            MissionItem(
                seq=len(items),
                frame=mavlink2.MAV_FRAME_GLOBAL,
                command=_CIRC_IN if d["inclusion"] else _CIRC_OUT,
                param1=radius,
                x=x,
                y=y,
                mission_type=_FENCE,
            )
        )
    return items


def _parse_rally(j: _Json, r: object) -> list[MissionItem]:
    r = j.obj(r, "rallyPoints", {"points", "version"}, _RALLY_KEYS)
    j.version(r, "rallyPoints", 2)
    items = []
    for i, raw in enumerate(j.lst(r["points"], "rallyPoints.points")):
        path = f"rallyPoints.points[{i}]"
        v = j.lst(raw, path, 3)
        x, y = j.latlon(v[0], v[1], path)
        z = j.num(v[2], f"{path}[2]")
        items.append(
            MissionItem(
                seq=i,
                frame=mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                command=mavlink2.MAV_CMD_NAV_RALLY_POINT,
                x=x,
                y=y,
                z=z,
                mission_type=_RALLY,
            )
        )
    return items


def _json_num(v: float) -> float | None:
    return None if math.isnan(v) else _short_float(v)


def dump_plan(plan: MissionPlan, *, home: tuple[float, float, float] | None = None) -> str:
    """QGC ``.plan`` JSON for ``plan``.

    Parameters
    ----------
    plan : MissionPlan
        Mission seq 0 is written as ``plannedHomePosition``; seq 1… as SimpleItems. When seq 0
        is not a home but the first waypoint (:func:`mission.items.plan_home_seq0`: MAVSDK's
        layout), every item is a SimpleItem, seq k with ``doJumpId`` k + 1 (DO_JUMP targets
        moved with them), so nothing is lost and the file imports in the ArduPilot layout.
    home : (lat_deg, lon_deg, alt_m), optional
        ``plannedHomePosition`` when the mission is empty (default (0, 0, 0)) or its seq 0 is a
        waypoint (default that waypoint's position); ignored when seq 0 is the home.

    Raises
    ------
    PlanFileError
        For content a ``.plan`` cannot hold: fence inclusion groups other than 0, fence vertices
        that do not form polygons, items of the wrong mission type.
    """
    for t, items in ((_MISSION, plan.mission), (_FENCE, plan.fence), (_RALLY, plan.rally)):
        for i, it in enumerate(items):
            if it.mission_type != t or it.seq != i:
                raise PlanFileError(
                    f"dump_plan: item {i} has seq {it.seq} / mission_type {it.mission_type}; "
                    f"expected seq {i} and mission_type {t}"
                )
    has_home = plan_home_seq0(plan.mission[0] if plan.mission else None)
    shift = 0 if has_home else 1  # the .plan's doJumpId of seq k is k + shift
    mission_items = []
    for it in plan.mission[1:] if has_home else plan.mission:
        positioned = has_position(it.command, it.param1)
        x = it.x / 1e7 if positioned else it.x
        y = it.y / 1e7 if positioned else it.y
        params = [*(_json_num(p) for p in it.params), x, y, _json_num(it.z)]
        if it.command == mavlink2.MAV_CMD_DO_JUMP:
            params[0] = it.param1 + shift  # the target's doJumpId
        mission_items.append(
            {
                "autoContinue": bool(it.autocontinue),
                "command": it.command,
                "doJumpId": it.seq + shift,
                "frame": it.frame,
                "params": params,
                "type": "SimpleItem",
            }
        )
    if plan.mission and has_home:
        h = plan.mission[0]
        planned = [h.x / 1e7, h.y / 1e7, _json_num(h.z)]
    elif plan.mission and home is None:
        w = plan.mission[0]
        planned = [w.x / 1e7, w.y / 1e7, _json_num(w.z)]
    else:
        planned = list(home) if home is not None else [0.0, 0.0, 0.0]
    polygons, circles = [], []
    i = 0
    fence = plan.fence
    while i < len(fence):
        it = fence[i]
        if it.param2 != 0 and it.command in (_POLY_IN, _CIRC_IN):
            raise PlanFileError(
                f"dump_plan: fence item {i}: inclusion group {it.param2:g}; a .plan has only "
                "group 0"
            )
        if it.command in (_POLY_IN, _POLY_OUT):
            n = int(it.param1)
            run = fence[i : i + n]
            if len(run) != n or any(v.command != it.command for v in run):
                raise PlanFileError(f"dump_plan: fence item {i}: polygon of {n} vertices is broken")
            polygons.append(
                {
                    "inclusion": it.command == _POLY_IN,
                    "polygon": [[v.x / 1e7, v.y / 1e7] for v in run],
                    "version": 1,
                }
            )
            i += n
        elif it.command in (_CIRC_IN, _CIRC_OUT):
            circles.append(
                {
                    "circle": {
                        "center": [it.x / 1e7, it.y / 1e7],
                        "radius": _short_float(it.param1),
                    },
                    "inclusion": it.command == _CIRC_IN,
                    "version": 1,
                }
            )
            i += 1
        else:
            raise PlanFileError(f"dump_plan: fence item {i}: command {it.command} is not a fence")
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": circles, "polygons": polygons, "version": 2},
        "groundStation": "explorer-usv",
        "mission": {
            "cruiseSpeed": plan.cruise_speed_m_s if plan.cruise_speed_m_s is not None else 3.0,
            "firmwareType": mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,  # seq 0 = home convention
            "hoverSpeed": plan.hover_speed_m_s if plan.hover_speed_m_s is not None else 1.0,
            "items": mission_items,
            "plannedHomePosition": planned,
            "vehicleType": mavlink2.MAV_TYPE_SURFACE_BOAT,
            "version": 2,
        },
        "rallyPoints": {
            "points": [[r.x / 1e7, r.y / 1e7, _json_num(r.z)] for r in plan.rally],
            "version": 2,
        },
        "version": 1,
    }
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


def load_plan(path: str | os.PathLike[str]) -> MissionPlan:
    """Read a QGC ``.plan`` file."""
    return parse_plan(_read_text(path), str(path))


def save_plan(path: str | os.PathLike[str], plan: MissionPlan) -> None:
    """Write a QGC ``.plan`` file atomically."""
    atomic_write_bytes(path, dump_plan(plan).encode())


# --- QGC WPL 110 -------------------------------------------------------------------------------


def parse_waypoints(text: str, source: str = "<waypoints>") -> tuple[MissionItem, ...]:
    """Parse ``QGC WPL 110`` text (MAVProxy / Mission Planner). Raises :class:`PlanFileError`.

    Blank lines and ``#`` comment lines are skipped (as MAVProxy does); INDEX must count up
    from 0; X/Y are degrees for commands with a position and raw PARAM5/6 otherwise.
    """
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        first = lines[0].strip() if lines else ""
        raise PlanFileError(f"{source}: line 1: header {first!r}; expected {WPL_HEADER!r}")
    items: list[MissionItem] = []
    line_of: dict[int, int] = {}
    for lineno, line in enumerate(lines[1:], start=2):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        f = s.split()
        where = f"{source}: line {lineno}"
        if len(f) != 12:
            raise PlanFileError(
                f"{where}: {len(f)} fields; a {WPL_HEADER} line has 12: {WPL_COLUMNS}"
            )
        try:
            ints = [int(f[k]) for k in (0, 1, 2, 3, 11)]
        except ValueError:
            raise PlanFileError(
                f"{where}: INDEX, CURRENT, FRAME, COMMAND and AUTOCONTINUE must be integers, got "
                f"{[f[k] for k in (0, 1, 2, 3, 11)]}"
            ) from None
        try:
            floats = [float(v) for v in f[4:11]]
        except ValueError:
            raise PlanFileError(
                f"{where}: P1..P4, X, Y, Z must be numbers, got {f[4:11]}"
            ) from None
        seq, current, frame, command, autocontinue = ints
        if seq != len(items):
            raise PlanFileError(
                f"{where}: INDEX {seq}; expected {len(items)} (indexes count up from 0)"
            )
        for name, v, hi in (
            ("CURRENT", current, 255),
            ("FRAME", frame, 255),
            ("COMMAND", command, 65535),
            ("AUTOCONTINUE", autocontinue, 255),
        ):
            if not 0 <= v <= hi:
                raise PlanFileError(f"{where}: {name} {v} outside [0, {hi}]")
        msg = mavlink2.MAVLink_mission_item_message(
            0, 0, seq, frame, command, current, autocontinue, *floats, _MISSION
        )
        try:
            item = item_from_message(msg)
        except MissionItemError as e:
            raise PlanFileError(f"{where}: {e.reason}") from None
        items.append(item)
        line_of[seq] = lineno
    _check_plan(items, lambda s: f"line {line_of[s]}", source)
    return tuple(items)


def dump_waypoints(items: Sequence[MissionItem]) -> str:
    """``QGC WPL 110`` text for a mission (seq 0 = home), readable by MAVProxy ``wp load``."""
    out = [WPL_HEADER]
    for i, it in enumerate(items):
        if it.seq != i or it.mission_type != _MISSION:
            raise PlanFileError(
                f"dump_waypoints: item {i} has seq {it.seq} / mission_type {it.mission_type}; "
                f"a {WPL_HEADER} file holds a mission with seq 0..n-1"
            )
        if has_position(it.command, it.param1):
            x, y = f"{it.x / 1e7:.7f}", f"{it.y / 1e7:.7f}"
        else:
            x, y = str(it.x), str(it.y)
        cols = [
            str(it.seq),
            str(it.current),
            str(it.frame),
            str(it.command),
            *(_fmt_float(p) for p in it.params),
            x,
            y,
            _fmt_float(it.z),
            str(it.autocontinue),
        ]
        out.append("\t".join(cols))
    return "\n".join(out) + "\n"


def load_waypoints(path: str | os.PathLike[str]) -> tuple[MissionItem, ...]:
    """Read a ``QGC WPL 110`` file."""
    return parse_waypoints(_read_text(path), str(path))


def save_waypoints(path: str | os.PathLike[str], items: Sequence[MissionItem]) -> None:
    """Write a ``QGC WPL 110`` file atomically."""
    atomic_write_bytes(path, dump_waypoints(items).encode())


def load_plan_file(path: str | os.PathLike[str]) -> MissionPlan:
    """Read either format: ``QGC WPL 110`` text (mission only) or ``.plan`` JSON."""
    text = _read_text(path)
    if text.lstrip().startswith("QGC WPL"):
        return MissionPlan(mission=parse_waypoints(text, str(path)))
    return parse_plan(text, str(path))


def _read_text(path: str | os.PathLike[str]) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise PlanFileError(f"{path}: not UTF-8 text ({e})") from e
    except OSError as e:
        raise PlanFileError(f"{path}: cannot read: {e.strerror or e}") from e

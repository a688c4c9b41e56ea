"""Property: random mission traffic from several stations never raises, and the stored plans
always equal the last upload acknowledged ACCEPTED (or the last clear), in memory and on disk.

The model is independent of the protocol's internals: each station has the plan it *intends*
to upload (fixed when it sends MISSION_COUNT); whatever items it sends are taken from that plan
(in order, out of order, duplicated, corrupted, as MISSION_ITEM_INT or legacy MISSION_ITEM).
The only event that may change the model is an ACCEPTED MISSION_ACK addressed to a station: for
an item it means "your intended plan is now stored", for COUNT 0 / CLEAR_ALL "cleared".
"""

from __future__ import annotations

import math
import tempfile

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as R

from mission.items import MissionItem, item_from_message, item_to_message, make_item
from mission.protocol import MissionProtocol
from mission.storage import MissionStore
from tests.mission_helpers import FENCE, MISSION, RALLY, wire

SOURCES = [(255, 190), (254, 1), (255, 1)]
TYPES = (MISSION, FENCE, RALLY)


G = 1.0 / 64.0  # coordinate grid (deg): exact in float32 and in int 1e7, so legacy items too


def _mission(spec: list[tuple[int, int, int]]) -> tuple[MissionItem, ...]:
    """Home + items from (kind, a, b): 0 waypoint, 1 loiter time, 2 speed, 3 jump, 4 RTL."""
    items = [make_item(0, 16, lat_deg=31.25, lon_deg=120.25, frame=0)]
    for kind, a, b in spec:
        seq = len(items)
        lat, lon = 31.25 + a * G, 120.25 + b * G
        if kind == 0:
            items.append(make_item(seq, 16, lat_deg=lat, lon_deg=lon, params=(0, 2)))
        elif kind == 1:
            items.append(make_item(seq, 19, lat_deg=lat, lon_deg=lon, params=(5 + b,)))
        elif kind == 2:
            items.append(make_item(seq, 178, params=(1, 1 + abs(a))))
        elif kind == 3:  # the target may be missing or make a no-nav loop: whole-plan check
            items.append(make_item(seq, 177, params=(abs(a) + abs(b), -1 if b > 0 else 2)))
        else:
            items.append(make_item(seq, 20))
    return tuple(items)


def _fence(n: int) -> tuple[MissionItem, ...]:
    """An n-vertex inclusion polygon (n < 3 is rejected by validation) on the grid."""
    corners = [(0, 0), (2, 0), (2, 2), (0, 2), (1, 3)][:n]
    return tuple(
        make_item(
            i,
            5001,
            lat_deg=31.25 + a * G,
            lon_deg=120.25 + b * G,
            params=(n, 0),
            frame=0,
            mission_type=FENCE,
        )
        for i, (a, b) in enumerate(corners)
    )


def _rally(n: int) -> tuple[MissionItem, ...]:
    return tuple(
        make_item(i, 5100, lat_deg=31.25 + i * G, lon_deg=120.25, z_m=5.0, mission_type=RALLY)
        for i in range(n)
    )


_spec = st.lists(st.tuples(st.integers(0, 4), st.integers(-3, 3), st.integers(-3, 3)), max_size=5)
PLANS = {
    MISSION: _spec.map(_mission),
    FENCE: st.sampled_from([_fence(4), _fence(5), _fence(2), ()]),
    RALLY: st.sampled_from([_rally(2), _rally(1), ()]),
}


def _bad(item: MissionItem, how: int) -> MissionItem:
    """A corrupted copy of ``item`` (each variant is rejected by validation)."""
    if how == 0:
        return item.replace(command=22)  # NAV_TAKEOFF: unsupported
    if how == 1:
        return item.replace(frame=1)  # LOCAL_NED: unsupported frame
    if how == 2:
        return item.replace(param1=math.inf)
    return item.replace(x=950_000_000, command=16, frame=3)  # latitude 95°


src_i = st.integers(0, len(SOURCES) - 1)
mtype = st.sampled_from([MISSION, MISSION, FENCE, RALLY])
typed_plan = st.one_of(
    PLANS[MISSION].map(lambda p: (MISSION, p)),
    PLANS[MISSION].map(lambda p: (MISSION, p)),
    PLANS[FENCE].map(lambda p: (FENCE, p)),
    PLANS[RALLY].map(lambda p: (RALLY, p)),
)
OPS = st.one_of(
    st.tuples(st.just("count"), src_i, typed_plan),
    st.tuples(st.just("follow"), src_i, st.integers(1, 8), st.booleans()),
    st.tuples(st.just("follow"), src_i, st.integers(1, 8), st.just(False)),
    st.tuples(st.just("item"), src_i, st.integers(0, 6), st.integers(-1, 3), st.booleans()),
    st.tuples(st.just("list"), src_i, st.sampled_from([MISSION, FENCE, RALLY, 7])),
    st.tuples(st.just("req"), src_i, st.integers(0, 6), mtype, st.booleans()),
    st.tuples(st.just("ack"), src_i, mtype, st.sampled_from([0, 15])),
    st.tuples(st.just("clear"), src_i, st.sampled_from([MISSION, FENCE, RALLY, 255, 9])),
    st.tuples(st.just("set_current"), src_i, st.integers(0, 7)),
    st.tuples(st.just("cmd_current"), st.integers(-1, 7), st.booleans()),
    st.tuples(st.just("tick"), st.sampled_from([0.0, 0.3, 1.0, 2.5, 10.0, 500.0])),
)


class Harness:
    """Drives one MissionProtocol; keeps the independent model and checks it after every op."""

    def __init__(self, directory: str) -> None:
        self.store = MissionStore(directory)
        self.proto = MissionProtocol(
            self.store,
            capacity={MISSION: 5, FENCE: 5, RALLY: 3},
            item_timeout_s=1.0,
            retries=2,
            overall_timeout_s=20.0,
        )
        self.t = 0.0
        self.expected = {t: () for t in TYPES}
        self.intended: dict[int, tuple[int, tuple[MissionItem, ...]]] = {}
        self.last_request: dict[int, int] = {}
        self.stats = {"commits": 0, "clears": 0, "denied": 0, "rejected": 0, "cancelled": 0}

    def send(self, s: int, msg, op: str) -> None:
        src = SOURCES[s]
        out = self.proto.handle(self.t, wire(msg), *src)
        self.observe(out, op, expected_to=src)

    def observe(self, out, op: str, expected_to=None) -> None:
        for m in out:
            m = wire(m)  # every reply must be encodable
            if hasattr(m, "target_system"):
                to = (m.target_system, m.target_component)
                assert to in SOURCES, to
                if expected_to is not None:
                    assert to == expected_to, (op, m)
            kind = m.get_type()
            if kind == "MISSION_REQUEST_INT":
                self.last_request[SOURCES.index(to)] = m.seq
            elif kind == "MISSION_ACK":
                s = SOURCES.index(to)
                if m.type == R.MAV_MISSION_ACCEPTED:
                    if op == "item":
                        t, plan = self.intended[s]
                        assert m.mission_type == t
                        self.expected[t] = plan
                        self.stats["commits"] += 1
                    elif op in ("count0", "clear"):
                        for t in TYPES if m.mission_type == 255 else (m.mission_type,):
                            self.expected[t] = ()
                        self.stats["clears"] += 1
                    else:
                        raise AssertionError(f"ACCEPTED after {op}: {m}")
                elif m.type == R.MAV_MISSION_DENIED:
                    self.stats["denied"] += 1
                elif m.type == R.MAV_MISSION_OPERATION_CANCELLED:
                    self.stats["cancelled"] += 1
                else:
                    self.stats["rejected"] += 1
            elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                stored = self.store.items(m.mission_type)
                got = item_from_message(m)
                want = stored[m.seq]
                assert got == want  # exact even for legacy: coordinates are on the G grid
            elif kind == "MISSION_COUNT":
                assert m.count == len(self.store.items(m.mission_type))
        self.check()

    def check(self) -> None:
        for t in TYPES:
            assert self.store.items(t) == self.expected[t], t

    def run(self, op) -> None:
        name = op[0]
        if name == "count":
            _, s, (t, plan) = op
            self.intended[s] = (t, plan)
            count = R.MAVLink_mission_count_message(1, 1, len(plan), t)
            self.send(s, count, "count" if plan else "count0")
        elif name == "follow":
            _, s, n, legacy = op
            for _ in range(n):
                if s not in self.intended or s not in self.last_request:
                    return
                t, plan = self.intended[s]
                seq = self.last_request[s]
                if seq >= len(plan):
                    return
                self.t += 0.05
                self.send(s, item_to_message(plan[seq], 1, 1, legacy=legacy), "item")
        elif name == "item":
            _, s, seq, bad, legacy = op
            t, plan = self.intended.get(s, (MISSION, _mission([(0, 0.001, 0.001)] * 3)))
            if not plan:
                return
            it = plan[min(seq, len(plan) - 1)]
            if bad >= 0:
                it = _bad(it, bad)
            self.send(s, item_to_message(it, 1, 1, legacy=legacy), "item")
        elif name == "list":
            self.send(op[1], R.MAVLink_mission_request_list_message(1, 1, op[2]), "list")
        elif name == "req":
            _, s, seq, t, legacy = op
            cls = (
                R.MAVLink_mission_request_message
                if legacy
                else R.MAVLink_mission_request_int_message
            )
            self.send(s, cls(1, 1, seq, t), "req")
        elif name == "ack":
            self.send(op[1], R.MAVLink_mission_ack_message(1, 1, op[3], op[2]), "ack")
        elif name == "clear":
            self.send(op[1], R.MAVLink_mission_clear_all_message(1, 1, op[2]), "clear")
        elif name == "set_current":
            self.send(op[1], R.MAVLink_mission_set_current_message(1, 1, op[2]), "set_current")
        elif name == "cmd_current":
            self.proto.set_current(op[1], op[2], t_s=self.t)
            self.check()
        elif name == "tick":
            self.t += op[1]
            self.observe(self.proto.tick(self.t), "tick")

    def check_disk(self) -> None:
        again = MissionStore(self.store.directory)
        assert again.problems == []
        for t in TYPES:
            assert again.items(t) == self.expected[t]


@settings(
    max_examples=60,
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(st.lists(OPS, min_size=1, max_size=40))
def test_random_traffic_never_raises_and_store_equals_last_accepted(ops):
    with tempfile.TemporaryDirectory() as d:
        h = Harness(d)
        for op in ops:
            h.run(op)
        h.check_disk()


def test_the_property_has_teeth_on_a_long_seeded_run():
    """The same harness on 600 seeded random ops: commits, clears, denials, rejections and
    cancellations all happen (so the property above is exercised, not vacuous)."""
    rng = np.random.default_rng(4)

    def plan():
        kind = int(rng.integers(0, 4))
        if kind == 2:
            return FENCE, _fence(int(rng.integers(2, 6)))
        if kind == 3:
            return RALLY, _rally(int(rng.integers(0, 3)))
        n = int(rng.integers(0, 6))
        spec = [
            (int(rng.integers(0, 5)), int(rng.integers(-3, 4)), int(rng.integers(-3, 4)))
            for _ in range(n)
        ]
        return MISSION, _mission(spec)

    with tempfile.TemporaryDirectory() as d:
        h = Harness(d)
        for _ in range(600):
            s = int(rng.integers(0, 3))
            r = rng.random()
            if r < 0.08:
                h.run(("count", s, plan()))
            elif r < 0.55:
                h.run(("follow", s, int(rng.integers(1, 8)), bool(rng.random() < 0.3)))
            elif r < 0.65:
                h.run(("item", s, int(rng.integers(0, 6)), int(rng.integers(-1, 4)), False))
            elif r < 0.7:
                h.run(("clear", s, [MISSION, 255][int(rng.integers(0, 2))]))
            elif r < 0.8:
                h.run(("list", s, MISSION))
            elif r < 0.85:
                h.run(("req", s, int(rng.integers(0, 6)), MISSION, False))
            else:
                h.run(("tick", float(rng.choice([0.3, 1.0, 2.5, 30.0]))))
        h.check_disk()
    print(h.stats)
    assert h.stats["commits"] >= 5 and h.stats["clears"] >= 1, h.stats
    assert h.stats["denied"] >= 1 and h.stats["rejected"] >= 3 and h.stats["cancelled"] >= 1, (
        h.stats
    )

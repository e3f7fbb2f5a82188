"""What the episode video shows, assembled from the messages the graph exchanges.

Two feeds fill one :class:`Timeline`: the bridge while it runs (its own states and map,
and subscriptions to the groups, orders, records and commands) and a recorded bag
(``v2x-render``). Messages are read by attribute only, so rclpy messages and
``mcap-ros2-support``'s decoded ones both work. Frames are assembled after the episode,
keyed by the ``step`` and ``division_id`` the messages carry, never by arrival time: a
frame shows what was in force at its step however late a message arrived.

Per step k a :class:`FrameView` holds the states of step k; the division of step k (the
``GroupAssignment`` with ``step`` k, or the latest earlier one); the order in force for
that division, as the action planner takes it (in an episode with global orders, the
RSU's; otherwise each group's local order, IGN, or each vehicle's own, IVD), or the
newest earlier division's if none came for it; each vehicle's conflict zones ahead from the planner's
commands of step k; and the outcome of the newest negotiation whose records are stamped
no later than step k.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

# PassOrder.source and NegotiationRecord.level (v2x_msgs).
SOURCE_INDIVIDUAL, SOURCE_INTRA_GROUP, SOURCE_INTER_GROUP, SOURCE_FALLBACK = 0, 1, 2, 3
LEVEL_INTRA_GROUP, LEVEL_INTER_GROUP = 0, 1


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@dataclass(frozen=True)
class RouteLine:
    """One route polyline of the map (map frame, metres) with its arc lengths."""

    id: str
    xs: tuple[float, ...]
    ys: tuple[float, ...]
    s: tuple[float, ...]
    stop_line_s: float
    box_exit_s: float

    def point_at(self, s: float) -> tuple[float, float]:
        """The point at arc length ``s`` (clamped to the polyline)."""
        i = min(max(bisect.bisect_right(self.s, s), 1), len(self.s) - 1)
        s0, s1 = self.s[i - 1], self.s[i]
        f = 0.0 if s1 <= s0 else min(max((s - s0) / (s1 - s0), 0.0), 1.0)
        return (self.xs[i - 1] + f * (self.xs[i] - self.xs[i - 1]),
                self.ys[i - 1] + f * (self.ys[i] - self.ys[i - 1]))

    def between(self, s0: float, s1: float) -> list[tuple[float, float]]:
        """The polyline from arc length ``s0`` to ``s1``."""
        inner = [(x, y) for x, y, s in zip(self.xs, self.ys, self.s) if s0 < s < s1]
        return [self.point_at(s0), *inner, self.point_at(s1)]


@dataclass(frozen=True)
class MapView:
    lane_width: float
    box_half_size: float
    routes: dict[str, RouteLine]


@dataclass(frozen=True)
class CarView:
    """One vehicle on one frame: its state, its group (None: in no group) and its
    1-based rank in the order in force (None: in none)."""

    id: str
    x: float
    y: float
    heading: float
    length: float
    width: float
    route_id: str
    crashed: bool
    group: int | None
    rank: int | None


@dataclass(frozen=True)
class Zone:
    """A conflict zone ahead of a vehicle, as arc lengths on its route."""

    vehicle: str
    route_id: str
    entry_s: float
    exit_s: float
    group: int | None


@dataclass(frozen=True)
class Outcome:
    """The last round of one negotiation (a group's V2V, or the RSU's V2I)."""

    level: int
    group_id: int
    round: int
    settled: bool
    fallback: bool

    def text(self) -> str:
        who = f"V2V g{self.group_id}" if self.level == LEVEL_INTRA_GROUP else "V2I (RSU)"
        rounds = f"{self.round} round{'s' if self.round != 1 else ''}"
        if self.fallback:
            return f"{who}: fallback after {rounds}"
        if self.settled:
            return f"{who}: consensus in {rounds}"
        return f"{who}: open after {rounds}"


@dataclass(frozen=True)
class FrameView:
    step: int
    t: float
    cars: tuple[CarView, ...]
    division_id: int | None
    groups: dict[int, tuple[str, ...]]
    order_kind: str  # "global", "group", "own" or "none"
    order_division: int | None
    global_order: tuple[str, ...]
    outcome_division: int | None
    outcomes: tuple[Outcome, ...]
    zones: tuple[Zone, ...]


@dataclass
class Timeline:
    """The messages of one episode, from any feed; :meth:`frames` assembles them."""

    map: MapView | None = None
    states: dict[int, object] = field(default_factory=dict)
    groups: dict[int, object] = field(default_factory=dict)
    division_groups: dict[int, dict[int, tuple[str, ...]]] = field(default_factory=dict)
    globals: dict[int, list[str]] = field(default_factory=dict)
    locals: dict[int, list[object]] = field(default_factory=dict)
    records: list[tuple[float, int, object]] = field(default_factory=list)
    commands: dict[int, object] = field(default_factory=dict)

    # --- feeding ------------------------------------------------------------------------
    def add_map(self, msg) -> None:
        routes = {}
        for r in msg.routes:
            xs = tuple(float(p.x) for p in r.points)
            ys = tuple(float(p.y) for p in r.points)
            s = [0.0]
            for i in range(1, len(xs)):
                s.append(s[-1] + ((xs[i] - xs[i - 1]) ** 2 + (ys[i] - ys[i - 1]) ** 2) ** 0.5)
            routes[r.id] = RouteLine(r.id, xs, ys, tuple(s), float(r.stop_line_s), float(r.box_exit_s))
        self.map = MapView(float(msg.lane_width), float(msg.box_half_size), routes)

    def add_states(self, msg) -> None:
        self.states[int(msg.step)] = msg

    def add_groups(self, msg) -> None:
        self.groups[int(msg.step)] = msg
        self.division_groups[int(msg.division_id)] = {
            int(g.group_id): tuple(g.vehicle_ids) for g in msg.groups}

    def add_pass_order(self, msg) -> None:
        self.globals[int(msg.division_id)] = [e.vehicle_id for e in msg.entries]

    def add_local_order(self, msg) -> None:
        self.locals.setdefault(int(msg.division_id), []).append(msg)

    def add_record(self, msg) -> None:
        self.records.append((_stamp(msg), len(self.records), msg))

    def add_commands(self, msg) -> None:
        self.commands[int(msg.step)] = msg

    def add(self, topic: str, msg) -> bool:
        """Feeds a message by its topic; False for a topic the video does not use."""
        handler = _BY_TOPIC.get(topic)
        if handler is None:
            return False
        handler(self, msg)
        return True

    # --- assembling ---------------------------------------------------------------------
    def frame_steps(self, every: int = 1) -> list[int]:
        """The steps that get a frame: every ``every``-th from the first, and the last."""
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        steps = sorted(self.states)
        picked = steps[::every]
        if steps and picked[-1] != steps[-1]:
            picked.append(steps[-1])
        return picked

    def frames(self, every: int = 1):
        """The :class:`FrameView` of each step of :meth:`frame_steps`."""
        group_steps = sorted(self.groups)
        command_steps = sorted(self.commands)
        self.records.sort(key=lambda r: (r[0], r[1]))
        record_stamps = [r[0] for r in self.records]
        for step in self.frame_steps(every):
            yield self._frame(step, group_steps, command_steps, record_stamps)

    def _frame(self, step: int, group_steps: list[int], command_steps: list[int],
               record_stamps: list[float]) -> FrameView:
        states = self.states[step]
        t = _stamp(states)
        division = _latest(self.groups, group_steps, step)
        member_of: dict[str, int] = {}
        groups: dict[int, tuple[str, ...]] = {}
        if division is not None:
            for g in division.groups:
                groups[int(g.group_id)] = tuple(g.vehicle_ids)
                for v in g.vehicle_ids:
                    member_of[v] = int(g.group_id)
        division_id = None if division is None else int(division.division_id)
        kind, order_division, ranks, global_order = self._order_in_force(division_id)
        cars = tuple(
            CarView(v.id, float(v.x), float(v.y), float(v.heading), float(v.length), float(v.width),
                    v.route_id, bool(v.crashed), member_of.get(v.id), ranks.get(v.id))
            for v in states.vehicles)
        on_road = {c.id: c for c in cars}
        zones = []
        commands = _latest(self.commands, command_steps, step)
        if commands is not None:
            for c in commands.commands:
                car = on_road.get(c.vehicle_id)
                if car is None:
                    continue
                for s0, s1 in zip(c.zone_entry_s, c.zone_exit_s):
                    zones.append(Zone(car.id, car.route_id, float(s0), float(s1), car.group))
        outcome_division, outcomes = self._outcomes(t, record_stamps)
        return FrameView(step, t, cars, division_id, groups, kind, order_division,
                         tuple(global_order), outcome_division, outcomes, tuple(zones))

    def _order_in_force(self, division_id: int | None):
        """(kind, division, rank per vehicle, global order) of the order the planner takes
        for ``division_id``; the newest earlier division's when that one has none. An
        episode with global orders (I&IGN, FCFS, optimal) is ranked by them only, as its
        planner does; the group orders below them are not in force."""
        if division_id is None:
            return "none", None, {}, []
        known = sorted(self.globals) if self.globals else sorted(self.locals)
        for d in reversed(known[:bisect.bisect_right(known, division_id)]):
            if self.globals:
                order = self.globals[d]
                return "global", d, {v: i + 1 for i, v in enumerate(order)}, order
            members = {tuple(sorted(m)) for m in self.division_groups.get(d, {}).values()}
            group_ranks: dict[str, int] = {}
            own_ranks: dict[str, int] = {}
            for o in self.locals.get(d, []):
                ids = [e.vehicle_id for e in o.entries]
                if o.source in (SOURCE_INTRA_GROUP, SOURCE_FALLBACK) and tuple(sorted(ids)) in members:
                    group_ranks.update({v: i + 1 for i, v in enumerate(ids)})
                if o.source in (SOURCE_INDIVIDUAL, SOURCE_FALLBACK) and o.decided_by in ids:
                    own_ranks[o.decided_by] = ids.index(o.decided_by) + 1
            if group_ranks:
                return "group", d, group_ranks, []
            if own_ranks:
                return "own", d, own_ranks, []
        return "none", None, {}, []

    def _outcomes(self, t: float, record_stamps: list[float]):
        """The newest division with records stamped no later than ``t``, and the last
        round of each of its negotiations (V2V per group, then V2I)."""
        upto = bisect.bisect_right(record_stamps, t + 1e-9)
        if upto == 0:
            return None, ()
        division = max(int(r[2].division_id) for r in self.records[:upto])
        last: dict[tuple[int, int], object] = {}
        for _, _, r in self.records[:upto]:
            if int(r.division_id) == division:
                key = (int(r.level), int(r.group_id))
                if key not in last or r.round >= last[key].round:
                    last[key] = r
        return division, tuple(
            Outcome(level, gid, int(r.round), bool(r.settled), bool(r.fallback))
            for (level, gid), r in sorted(last.items()))


def _latest(by_step: dict[int, object], steps: list[int], step: int):
    i = bisect.bisect_right(steps, step)
    return by_step[steps[i - 1]] if i else None


_BY_TOPIC = {
    "/v2x/map": Timeline.add_map,
    "/v2x/vehicle_states": Timeline.add_states,
    "/v2x/groups": Timeline.add_groups,
    "/v2x/pass_order": Timeline.add_pass_order,
    "/v2x/negotiation/local_orders": Timeline.add_local_order,
    "/v2x/negotiation/records": Timeline.add_record,
    "/v2x/acceleration_commands": Timeline.add_commands,
}
TOPICS = tuple(_BY_TOPIC)
"""The topics the video is made of."""

"""Headless highway-env intersection with exactly N connected automated vehicles.

Pure simulation: no ROS. The geometry is highway-env 1.12's ``intersection-v0`` road
(one inbound and one outbound 4 m lane per approach, speed limit 10 m/s, stop line
11 m from the centre, conflict box |x|, |y| <= 11 m). Vehicles are spawned as the
paper's Table I says and follow their routes laterally; in ``cav`` mode their
longitudinal acceleration is set from outside every policy step, in ``idm`` mode they
are highway-env's stock IDM vehicles under the intersection's yield rule.

Frame: everything this module returns (states, trajectories, route polylines) is in
the "map" frame of REP-103: origin at the centre, x east, y north, headings
counter-clockwise from +x. highway-env's own y axis points down the screen, so its y and
headings are negated at this boundary; approach k = 0, 1, 2, 3 then lies south, west,
north, east, and traffic keeps right. Vehicle ids are ``"cav0"``, ``"cav1"``, ... in
spawn order; route ids are ``"s:left"``, ``"w:straight"``, ... (entry and turn).

Timing: the policy (command) step is ``1 / policy_frequency`` (10 Hz, 0.1 s); each
policy step integrates ``simulation_frequency / policy_frequency`` substeps of the
bicycle model (20 Hz, 0.05 s) with the command held constant. Collisions are checked
after every substep.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Literal

import numpy as np
from gymnasium import spaces
from highway_env import utils
from highway_env.envs.common.observation import ObservationType
from highway_env.envs.intersection_env import IntersectionEnv
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle

Turn = Literal["left", "straight", "right"]
Mode = Literal["cav", "idm"]

TURNS: tuple[Turn, ...] = ("left", "straight", "right")
# Exit approach index relative to the entry k (FACTS: right -> k-1, straight -> k+2, left -> k+1).
_EXIT_OFFSET: dict[str, int] = {"left": 1, "straight": 2, "right": -1}
APPROACH_LENGTH = 100.0
"""Length of every approach lane [m]; its end (s = 100) is the stop line."""
BOX_HALF_WIDTH = 11.0
"""The conflict box is |x| <= 11, |y| <= 11 [m]."""
SPEED_LIMIT = 10.0
"""Speed limit of every lane of the intersection [m/s]."""
VEHICLE_LENGTH = ControlledVehicle.LENGTH
VEHICLE_WIDTH = ControlledVehicle.WIDTH


class SimError(ValueError):
    """Bad configuration or bad input to the simulation."""


def exit_of(entry: int, turn: str) -> int:
    """Index of the approach a vehicle entering at ``entry`` leaves by."""
    if entry not in range(4):
        raise SimError(f"entry must be 0..3, got {entry}")
    if turn not in _EXIT_OFFSET:
        raise SimError(f"turn must be one of {TURNS}, got {turn!r}")
    return (entry + _EXIT_OFFSET[turn]) % 4


APPROACH_NAMES = ("s", "w", "n", "e")
"""Approach k = 0..3 lies south, west, north, east of the centre."""


def route_id(entry: int, turn: str) -> str:
    """Route name: entry approach letter and turn, e.g. ``"s:left"``, ``"e:right"``."""
    exit_of(entry, turn)
    return f"{APPROACH_NAMES[entry]}:{turn}"


def vehicle_id(index: int) -> str:
    """Id of the ``index``-th spawned vehicle: ``"cav0"``, ``"cav1"``, ..."""
    return f"cav{index}"


def route_lanes(entry: int, turn: str) -> list[LaneIndex]:
    """The three lanes of a route: approach, turn inside the box, exit."""
    out = exit_of(entry, turn)
    return [(f"o{entry}", f"ir{entry}", 0), (f"ir{entry}", f"il{out}", 0), (f"il{out}", f"o{out}", 0)]


@dataclass(frozen=True)
class Spawn:
    """Initial condition of one vehicle (Table I)."""

    entry: int
    turn: Turn
    distance_to_stop_line: float  # d0 [m]
    speed: float  # v0 [m/s]

    @property
    def route_id(self) -> str:
        return route_id(self.entry, self.turn)


@dataclass(frozen=True)
class SimConfig:
    """Episode parameters. Defaults follow the paper's Table I."""

    n_vehicles: int
    seed: int = 0
    mode: Mode = "cav"
    policy_frequency: int = 10  # [Hz] command step
    simulation_frequency: int = 20  # [Hz] integration substeps
    time_limit: float = 40.0  # [s]
    stop_on_crash: bool = False
    d0_range: tuple[float, float] = (40.0, 80.0)  # [m] distance to the stop line
    v0_range_kmh: tuple[float, float] = (30.0, 31.0)  # [km/h]
    min_gap: float = 8.0  # [m] minimum centre distance of two vehicles on one lane
    clear_distance: float = 30.0  # [m] along the exit lane after the box: cleared, removed
    acc_limits: tuple[float, float] = (-8.0, 6.0)  # [m/s^2] clamp of external commands
    max_speed: float = SPEED_LIMIT  # [m/s] external commands cannot push above this
    spawns: tuple[Spawn, ...] | None = None  # explicit spawns instead of sampling

    def validate(self) -> None:
        if self.n_vehicles < 1 and not (self.n_vehicles == 0 and self.spawns == ()):
            raise SimError(f"n_vehicles must be >= 1 (0 only with spawns=()), got {self.n_vehicles}")
        if self.mode not in ("cav", "idm"):
            raise SimError(f"mode must be 'cav' or 'idm', got {self.mode!r}")
        if self.policy_frequency < 1 or self.simulation_frequency % self.policy_frequency:
            raise SimError("simulation_frequency must be a positive multiple of policy_frequency")
        if not self.time_limit > 0:
            raise SimError(f"time_limit must be > 0, got {self.time_limit}")
        lo, hi = self.d0_range
        if not 0 <= lo <= hi <= APPROACH_LENGTH:
            raise SimError(f"d0_range must lie in [0, {APPROACH_LENGTH}], got {self.d0_range}")
        vlo, vhi = self.v0_range_kmh
        if not 0 <= vlo <= vhi:
            raise SimError(f"bad v0_range_kmh {self.v0_range_kmh}")
        if not 0 < self.clear_distance <= 90.0:
            raise SimError(f"clear_distance must be in (0, 90] m, got {self.clear_distance}")
        if self.acc_limits[0] >= 0 or self.acc_limits[1] <= 0:
            raise SimError(f"acc_limits must be (negative, positive), got {self.acc_limits}")
        if self.spawns is not None and len(self.spawns) != self.n_vehicles:
            raise SimError(f"{len(self.spawns)} spawns given for {self.n_vehicles} vehicles")

    @property
    def dt(self) -> float:
        """Policy step [s]."""
        return 1.0 / self.policy_frequency


OVERFLOW_D0_RANGE = (20.0, APPROACH_LENGTH - VEHICLE_LENGTH / 2)
"""Where vehicles that do not fit Table I's d0 range are placed [m before the stop line]:
from 20 m (a vehicle at 31 km/h stops in 12.4 m at 3 m/s^2) to the start of the lane
(its rear on the lane)."""


def sample_spawns(
    n: int,
    rng: np.random.Generator,
    d0_range: tuple[float, float] = (40.0, 80.0),
    v0_range_kmh: tuple[float, float] = (30.0, 31.0),
    min_gap: float = 8.0,
    max_tries: int = 1000,
) -> list[Spawn]:
    """Draws ``n`` spawns: entry 0..3, turn, d0 and v0 uniform (Table I); a draw closer
    than ``min_gap`` to a vehicle already on the same approach is redrawn whole. When
    ``max_tries`` draws of a vehicle all fail, Table I's range is full: that vehicle and
    every later one are placed by :func:`overflow_spawn` instead."""
    spawns: list[Spawn] = []
    while len(spawns) < n:
        spawn = _table_one_spawn(spawns, rng, d0_range, v0_range_kmh, min_gap, max_tries)
        if spawn is None:
            break
        spawns.append(spawn)
    while len(spawns) < n:
        spawns.append(overflow_spawn(len(spawns), n, spawns, rng, d0_range, v0_range_kmh, min_gap))
    return spawns


def _table_one_spawn(spawns: list[Spawn], rng: np.random.Generator, d0_range: tuple[float, float],
                     v0_range_kmh: tuple[float, float], min_gap: float, max_tries: int) -> Spawn | None:
    """One Table I draw that keeps ``min_gap`` on its approach, or None after ``max_tries``."""
    for _ in range(max_tries):
        entry = int(rng.integers(0, 4))
        turn = TURNS[int(rng.integers(0, 3))]
        d0 = float(rng.uniform(*d0_range))
        v0 = float(rng.uniform(*v0_range_kmh)) / 3.6
        if all(s.entry != entry or abs(s.distance_to_stop_line - d0) >= min_gap for s in spawns):
            return Spawn(entry, turn, d0, v0)
    return None


def overflow_spawn(
    i: int,
    n: int,
    spawns: list[Spawn],
    rng: np.random.Generator,
    d0_range: tuple[float, float],
    v0_range_kmh: tuple[float, float],
    min_gap: float,
) -> Spawn:
    """Vehicle ``i`` of ``n`` beyond Table I's capacity. Entry, turn and v0 are drawn as in
    Table I; d0 is the point of the approach's free space in :data:`OVERFLOW_D0_RANGE`
    (``min_gap`` from every vehicle on it) nearest to ``d0_range``, ties to the larger d0.
    An approach without free space passes the vehicle on to the next one (k + 1)."""
    entry = int(rng.integers(0, 4))
    turn = TURNS[int(rng.integers(0, 3))]
    v0 = float(rng.uniform(*v0_range_kmh)) / 3.6
    for k in range(4):
        approach = (entry + k) % 4
        taken = [s.distance_to_stop_line for s in spawns if s.entry == approach]
        d0 = _nearest_free(taken, OVERFLOW_D0_RANGE, d0_range, min_gap)
        if d0 is not None:
            return Spawn(approach, turn, d0, v0)
    lo, hi = OVERFLOW_D0_RANGE
    raise SimError(f"cannot place vehicle {i} of {n}: every approach is full "
                   f"(d0 in [{lo}, {hi}] m with a gap of {min_gap} m)")


def _nearest_free(taken: list[float], bounds: tuple[float, float], target: tuple[float, float],
                  gap: float) -> float | None:
    """The point of ``bounds`` at least ``gap`` from every point of ``taken`` that is
    nearest to the interval ``target`` (ties: the larger one); None if there is none."""
    free = [bounds]
    for d in sorted(taken):
        free = [piece for a, b in free for piece in ((a, min(b, d - gap)), (max(a, d + gap), b))
                if piece[0] <= piece[1]]
    lo, hi = target
    best: tuple[float, float] | None = None  # (distance to target, -point)
    for a, b in free:
        point = min(max(hi, a), b)  # the largest point of [a, b] nearest to [lo, hi]
        key = (max(lo - point, point - hi, 0.0), -point)
        if best is None or key < best:
            best = key
    return None if best is None else -best[1]


@dataclass(frozen=True)
class RoutePolyline:
    """A route's centre line sampled about every metre, with its arc length."""

    id: str
    entry: int
    turn: Turn
    exit: int
    xs: tuple[float, ...]
    ys: tuple[float, ...]
    s: tuple[float, ...]  # arc length of each point from the approach lane start [m]
    stop_line_s: float  # arc length of the stop line (box entry) [m]
    box_exit_s: float  # arc length where the route leaves the box [m]

    @property
    def length(self) -> float:
        return self.s[-1]


@dataclass(frozen=True)
class VehicleState:
    """One vehicle at one instant, in the map frame. ``s`` is the distance along its
    route from the start of its approach lane; ``s - stop_line_s`` is negative before
    the stop line."""

    id: str
    x: float
    y: float
    heading: float  # [rad], counter-clockwise from +x, in (-pi, pi]
    vx: float
    vy: float
    speed: float
    acceleration: float  # last applied longitudinal acceleration [m/s^2]
    route_id: str
    entry: int
    turn: Turn
    lane_id: str  # route segment being followed, "from:to:index", e.g. "o0:ir0:0"
    segment: int  # 0 approach, 1 inside the box, 2 exit
    s: float
    crashed: bool


@dataclass
class VehicleRecord:
    """What happened to one vehicle during the episode."""

    id: str
    entry: int
    turn: Turn
    route_id: str
    d0: float
    v0: float
    box_enter_t: float | None = None
    box_exit_t: float | None = None
    cleared_t: float | None = None
    crash_t: float | None = None
    trajectory: dict[str, list[float]] = field(
        default_factory=lambda: {k: [] for k in ("t", "x", "y", "heading", "speed", "s")}
    )


@dataclass(frozen=True)
class Crash:
    t: float
    vehicles: tuple[str, str]


class _NoObservation(ObservationType):
    """Skips highway-env's pandas observation; observing returns the vehicle states."""

    def space(self) -> spaces.Space:
        return spaces.Discrete(1)

    def observe(self) -> list[VehicleState]:
        return self.env.vehicle_states()


def _spawn_pose(road: Road, spawn: Spawn) -> tuple[np.ndarray, float]:
    """Position and heading ``spawn.distance_to_stop_line`` before the stop line."""
    lane = road.network.get_lane(route_lanes(spawn.entry, spawn.turn)[0])
    s0 = lane.length - spawn.distance_to_stop_line
    return lane.position(s0, 0.0), lane.heading_at(s0)


class _RouteMixin:
    """Bookkeeping shared by both vehicle kinds: id, route and arc length."""

    vid: str
    spawn: Spawn
    route_offsets: list[float]
    lanes: list[LaneIndex]

    def _init_route(self, vid: str, spawn: Spawn) -> None:
        self.vid = vid
        self.contacts: set[str] = set()
        self.spawn = spawn
        self.lanes = route_lanes(spawn.entry, spawn.turn)
        self.route = list(self.lanes)
        self.target_lane_index = self.lanes[0]
        lengths = [self.road.network.get_lane(li).length for li in self.lanes]
        self.route_offsets = [0.0, lengths[0], lengths[0] + lengths[1]]

    def handle_collisions(self, other, dt: float = 0) -> None:
        """highway-env's collision handling, also noting the partner: a pair that
        intersects now, or would within ``dt`` at current velocities, is a crash (both
        get ``crashed``, the second case one substep later)."""
        super().handle_collisions(other, dt)
        if isinstance(other, _RouteMixin) and other is not self:
            intersecting, will_intersect, _ = self._is_colliding(other, dt)
            if intersecting or will_intersect:
                self.contacts.add(other.vid)
                other.contacts.add(self.vid)

    @property
    def segment(self) -> int:
        return self.lanes.index(tuple(self.target_lane_index))

    @property
    def route_s(self) -> float:
        seg = self.segment
        lane = self.road.network.get_lane(self.lanes[seg])
        return self.route_offsets[seg] + lane.local_coordinates(self.position)[0]


class CavVehicle(_RouteMixin, ControlledVehicle):
    """Follows its route laterally; longitudinal acceleration comes from outside.

    The command is clamped to ``acc_limits``, then so that one substep of length ``dt``
    neither reverses the vehicle nor pushes it above ``max_speed``."""

    def __init__(self, road: Road, vid: str, spawn: Spawn, cfg: SimConfig):
        super().__init__(road, *_spawn_pose(road, spawn), spawn.speed)
        self._init_route(vid, spawn)
        self.command = 0.0
        self.applied = 0.0
        self._acc_limits = cfg.acc_limits
        self._max_speed = cfg.max_speed
        self._dt = 1.0 / cfg.simulation_frequency

    def act(self, action: dict | str | None = None) -> None:
        if self.crashed:
            return  # Vehicle.clip_actions brakes a crashed vehicle to rest
        self.follow_road()
        steering = float(np.clip(self.steering_control(self.target_lane_index),
                                 -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE))
        acc = float(np.clip(self.command, *self._acc_limits))
        acc = max(acc, -self.speed / self._dt)
        acc = min(acc, max(0.0, (self._max_speed - self.speed) / self._dt))
        self.applied = acc
        super(ControlledVehicle, self).act({"steering": steering, "acceleration": acc})


class IntersectionIdmVehicle(_RouteMixin, IDMVehicle):
    """highway-env's stock IDM vehicle with the constants ``IntersectionEnv`` sets, kept on
    this subclass so that they do not leak into ``IDMVehicle`` itself."""

    DISTANCE_WANTED = 7.0
    COMFORT_ACC_MAX = 6.0
    COMFORT_ACC_MIN = -3.0

    def __init__(self, road: Road, vid: str, spawn: Spawn, cfg: SimConfig):
        super().__init__(road, *_spawn_pose(road, spawn), spawn.speed)
        self._init_route(vid, spawn)

    @property
    def applied(self) -> float:
        return float(self.action.get("acceleration", 0.0))


def _state_of(v: CavVehicle | IntersectionIdmVehicle) -> VehicleState:
    vel = v.velocity
    return VehicleState(
        id=v.vid, x=float(v.position[0]), y=-float(v.position[1]),
        heading=-float(utils.wrap_to_pi(v.heading)), vx=float(vel[0]), vy=-float(vel[1]),
        speed=float(v.speed), acceleration=float(v.applied), route_id=v.spawn.route_id,
        entry=v.spawn.entry, turn=v.spawn.turn, lane_id=":".join(map(str, v.target_lane_index)),
        segment=v.segment, s=float(v.route_s), crashed=bool(v.crashed))


class CavIntersectionEnv(IntersectionEnv):
    """``intersection-v0`` with exactly ``cfg.n_vehicles`` vehicles and no other traffic.

    ``reset(seed=...)`` replaces ``cfg.seed``; ``step(accelerations)`` advances one policy
    step and returns ``(states, 0.0, terminated, truncated, info)``.
    """

    def __init__(self, cfg: SimConfig):
        cfg.validate()
        self.cfg = cfg
        self._episode_seed = cfg.seed
        self.records: dict[int, VehicleRecord] = {}
        self.crashes: list[Crash] = []
        self.cleared: list[str] = []
        self.policy_steps = 0
        self.done_reason: str | None = None
        super().__init__(
            config={
                "simulation_frequency": cfg.simulation_frequency,
                "policy_frequency": cfg.policy_frequency,
                "duration": cfg.time_limit,
                "controlled_vehicles": cfg.n_vehicles,
            },
        )

    # --- highway-env hooks -------------------------------------------------------
    def define_spaces(self) -> None:
        super().define_spaces()
        self.observation_type = _NoObservation(self)
        self.observation_space = self.observation_type.space()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._episode_seed = seed
        return super().reset(seed=self._episode_seed, options=options)

    def _reset(self) -> None:
        self._make_road()
        if self.cfg.mode == "cav":
            # The yield rule of RegulatedRoad only concerns IDM vehicles.
            net = self.road.network
            self.road = Road(network=net, np_random=self.np_random, record_history=False)
        self._make_vehicles(self.cfg.n_vehicles)

    def _make_vehicles(self, n_vehicles: int = 0) -> None:
        rng = np.random.default_rng(self._episode_seed)
        cfg = self.cfg
        spawns = list(cfg.spawns) if cfg.spawns is not None else sample_spawns(
            n_vehicles, rng, cfg.d0_range, cfg.v0_range_kmh, cfg.min_gap)
        kind = CavVehicle if cfg.mode == "cav" else IntersectionIdmVehicle
        self.road.vehicles = [kind(self.road, vehicle_id(i), sp, cfg) for i, sp in enumerate(spawns)]
        self.controlled_vehicles = list(self.road.vehicles)
        self.records = {
            v.vid: VehicleRecord(v.vid, sp.entry, sp.turn, sp.route_id, sp.distance_to_stop_line, sp.speed)
            for v, sp in zip(self.road.vehicles, spawns)
        }
        self.crashes, self.cleared = [], []
        self.open_ended = False  # continuous traffic: only the time limit ends the episode
        self.policy_steps = 0
        self.done_reason = None
        self._record()

    def _is_terminated(self) -> bool:
        return self.done_reason in ("all_cleared", "crash")

    def _is_truncated(self) -> bool:
        return self.done_reason == "time_limit"

    def _info(self, obs, action=None) -> dict:
        return {"time": self.time, "cleared": list(self.cleared),
                "crashed": self.crashed_ids(), "done_reason": self.done_reason}

    # --- public API ----------------------------------------------------------------
    def driving_ids(self) -> list[str]:
        """Ids of the vehicles on the road that have not crashed: those that need a command."""
        return [v.vid for v in self.road.vehicles if not v.crashed]

    @property
    def live_ids(self) -> list[str]:
        """Ids of the vehicles still on the road, in spawn order."""
        return [v.vid for v in self.road.vehicles]

    @property
    def done(self) -> bool:
        return self.done_reason is not None

    @done.setter
    def done(self, value: bool) -> None:  # AbstractEnv assigns it; the reason rules
        pass

    def crashed_ids(self) -> list[str]:
        return sorted(r.id for r in self.records.values() if r.crash_t is not None)

    def step(self, action: Mapping[str, float] | None = None):
        """Advances one policy step. In ``cav`` mode ``action`` maps the id of every
        driving vehicle (on the road, not crashed) to its acceleration [m/s^2]; crashed
        vehicles may be given one too, which they ignore. In ``idm`` mode it must be
        empty or None."""
        if self.done:
            raise SimError(f"episode is over ({self.done_reason}); call reset()")
        self._apply(action or {})
        frames = self.cfg.simulation_frequency // self.cfg.policy_frequency
        dt = 1.0 / self.cfg.simulation_frequency
        for _ in range(frames):
            self.road.act()
            self.road.step(dt)
            self.steps += 1
            self._detect_crashes(round(self.steps * dt, 6))
        self.policy_steps += 1
        self.time = round(self.policy_steps / self.cfg.policy_frequency, 6)
        self._record()
        self._clear_vehicles()
        self._update_done()
        states = self.vehicle_states()
        return states, 0.0, self._is_terminated(), self._is_truncated(), self._info(states)

    def add_vehicle(self, spawn: Spawn) -> str:
        """Puts one more vehicle on the road now (continuous traffic); returns its id, the
        next in spawn order."""
        vid = vehicle_id(len(self.records))
        kind = CavVehicle if self.cfg.mode == "cav" else IntersectionIdmVehicle
        self.road.vehicles.append(kind(self.road, vid, spawn, self.cfg))
        self.controlled_vehicles = list(self.road.vehicles)
        self.records[vid] = VehicleRecord(vid, spawn.entry, spawn.turn, spawn.route_id,
                                          spawn.distance_to_stop_line, spawn.speed)
        return vid

    def vehicle_states(self) -> list[VehicleState]:
        """States of the vehicles on the road, in spawn order."""
        return [_state_of(v) for v in self.road.vehicles]

    def route_polylines(self, spacing: float = 1.0) -> list[RoutePolyline]:
        """All 12 routes (4 entries x 3 turns), sampled about every ``spacing`` metres."""
        return [self._polyline(e, t, spacing) for e in range(4) for t in TURNS]

    def summary(self) -> dict:
        """The episode as plain JSON-ready data: config, per-vehicle records with
        trajectories (one sample per policy step), crashes, cleared vehicles."""
        cfg = asdict(self.cfg)
        return {
            "config": cfg,
            "seed": self._episode_seed,
            "dt": self.cfg.dt,
            "steps": self.policy_steps,
            "sim_time": self.time,
            "done_reason": self.done_reason,
            "cleared": list(self.cleared),
            "crashed": self.crashed_ids(),
            "crashes": [{"t": c.t, "vehicles": list(c.vehicles)} for c in self.crashes],
            "vehicles": [asdict(r) for r in self.records.values()],
        }

    # --- internals -------------------------------------------------------------------
    def _apply(self, action: Mapping[str, float]) -> None:
        live = {v.vid: v for v in self.road.vehicles}
        if self.cfg.mode == "idm":
            if action:
                raise SimError("idm mode takes no commands")
            return
        driving = {vid for vid, v in live.items() if not v.crashed}
        unknown = sorted(set(action) - set(live))
        missing = sorted(driving - set(action))
        if unknown or missing:
            raise SimError(f"commands must cover the driving vehicles: unknown {unknown}, missing {missing}")
        for vid, acc in action.items():
            if not math.isfinite(acc):
                raise SimError(f"non-finite acceleration {acc} for vehicle {vid}")
            live[vid].command = float(acc)

    def _detect_crashes(self, t: float) -> None:
        """Records new contact pairs as crashes at ``t``, and the first crash time of
        every vehicle that is in one or whose ``crashed`` flag is set."""
        known = {c.vehicles for c in self.crashes}
        pairs = sorted({(min(v.vid, o), max(v.vid, o)) for v in self.road.vehicles
                        for o in v.contacts} - known)
        self.crashes.extend(Crash(t, p) for p in pairs)
        involved = {i for p in pairs for i in p}
        for v in self.road.vehicles:
            if v.crashed:
                involved.add(v.vid)
        for vid in involved:
            if self.records[vid].crash_t is None:
                self.records[vid].crash_t = t

    def _record(self) -> None:
        t = self.time
        for v in self.road.vehicles:
            st = _state_of(v)
            rec = self.records[st.id]
            for key, val in (("t", t), ("x", st.x), ("y", st.y), ("heading", st.heading),
                             ("speed", st.speed), ("s", st.s)):
                rec.trajectory[key].append(round(val, 4))
            if rec.box_enter_t is None and st.s >= v.route_offsets[1]:
                rec.box_enter_t = t
            if rec.box_exit_t is None and st.s >= v.route_offsets[2]:
                rec.box_exit_t = t

    def _clear_vehicles(self) -> None:
        keep = []
        for v in self.road.vehicles:
            if v.segment == 2 and v.route_s - v.route_offsets[2] >= self.cfg.clear_distance:
                self.records[v.vid].cleared_t = self.time
                self.cleared.append(v.vid)
            else:
                keep.append(v)
        self.road.vehicles = keep
        self.controlled_vehicles = keep

    def _update_done(self) -> None:
        if self.cfg.stop_on_crash and self.crashes:
            self.done_reason = "crash"
        elif not self.open_ended and all(r.cleared_t is not None or r.crash_t is not None
                                         for r in self.records.values()):
            self.done_reason = "all_cleared" if not self.crashes else "all_cleared_or_crashed"
        elif self.time >= self.cfg.time_limit - 1e-9:
            self.done_reason = "time_limit"

    def _polyline(self, entry: int, turn: Turn, spacing: float) -> RoutePolyline:
        xs: list[float] = []
        ys: list[float] = []
        ss: list[float] = []
        offsets = []
        base = 0.0
        for k, li in enumerate(route_lanes(entry, turn)):
            lane = self.road.network.get_lane(li)
            n = max(1, math.ceil(lane.length / spacing))
            offsets.append(base)
            for i in range(0 if k == 0 else 1, n + 1):
                s = lane.length * i / n
                p = lane.position(s, 0.0)
                xs.append(round(float(p[0]), 4))
                ys.append(round(-float(p[1]), 4))  # map frame: y north
                ss.append(round(base + s, 4))
            base += lane.length
        return RoutePolyline(route_id(entry, turn), entry, turn, exit_of(entry, turn),
                             tuple(xs), tuple(ys), tuple(ss), offsets[1], offsets[2])

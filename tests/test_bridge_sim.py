"""Tests of bridge_py's pure simulation (no ROS): spawning, route following, clearing,
braking limits and crash detection in highway-env's intersection."""

import itertools
import math

import numpy as np
import pytest
from highway_env.vehicle.behavior import IDMVehicle
from v2x_bridge.sim import (
    APPROACH_LENGTH,
    BOX_HALF_WIDTH,
    OVERFLOW_D0_RANGE,
    TURNS,
    CavIntersectionEnv,
    SimConfig,
    SimError,
    Spawn,
    _nearest_free,
    exit_of,
    sample_spawns,
)


def run(env, acc=0.0, max_steps=1000):
    """Steps with a constant command for every live vehicle until the episode ends."""
    states = []
    for _ in range(max_steps):
        if env.done:
            break
        out, *_ = env.step({i: acc for i in env.driving_ids()})
        states.append(out)
    return states


def distance_to_polyline(pts, x, y):
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / (ab**2).sum(axis=1), 0, 1)
    return float(np.min(np.hypot(a[:, 0] + t * ab[:, 0] - x, a[:, 1] + t * ab[:, 1] - y)))


def one(entry, turn, d0=40.0, kmh=30.0, **kw):
    return CavIntersectionEnv(SimConfig(n_vehicles=1, spawns=(Spawn(entry, turn, d0, kmh / 3.6),), **kw))


@pytest.mark.parametrize("n", [1, 2, 4, 8, 12])
def test_exactly_n_vehicles(n):
    env = CavIntersectionEnv(SimConfig(n_vehicles=n, seed=3))
    assert env.live_ids == [f"cav{i}" for i in range(n)]
    assert len(env.road.vehicles) == n
    env.step({i: 0.0 for i in env.live_ids})
    assert len(env.road.vehicles) == n  # no traffic spawned by step()


def test_deterministic_per_seed():
    a = CavIntersectionEnv(SimConfig(n_vehicles=8, seed=5))
    b = CavIntersectionEnv(SimConfig(n_vehicles=8, seed=5))
    c = CavIntersectionEnv(SimConfig(n_vehicles=8, seed=6))
    for _ in range(30):
        a.step({i: 0.5 for i in a.live_ids})
        b.step({i: 0.5 for i in b.live_ids})
    assert a.vehicle_states() == b.vehicle_states()
    assert a.summary() == b.summary()
    spawn = lambda e: [(r.entry, r.turn, r.d0, r.v0) for r in e.records.values()]
    assert spawn(a) != spawn(c)
    a.reset(seed=6)
    assert spawn(a) == spawn(c)


def test_spawns_follow_table_one():
    for seed in range(20):
        env = CavIntersectionEnv(SimConfig(n_vehicles=8, seed=seed))
        by_entry = {}
        for st in env.vehicle_states():
            d0 = APPROACH_LENGTH - st.s
            assert 40.0 <= d0 <= 80.0
            assert 30.0 / 3.6 <= st.speed <= 31.0 / 3.6
            assert st.segment == 0 and st.turn in TURNS and st.entry in range(4)
            # The position itself lies d0 before the stop line, on the lane centre.
            assert math.hypot(st.x, st.y) == pytest.approx(BOX_HALF_WIDTH + d0, abs=0.2)
            by_entry.setdefault(st.entry, []).append(d0)
        for ds in by_entry.values():
            ds.sort()
            assert all(b - a >= 8.0 for a, b in itertools.pairwise(ds))


def test_sampling_uses_all_entries_and_turns():
    spawns = sample_spawns(400, np.random.default_rng(0), min_gap=0.0)
    assert {s.entry for s in spawns} == {0, 1, 2, 3}
    assert {s.turn for s in spawns} == set(TURNS)


def _table_one_reference(n, rng, min_gap=8.0, max_tries=1000):
    """The Table I sampler on its own: its spawns up to the first vehicle that does not fit."""
    spawns = []
    for _ in range(n):
        for _ in range(max_tries):
            entry, turn = int(rng.integers(0, 4)), TURNS[int(rng.integers(0, 3))]
            d0, v0 = float(rng.uniform(40.0, 80.0)), float(rng.uniform(30.0, 31.0)) / 3.6
            if all(s.entry != entry or abs(s.distance_to_stop_line - d0) >= min_gap for s in spawns):
                spawns.append(Spawn(entry, turn, d0, v0))
                break
        else:
            return spawns
    return spawns


@pytest.mark.parametrize("n", [8, 16, 24, 32])
def test_any_batch_size_is_placed_for_every_seed(n):
    for seed in range(10):
        spawns = sample_spawns(n, np.random.default_rng(seed))
        assert len(spawns) == n
        assert spawns == sample_spawns(n, np.random.default_rng(seed))  # deterministic
        table_one = _table_one_reference(n, np.random.default_rng(seed))
        assert spawns[: len(table_one)] == table_one  # Table I wherever it fits
        if n == 8:
            assert len(table_one) == 8
        for s in spawns[len(table_one):]:
            assert OVERFLOW_D0_RANGE[0] <= s.distance_to_stop_line <= OVERFLOW_D0_RANGE[1]
        for entry in range(4):
            ds = sorted(s.distance_to_stop_line for s in spawns if s.entry == entry)
            assert all(b - a >= 8.0 - 1e-9 for a, b in itertools.pairwise(ds)), (seed, entry, ds)


def test_overflow_takes_the_free_point_nearest_to_table_one():
    # South holds 40, 48, ..., 80 (Table I full): the nearest free points are 88 (behind)
    # and 32 (in front), 8 m from the range either way; ties go to the larger d0.
    spawns = [Spawn(0, "left", 40.0 + 8 * k, 8.4) for k in range(6)]
    assert _nearest_free([s.distance_to_stop_line for s in spawns], OVERFLOW_D0_RANGE,
                         (40.0, 80.0), 8.0) == 88.0
    # A gap left inside the range is taken first.
    assert _nearest_free([40.0, 60.0, 80.0], OVERFLOW_D0_RANGE, (40.0, 80.0), 8.0) == 72.0
    assert _nearest_free([20.0 + 8 * k for k in range(10)], (20.0, 95.0), (40.0, 80.0), 8.0) is None


def test_32_vehicles_spawn_in_the_simulator():
    env = CavIntersectionEnv(SimConfig(n_vehicles=32, seed=2))
    assert env.live_ids == [f"cav{i}" for i in range(32)]
    env.step({i: 0.0 for i in env.live_ids})
    assert not env.crashed_ids()


def test_more_vehicles_than_the_approaches_hold_is_an_error():
    with pytest.raises(SimError, match="every approach is full"):
        sample_spawns(60, np.random.default_rng(0), min_gap=8.0)


@pytest.mark.parametrize("entry", range(4))
@pytest.mark.parametrize("turn", TURNS)
def test_vehicle_turns_along_its_route_and_clears(entry, turn):
    env = one(entry, turn)
    poly = next(p for p in env.route_polylines() if p.entry == entry and p.turn == turn)
    pts = np.column_stack([poly.xs, poly.ys])
    states = run(env)
    assert env.done_reason == "all_cleared" and env.cleared == ["cav0"]
    track = [s[0] for s in states if s]
    # The stock lateral controller cuts corners a little, but the 2 m wide vehicle's
    # centre stays within 1 m of the route's centre line: inside its 4 m lane.
    worst = max(distance_to_polyline(pts, st.x, st.y) for st in track)
    assert worst < 1.0
    assert [st.segment for st in track][-1] == 2
    # At the end it drives away from the centre along its exit approach, in the map
    # frame (x east, y north): approach k = 0..3 lies south, west, north, east.
    last = track[-1]
    away = math.radians([270, 180, 90, 0][exit_of(entry, turn)])
    assert math.cos(last.heading - away) > 0.99
    assert last.x * math.cos(away) + last.y * math.sin(away) > BOX_HALF_WIDTH + 20.0
    rec = env.records["cav0"]
    assert rec.box_enter_t < rec.box_exit_t < rec.cleared_t


def test_removal_after_exit():
    env = one(0, "straight", clear_distance=20.0)
    states = run(env)
    assert env.live_ids == [] and env.cleared == ["cav0"]
    before = states[-2][0]
    poly = next(p for p in env.route_polylines() if p.id == "s:straight")
    assert before.s < poly.box_exit_s + 20.0 <= before.s + before.speed * 0.1 + 1e-6
    with pytest.raises(SimError, match="over"):
        env.step({})


def test_hard_braking_never_reverses_and_speed_is_capped():
    env = one(1, "left")
    speeds, s_values = [], []
    for _ in range(40):
        out, *_ = env.step({"cav0": -100.0})
        speeds.append(out[0].speed)
        s_values.append(out[0].s)
    assert min(speeds) == 0.0 and speeds[-1] == 0.0
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(s_values))  # never backwards
    assert out[0].acceleration == 0.0  # at rest the clamp leaves nothing to brake
    for _ in range(60):
        out, *_ = env.step({"cav0": 100.0})
        assert out[0].speed <= 10.0 + 1e-9
    assert out[0].speed == pytest.approx(10.0)


def test_crash_between_crossing_vehicles_is_detected():
    spawns = (Spawn(0, "straight", 40.0, 8.4), Spawn(1, "straight", 40.0, 8.4))
    env = CavIntersectionEnv(SimConfig(n_vehicles=2, spawns=spawns, stop_on_crash=True))
    run(env)
    assert env.done_reason == "crash"
    assert [c.vehicles for c in env.crashes] == [("cav0", "cav1")]
    assert env.crashed_ids() == ["cav0", "cav1"]
    t = env.crashes[0].t
    assert 40.0 / 8.4 < t < 60.0 / 8.4  # in the box, not at the start
    assert all(st.crashed for st in env.vehicle_states())
    assert env.driving_ids() == [] and env.live_ids == ["cav0", "cav1"]


def test_crashed_vehicles_need_no_command():
    spawns = (Spawn(0, "straight", 40.0, 8.4), Spawn(1, "straight", 40.0, 8.4), Spawn(2, "right", 70.0, 8.4))
    env = CavIntersectionEnv(SimConfig(n_vehicles=3, spawns=spawns))
    while not env.crashes:
        env.step({i: 0.0 for i in env.driving_ids()})
    assert env.driving_ids() == ["cav2"]
    env.step({"cav2": 0.0})  # no command for the crashed pair
    env.step({"cav0": 3.0, "cav1": 3.0, "cav2": 0.0})  # accepted, and ignored by the wrecks
    assert all(st.speed < 8.4 for st in env.vehicle_states() if st.crashed)


def test_vehicles_on_separate_routes_do_not_crash():
    spawns = (Spawn(0, "right", 40.0, 8.4), Spawn(2, "right", 40.0, 8.4))
    env = CavIntersectionEnv(SimConfig(n_vehicles=2, spawns=spawns))
    run(env)
    assert env.crashes == [] and env.done_reason == "all_cleared"


def test_bad_commands_are_errors():
    env = CavIntersectionEnv(SimConfig(n_vehicles=2, seed=0))
    with pytest.raises(SimError, match="missing"):
        env.step({"cav0": 0.0})
    with pytest.raises(SimError, match="unknown"):
        env.step({"cav0": 0.0, "cav1": 0.0, "cav7": 0.0})
    with pytest.raises(SimError, match="non-finite"):
        env.step({"cav0": 0.0, "cav1": float("nan")})
    with pytest.raises(SimError):
        SimConfig(n_vehicles=0).validate()


def test_time_limit_ends_episode():
    env = one(0, "left", time_limit=2.0)
    run(env, acc=-5.0)
    assert env.done_reason == "time_limit" and env.time == pytest.approx(2.0)
    assert env.policy_steps == 20


def test_route_polylines():
    env = CavIntersectionEnv(SimConfig(n_vehicles=1))
    polys = env.route_polylines()
    assert len({p.id for p in polys}) == 12
    box = {"right": 14.1, "straight": 22.0, "left": 20.4}
    for p in polys:
        assert p.stop_line_s == pytest.approx(APPROACH_LENGTH)
        assert p.box_exit_s - p.stop_line_s == pytest.approx(box[p.turn], abs=0.05)
        assert p.length == pytest.approx(p.box_exit_s + APPROACH_LENGTH)
        steps = np.hypot(np.diff(p.xs), np.diff(p.ys))
        assert steps.max() <= 1.0 + 1e-6 and steps.min() > 0.5
        assert np.diff(p.s) == pytest.approx(steps, abs=0.01)
        inside = [(x, y) for x, y, s in zip(p.xs, p.ys, p.s) if p.stop_line_s <= s <= p.box_exit_s]
        assert all(abs(x) <= BOX_HALF_WIDTH + 1e-6 and abs(y) <= BOX_HALF_WIDTH + 1e-6 for x, y in inside)
        # The route starts at its approach's outer end.
        assert math.hypot(p.xs[0], p.ys[0]) == pytest.approx(APPROACH_LENGTH + BOX_HALF_WIDTH, abs=0.2)


def test_idm_mode_runs_without_commands_and_keeps_idm_class_constants():
    before = (IDMVehicle.DISTANCE_WANTED, IDMVehicle.COMFORT_ACC_MAX, IDMVehicle.COMFORT_ACC_MIN)
    env = CavIntersectionEnv(SimConfig(n_vehicles=2, seed=0, mode="idm"))
    with pytest.raises(SimError, match="no commands"):
        env.step({"cav0": 1.0})
    while not env.done:
        env.step()
    assert env.done_reason == "all_cleared"
    assert (IDMVehicle.DISTANCE_WANTED, IDMVehicle.COMFORT_ACC_MAX, IDMVehicle.COMFORT_ACC_MIN) == before


def test_map_frame_is_y_north_with_right_hand_traffic():
    env = one(0, "straight")  # from the south, northbound
    st = env.vehicle_states()[0]
    assert st.y < -BOX_HALF_WIDTH and st.x == pytest.approx(2.0)  # east half of the road
    assert st.heading == pytest.approx(math.pi / 2)
    assert st.vx == pytest.approx(0.0, abs=1e-9) and st.vy == pytest.approx(st.speed)
    assert st.route_id == "s:straight" and st.lane_id == "o0:ir0:0"

"""Topic-level tests of the four Rust nodes (group_divider, vehicle_agent x N,
rsu_negotiator, action_planner), started as processes on this run's private domain.

An rclpy client plays the bridge: it publishes the map (the bridge's own routes and
conversion helpers) and a scene's states step by step, drives highway-env with the
planner's commands, and checks what appears on /v2x/groups, viewpoints, records,
local orders, /v2x/pass_order and /v2x/acceleration_commands. Then it sends bad input
and checks that it is logged to /rosout and ignored.

The tests of this module share one graph and run in file order: the graph, the
episode's content, then bad input on the same (still running) nodes.
"""

import math
import sys
import threading
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("v2x_msgs.msg")

from rcl_interfaces.msg import Log
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from v2x_bridge import convert
from v2x_bridge.sim import CavIntersectionEnv, SimConfig, Spawn
from v2x_msgs.msg import (
    AccelerationCommandArray,
    GroupAssignment,
    IntersectionMap,
    NegotiationRecord,
    PassOrder,
    PassOrderEntry,
    PassOrderViewpoint,
    VehicleState,
    VehicleStateArray,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "launch_scripts"))
from launch import Graph, GraphSpec  # noqa: E402

# cav0 and cav2 on the same approach (cav2 follows cav0), cav1 and cav3 crossing them.
SPAWNS = (
    Spawn(entry=0, turn="straight", distance_to_stop_line=45.0, speed=8.4),
    Spawn(entry=1, turn="left", distance_to_stop_line=42.0, speed=8.4),
    Spawn(entry=0, turn="left", distance_to_stop_line=60.0, speed=8.4),
    Spawn(entry=3, turn="left", distance_to_stop_line=48.0, speed=8.4),
)
STEPS = 40
WAIT_S = 15.0


def qos(depth: int, transient_local: bool, reliable: bool = True) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE,
    )


class Client:
    """An rclpy node with the bridge's publishers and a recorder of everything else."""

    def __init__(self, domain: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("nodes_test_client", context=self.context)
        n = self.node
        self.pub_map = n.create_publisher(IntersectionMap, "/v2x/map", qos(1, True))
        self.pub_states = n.create_publisher(VehicleStateArray, "/v2x/vehicle_states", qos(10, True))
        self.pub_viewpoint = n.create_publisher(PassOrderViewpoint, "/v2x/negotiation/viewpoints", qos(100, True))
        self.pub_local = n.create_publisher(PassOrder, "/v2x/negotiation/local_orders", qos(8, True))
        self.lock = threading.Lock()
        self.got: dict[str, list] = {k: [] for k in ("groups", "viewpoints", "records", "local", "global",
                                                     "commands", "rosout")}
        subs = [
            (GroupAssignment, "/v2x/groups", qos(100, True), "groups"),
            (PassOrderViewpoint, "/v2x/negotiation/viewpoints", qos(100, True), "viewpoints"),
            (NegotiationRecord, "/v2x/negotiation/records", qos(100, False), "records"),
            (PassOrder, "/v2x/negotiation/local_orders", qos(100, True), "local"),
            (PassOrder, "/v2x/pass_order", qos(100, True), "global"),
            (AccelerationCommandArray, "/v2x/acceleration_commands", qos(100, False), "commands"),
            (Log, "/rosout", qos(1000, False, reliable=False), "rosout"),
        ]
        for typ, topic, q, key in subs:
            n.create_subscription(typ, topic, lambda m, key=key: self._keep(key, m), q)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _keep(self, key, msg):
        with self.lock:
            self.got[key].append(msg)

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.02)

    def all(self, key) -> list:
        with self.lock:
            return list(self.got[key])

    def wait_for(self, what, predicate, timeout=WAIT_S):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = predicate()
            if found:
                return found
            time.sleep(0.01)
        raise AssertionError(f"timed out waiting for {what}")

    def command_for(self, step: int, timeout=WAIT_S) -> AccelerationCommandArray:
        return self.wait_for(f"commands of step {step}",
                             lambda: next((c for c in self.all("commands") if c.step == step), None), timeout)

    def warnings(self, since: int = 0) -> list[str]:
        return [f"{m.name}: {m.msg}" for m in self.all("rosout")[since:] if m.level >= Log.WARN]

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope="module")
def graph(domain_id, bin_dir, tmp_path_factory):
    g = Graph(GraphSpec(vehicles=len(SPAWNS), mode="iign", domain_id=domain_id, bin_dir=bin_dir,
                        log_dir=tmp_path_factory.mktemp("nodes_logs")))
    g.start_nodes()
    yield g
    codes = g.stop()
    # Every node stopped by SIGTERM exits cleanly.
    assert all(rc == 0 for rc in codes.values()), (codes, g.log_dir)


@pytest.fixture(scope="module")
def client(graph, domain_id):
    c = Client(domain_id)
    # As the bridge does (--expect-subscribers): every node subscribed to the states
    # before step 0. With the discovery fixes (nodes/vendor/rustdds/V2X_PATCH.md) this
    # takes well under a second; no restart.
    nodes = len(graph.node_commands())
    c.wait_for(f"every node's states subscription (logs: {graph.log_dir})",
               lambda: c.pub_states.get_subscription_count() >= nodes, timeout=10)
    yield c
    c.close()


@pytest.fixture(scope="module")
def env():
    return CavIntersectionEnv(SimConfig(n_vehicles=len(SPAWNS), spawns=SPAWNS))


def test_rclpy_sees_the_four_nodes_and_their_topics(graph, client):
    want_nodes = {("group_divider", "/"), ("rsu_negotiator", "/"), ("action_planner", "/")}
    want_nodes |= {("vehicle_agent", f"/cav{i}") for i in range(len(SPAWNS))}
    client.wait_for("the nodes", lambda: want_nodes <= set(client.node.get_node_names_and_namespaces()))
    want_topics = {
        "/v2x/map": "v2x_msgs/msg/IntersectionMap",
        "/v2x/vehicle_states": "v2x_msgs/msg/VehicleStateArray",
        "/v2x/groups": "v2x_msgs/msg/GroupAssignment",
        "/v2x/negotiation/viewpoints": "v2x_msgs/msg/PassOrderViewpoint",
        "/v2x/negotiation/local_orders": "v2x_msgs/msg/PassOrder",
        "/v2x/negotiation/records": "v2x_msgs/msg/NegotiationRecord",
        "/v2x/pass_order": "v2x_msgs/msg/PassOrder",
        "/v2x/acceleration_commands": "v2x_msgs/msg/AccelerationCommandArray",
    }

    def topics_ok():
        have = dict(client.node.get_topic_names_and_types())
        return all(want in have.get(name, []) for name, want in want_topics.items())

    client.wait_for("the topics", topics_ok)
    # Who publishes what.
    pubs = lambda topic: {i.node_name for i in client.node.get_publishers_info_by_topic(topic)}
    client.wait_for("publishers", lambda: "action_planner" in pubs("/v2x/acceleration_commands"))
    assert pubs("/v2x/groups") == {"group_divider"}
    assert pubs("/v2x/pass_order") == {"rsu_negotiator"}
    assert pubs("/v2x/negotiation/records") == {"vehicle_agent", "rsu_negotiator"}
    assert graph.dead_node() is None


@pytest.fixture(scope="module")
def episode(graph, client, env):
    """Runs STEPS lock-step steps with the client as the bridge; returns the driving
    ids of each step."""
    client.pub_map.publish(convert.map_msg(env.route_polylines()))
    driving = []
    for step in range(STEPS):
        states = env.vehicle_states()
        driving.append(sorted(s.id for s in states if not s.crashed))
        client.pub_states.publish(convert.states_msg(states, step, env.time))
        cmd = client.command_for(step)
        env.step({c.vehicle_id: c.acceleration for c in cmd.commands})
    time.sleep(0.3)  # the last records and orders
    return driving


def members(g: GroupAssignment) -> list[str]:
    return [v for grp in g.groups for v in grp.vehicle_ids]


def test_groups_cover_the_active_vehicles_once(client, episode):
    groups = client.all("groups")
    assert any(g.step == 0 and g.division_id == 1 for g in groups)
    first = next(g for g in groups if g.step == 0)
    assert sorted(members(first)) == episode[0], "all four are before the box at step 0"
    for g in groups:
        ids = members(g)
        assert len(ids) == len(set(ids)), g
        assert set(ids) <= set(episode[g.step]), g
        assert g.k == len(g.groups)
        assert [grp.group_id for grp in g.groups] == list(range(g.k))
        assert all(grp.vehicle_ids == sorted(grp.vehicle_ids) for grp in g.groups)
    ids = [g.division_id for g in sorted(groups, key=lambda g: g.step)]
    assert ids == sorted(ids), "division ids never go down"


def test_negotiation_content_of_every_division(client, episode):
    divisions = {g.division_id: g for g in client.all("groups")}
    records, viewpoints, local = client.all("records"), client.all("viewpoints"), client.all("local")
    negotiated_pairs = 0
    for d, division in divisions.items():
        recs = [r for r in records if r.division_id == d]
        for grp in division.groups:
            # One local order per group, decided by its coordinator (first member).
            orders = [o for o in local if o.division_id == d and o.entries and o.entries[0].group_id == grp.group_id]
            assert len(orders) == 1, (d, grp, orders)
            o = orders[0]
            assert o.source == PassOrder.SOURCE_INTRA_GROUP
            assert o.decided_by == grp.vehicle_ids[0]
            assert sorted(e.vehicle_id for e in o.entries) == list(grp.vehicle_ids)
            intra = sorted((r for r in recs if r.level == NegotiationRecord.LEVEL_INTRA_GROUP
                            and r.group_id == grp.group_id), key=lambda r: r.round)
            vps = [v for v in viewpoints if v.division_id == d and v.group_id == grp.group_id]
            if len(grp.vehicle_ids) == 1:
                assert intra == [] and vps == [], "a lone vehicle needs no negotiation"
                continue
            assert [r.round for r in intra] == list(range(1, len(intra) + 1)), (d, grp)
            assert intra[-1].settled and not any(r.settled for r in intra[:-1])
            assert all(r.reasoner == "rule" for r in intra)
            if not intra[0].pairs:
                assert vps == [], "no conflicting pair, nothing to give a viewpoint on"
                continue
            # Every member gave its viewpoint in round 1 on every pair; the record has the
            # transcript and decides every pair as the agreed order does.
            negotiated_pairs += len(intra[-1].pairs)
            assert sorted(v.vehicle_id for v in vps) == list(grp.vehicle_ids)
            assert all(v.round == 1 and len(v.decisions) == len(intra[0].pairs) for v in vps)
            assert intra[0].request.startswith("[classify]")
            position = {e.vehicle_id: i for i, e in enumerate(o.entries)}
            for p in intra[-1].pairs:
                assert p.vehicle_a < p.vehicle_b
                second = p.vehicle_b if p.decided_first == p.vehicle_a else p.vehicle_a
                assert position[p.decided_first] < position[second]
                assert 0.0 <= p.a_first_share <= 1.0
        inter = [r for r in recs if r.level == NegotiationRecord.LEVEL_INTER_GROUP]
        if len(division.groups) > 1:
            assert inter and inter[-1].settled and inter[0].request.startswith("[global_order]"), d
        else:
            assert inter == []
    assert negotiated_pairs > 0, "the scene must make some group negotiate"


def test_pass_order_names_everyone_once_leader_first(client, episode):
    orders = {o.division_id: o for o in client.all("global")}
    divisions = {g.division_id: g for g in client.all("groups")}
    assert 1 in orders
    for d, o in orders.items():
        ids = [e.vehicle_id for e in o.entries]
        assert sorted(ids) == sorted(members(divisions[d])), (d, ids)
        assert o.source == PassOrder.SOURCE_INTER_GROUP
        group_of = {v: grp.group_id for grp in divisions[d].groups for v in grp.vehicle_ids}
        assert all(e.group_id == group_of[e.vehicle_id] for e in o.entries)
    ids = [e.vehicle_id for e in orders[1].entries]
    assert ids.index("cav0") < ids.index("cav2"), "cav2 follows cav0 on the same lane"


def test_one_command_per_driving_vehicle_each_step(client, episode):
    commands = client.all("commands")
    for step, driving in enumerate(episode):
        mine = [c for c in commands if c.step == step]
        assert len(mine) == 1, f"step {step}: {len(mine)} command arrays"
        ids = [c.vehicle_id for c in mine[0].commands]
        assert sorted(ids) == driving and len(ids) == len(set(ids))
        assert all(math.isfinite(c.acceleration) and -6.0 <= c.acceleration <= 3.0 for c in mine[0].commands)
    assert client.warnings() == [], "a clean episode warns about nothing"


def test_bad_input_is_logged_and_ignored(graph, client, env, episode):
    step = STEPS
    since = len(client.all("rosout"))
    good = lambda: convert.states_msg(env.vehicle_states(), step, env.time)
    nan = good()
    nan.vehicles[0].x = math.nan
    dup = good()
    dup.vehicles[1].id = dup.vehicles[0].id
    ghost = good()
    ghost.vehicles.append(VehicleState(id="ghost", route_id="x:nowhere"))
    empty = good()
    empty.vehicles = []
    for bad in (nan, dup, ghost, empty):
        client.pub_states.publish(bad)
    division = max(g.division_id for g in client.all("groups"))
    client.pub_viewpoint.publish(PassOrderViewpoint(vehicle_id="ghost", division_id=division, group_id=0, round=1))
    client.pub_local.publish(PassOrder(division_id=division, source=PassOrder.SOURCE_INTRA_GROUP,
                                       entries=[PassOrderEntry(vehicle_id="ghost", group_id=0)],
                                       decided_by="ghost"))

    def warned_about_everything():
        w = "\n".join(client.warnings(since))
        return all(s in w for s in ("not finite", "duplicate vehicle id", "x:nowhere", "viewpoint of \"ghost\"",
                                    "not one group's members"))

    client.wait_for("warnings on /rosout", warned_about_everything)
    assert not [c for c in client.all("commands") if c.step == step], "no answer to bad states"
    # The graph still works: the good states of that step get their commands.
    client.pub_states.publish(good())
    cmd = client.command_for(step)
    assert sorted(c.vehicle_id for c in cmd.commands) == sorted(s.id for s in env.vehicle_states() if not s.crashed)
    assert all(c.vehicle_id != "ghost" for m in client.all("commands") for c in m.commands)
    assert graph.dead_node() is None, "no node died"

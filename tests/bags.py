"""Reading a recorded episode back with independent PyPI readers, and checking it against
the bridge's episode summary (its --out JSON)."""

from __future__ import annotations

from pathlib import Path

import pytest

# Topics every recorded I&IGN episode has: the bridge's, the planner's and the negotiation's.
EPISODE_TOPICS = {
    "/clock", "/v2x/map", "/v2x/vehicle_states", "/v2x/episode_status", "/v2x/acceleration_commands",
    "/v2x/groups", "/v2x/pass_order", "/v2x/negotiation/records",
}
RUST_NODES = {"group_divider", "vehicle_agent", "rsu_negotiator", "action_planner", "graph_visualizer"}


def read_with_rosbags(bag: Path) -> tuple[dict[str, list], dict[str, int]]:
    """Every message of the bag directory by topic, in log-time order, deserialised by
    `rosbags` with the definitions stored in the bag; and the per-topic counts of the
    bag's metadata."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        messages = {c.topic: [] for c in reader.connections}
        for conn, _t, raw in reader.messages():
            messages[conn.topic].append(reader.deserialize(raw, conn.msgtype))
        counts = {c.topic: c.msgcount for c in reader.connections}
    return messages, counts


def read_with_mcap(mcap_file: Path) -> tuple[dict[str, list], dict[str, int]]:
    """Every message of the MCAP file by topic, in log-time order, decoded by
    `mcap-ros2-support` from the file's schemas; and the per-channel counts of its
    statistics record."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        counts = {summary.channels[i].topic: n for i, n in summary.statistics.channel_message_counts.items()}
        messages = {c.topic: [] for c in summary.channels.values()}
        for _schema, channel, _message, decoded in reader.iter_decoded_messages(log_time_order=True):
            messages[channel.topic].append(decoded)
    return messages, counts


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def check_episode(messages: dict[str, list], counts: dict[str, int], summary: dict) -> None:
    """The bag holds the episode the bridge summarised: every step's clock, states and
    status, the commands it received, the trajectories it reported, and every Rust
    node's shutdown line (the recorder was stopped after them)."""
    assert EPISODE_TOPICS <= set(messages), EPISODE_TOPICS - set(messages)
    assert counts == {t: len(m) for t, m in messages.items()}
    steps = summary["steps"]
    assert steps > 0

    # The bridge publishes clock, states and status once per step and once at the end.
    states, status, clock = (messages[t] for t in ("/v2x/vehicle_states", "/v2x/episode_status", "/clock"))
    assert [m.step for m in states] == list(range(steps + 1))
    assert [m.step for m in status] == list(range(steps + 1))
    clock_s = [m.clock.sec + 1e-9 * m.clock.nanosec for m in clock]
    assert clock_s == pytest.approx([stamp_s(m) for m in states])
    assert stamp_s(states[-1]) == pytest.approx(summary["sim_time"])
    end = status[-1]
    assert end.done and not any(m.done for m in status[:-1])
    assert sorted(end.cleared_ids) == sorted(summary["cleared"])
    assert sorted(end.crashed_ids) == sorted(summary["crashed"])
    assert all(m.seed == summary["seed"] for m in status)

    # Every command message the bridge received, one answering each step at least.
    commands = messages["/v2x/acceleration_commands"]
    assert len(commands) == summary["bridge"]["command_messages"]
    assert set(range(steps)) <= {m.step for m in commands}
    ids = {v["id"] for v in summary["vehicles"]}
    assert {c.vehicle_id for m in commands for c in m.commands} <= ids

    # The states are the trajectories of the summary (rounded there to 4 decimals); the
    # sample of the step a vehicle cleared the intersection is its last, and the states of
    # that step no longer list it.
    dt = summary["dt"]
    by_step = {m.step: {v.id: v for v in m.vehicles} for m in states}
    for v in summary["vehicles"]:
        traj = v["trajectory"]
        samples = list(zip((round(t / dt) for t in traj["t"]), traj["x"], traj["y"], traj["speed"]))
        if v["cleared_t"] is not None:
            assert round(v["cleared_t"] / dt) == samples.pop()[0], v["id"]
        listed = [step for step, vehicles in by_step.items() if v["id"] in vehicles]
        assert listed == [s[0] for s in samples], v["id"]
        for step, x, y, speed in samples:
            state = by_step[step][v["id"]]
            assert (state.x, state.y, state.speed) == pytest.approx((x, y, speed), abs=1e-3), (v["id"], step)

    assert len(messages["/v2x/map"]) == 1
    assert len(messages["/v2x/map"][0].routes) == len(summary["routes"])

    # Every Rust node said goodbye on /rosout before the recorder stopped.
    logs = messages.get("/rosout", [])
    said_bye = {m.name for m in logs if m.msg.startswith("shutting down")}
    assert RUST_NODES <= said_bye, RUST_NODES - said_bye


# visualization_msgs/Marker and diagnostic_msgs/DiagnosticStatus constants.
CUBE, TEXT_VIEW_FACING, SPHERE_LIST, LINE_STRIP = 1, 9, 7, 4
DELETEALL = 3
OK, WARN, ERROR = 0, 1, 2


def check_markers(messages: dict[str, list]) -> None:
    """/v2x/markers draws every step: one array per states message with the same stamp, a
    DELETEALL first, one box and one label per vehicle of those states, boxes coloured by
    the group of that step's /v2x/groups (one colour per group, different groups different
    colours), the lanes of the map and the order text."""
    states = {stamp_s(m): m for m in messages["/v2x/vehicle_states"]}
    groups = {m.step: m for m in messages["/v2x/groups"]}
    arrays = messages["/v2x/markers"]
    assert arrays, "no markers"
    stamps = [stamp_s(a.markers[0]) for a in arrays]
    assert len(set(stamps)) == len(stamps), "a step drawn twice"
    assert set(stamps) <= set(states)
    # Every step with a division is drawn (the last states may end the episode before
    # their division is published).
    drawn_steps = {states[t].step for t in stamps}
    assert {s for s in groups if s in {m.step for m in states.values()}} <= drawn_steps
    routes = len(messages["/v2x/map"][0].routes)
    for array in arrays:
        first, rest = array.markers[0], array.markers[1:]
        assert first.action == DELETEALL
        assert all(m.header.frame_id == "map" for m in rest)
        step_states = states[stamp_s(first)]
        ids = [v.id for v in sorted(step_states.vehicles, key=lambda v: v.id)]
        boxes = [m for m in rest if m.ns == "vehicles"]
        assert [m.type for m in boxes] == [CUBE] * len(ids)
        labels = [m.text.split()[0] for m in rest if m.ns == "labels" and m.type == TEXT_VIEW_FACING]
        assert labels == ids
        assert sum(1 for m in rest if m.ns == "lanes" and m.type == LINE_STRIP) == routes
        assert [m.ns for m in rest if m.ns == "order"] == ["order"]
        division = groups[step_states.step]
        colour = {vid: (b.color.r, b.color.g, b.color.b) for vid, b in zip(ids, boxes)}
        by_group = [{colour[v] for v in g.vehicle_ids if v in colour} for g in division.groups]
        assert all(len(c) == 1 for c in by_group if c), by_group
        present = [c.pop() for c in by_group if c]
        assert len(set(present)) == len(present), "two groups share a colour"
    # The RSU's order shows up: some label carries a global rank.
    assert any("#" in m.text for a in arrays for m in a.markers if m.ns == "labels")
    assert any(m.ns == "conflicts" and m.type == SPHERE_LIST and m.points for a in arrays for m in a.markers)


def check_diagnostics(messages: dict[str, list], vehicles: int) -> None:
    """/diagnostics: every node (the Rust nodes, one agent per vehicle, the bridge) reported
    its inputs and its decisions (the bridge: its fail-safe) with a known level; a healthy
    rule-reasoner episode has no ERROR, no deadline miss and no rejected message."""
    statuses = [s for a in messages["/diagnostics"] for s in a.status]
    names = {s.name for s in statuses}
    nodes = {"/group_divider", "/rsu_negotiator", "/action_planner", "/graph_visualizer"}
    for node in nodes:
        assert {f"{node}: inputs", f"{node}: decisions"} <= names, (node, sorted(names))
    assert "/action_planner: commands" in names
    agents = {s.hardware_id for s in statuses if s.hardware_id.endswith("/vehicle_agent")}
    assert len(agents) == vehicles, agents
    assert {"/sim_bridge: inputs", "/sim_bridge: fail-safe"} <= names, sorted(names)
    for s in statuses:
        level = s.level if isinstance(s.level, int) else s.level[0]
        assert level in (OK, WARN), (s.name, level, s.message)
        values = {kv.key: kv.value for kv in s.values}
        if s.name.endswith(": decisions") or s.name.endswith(": fail-safe"):
            assert values["deadline misses"] == "0", (s.name, values)
            assert values["rejected messages"] == "0", (s.name, values)
    planner_inputs = [s for s in statuses if s.name == "/action_planner: inputs"]
    assert any(s.level in (OK, b"\x00") for s in planner_inputs)
    assert all("/v2x/vehicle_states age [s]" in {kv.key for kv in s.values} for s in planner_inputs)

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
RUST_NODES = {"group_divider", "vehicle_agent", "rsu_negotiator", "action_planner"}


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

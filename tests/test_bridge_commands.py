"""Tests of the bridge's command collection (pure Python, no ROS)."""

import math

import pytest
from v2x_bridge.commands import CommandBuffer


def test_lockstep_completes_only_with_every_driving_vehicle_for_the_step():
    buf = CommandBuffer()
    assert not buf.complete(["a", "b"])
    assert buf.offer(0, [("a", 1.0)], ["a", "b"]) == []
    assert not buf.complete(["a", "b"]) and buf.missing(["a", "b"]) == ["b"]
    buf.offer(0, [("b", -1.0)], ["a", "b"])
    assert buf.complete(["a", "b"])
    assert buf.take(["a", "b"]) == {"a": 1.0, "b": -1.0}
    assert buf.step == 1 and not buf.complete(["a", "b"]) and buf.defaulted == 0


def test_later_message_for_the_same_step_overrides():
    buf = CommandBuffer()
    buf.offer(0, [("a", 1.0)], ["a"])
    buf.offer(0, [("a", 2.0)], ["a"])
    assert buf.take(["a"]) == {"a": 2.0}


def test_wrong_steps_unknown_ids_and_non_finite_values_are_ignored():
    buf = CommandBuffer(step=3)
    assert "stale_step" in buf.offer(2, [("a", 1.0), ("b", 1.0)], ["a", "b"])[0]
    assert "future_step" in buf.offer(4, [("a", 1.0)], ["a", "b"])[0]
    problems = buf.offer(3, [("ghost", 1.0), ("a", math.nan), ("b", math.inf), ("b", 0.5)], ["a", "b"])
    assert len(problems) == 3
    assert dict(buf.ignored) == {"stale_step": 2, "future_step": 1, "unknown_vehicle": 1, "non_finite": 2}
    assert buf.pending == {"b": 0.5}


def test_missing_commands_hold_the_previous_one_or_brake():
    hold = CommandBuffer(on_missing="hold", brake=-3.0)
    hold.offer(0, [("a", 1.5)], ["a", "b"])
    assert hold.take(["a", "b"]) == {"a": 1.5, "b": -3.0}  # b never had one: brake
    assert hold.take(["a", "b"]) == {"a": 1.5, "b": -3.0}
    assert hold.defaulted == 3
    brake = CommandBuffer(on_missing="brake", brake=-2.0)
    brake.offer(0, [("a", 1.5)], ["a"])
    brake.take(["a"])
    assert brake.take(["a"]) == {"a": -2.0} and brake.defaulted == 1


def test_realtime_keeps_the_latest_command_whatever_its_step():
    buf = CommandBuffer(lockstep=False)
    buf.offer(7, [("a", 1.0)], ["a"])
    assert buf.take(["a"]) == {"a": 1.0}
    assert buf.take(["a"]) == {"a": 1.0} and buf.defaulted == 0
    buf.offer(0, [("a", -1.0)], ["a"])
    assert buf.take(["a"]) == {"a": -1.0}


def test_bad_settings_are_rejected():
    with pytest.raises(ValueError):
        CommandBuffer(on_missing="coast")
    with pytest.raises(ValueError):
        CommandBuffer(brake=1.0)

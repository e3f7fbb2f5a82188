"""The bridge's /diagnostics levels (bridge_py/v2x_bridge/health.py): the same thresholds as
the Rust nodes (docs/NODES.md, "Diagnostics"). No DDS but for the message test."""

import pytest

from v2x_bridge.health import ERROR, ERROR_COUNT, INPUT_ERROR, INPUT_WARN, OK, WARN, WINDOW, Counters, Health, Status


def by_component(statuses):
    return {s.component: s for s in statuses}


def test_the_command_age_counts_from_step_0_and_warns_then_errs():
    h = Health(cav=True)
    assert by_component(h.report(0.0, Counters()))["inputs"].level == OK  # nothing published yet
    h.step_published(10.0)
    assert by_component(h.report(10.0 + INPUT_WARN, Counters()))["inputs"].level == OK
    late = by_component(h.report(10.0 + INPUT_WARN + 0.01, Counters()))["inputs"]
    assert late.level == WARN and "late by" in late.message
    h.commands_arrived(13.0)
    assert by_component(h.report(13.5, Counters()))["inputs"].level == OK
    assert by_component(h.report(13.0 + INPUT_ERROR + 0.01, Counters()))["inputs"].level == ERROR
    # IDM: no commands are expected.
    idm = Health(cav=False)
    idm.step_published(0.0)
    assert by_component(idm.report(100.0, Counters()))["inputs"].level == OK


def test_misses_rejections_and_manoeuvres_count_within_the_window_only():
    h = Health(cav=False)
    assert by_component(h.report(0.0, Counters()))["fail-safe"].level == OK
    one = by_component(h.report(1.0, Counters(deadline_misses=1, rejected=2)))["fail-safe"]
    assert one.level == WARN and "1 deadline(s) missed" in one.message
    assert dict(one.values)["rejected messages"] == "2"
    many = by_component(h.report(2.0, Counters(deadline_misses=ERROR_COUNT, rejected=2)))["fail-safe"]
    assert many.level == ERROR and many.message == f"{ERROR_COUNT} deadlines missed in {int(WINDOW)} s"
    # Long after, with nothing new: OK again, the totals kept.
    calm = by_component(h.report(2.0 + 3 * WINDOW, Counters(deadline_misses=ERROR_COUNT, rejected=2)))["fail-safe"]
    assert calm.level == OK, calm
    assert dict(calm.values)["deadline misses"] == str(ERROR_COUNT)
    mrm = by_component(h.report(3.0 + 3 * WINDOW, Counters(deadline_misses=ERROR_COUNT, rejected=2,
                                                           mrm_vehicle_steps=4)))["fail-safe"]
    assert mrm.level == WARN and "minimal-risk" in mrm.message


def test_the_message_names_each_status_after_the_node():
    pytest.importorskip("diagnostic_msgs.msg")
    from builtin_interfaces.msg import Time

    from v2x_bridge.health import diagnostics_msg

    m = diagnostics_msg(Time(sec=2), "/sim_bridge", [Status(WARN, "inputs", "late", [("k", "v")])])
    (s,) = m.status
    assert (s.name, s.hardware_id, s.level, s.message) == ("/sim_bridge: inputs", "/sim_bridge", bytes([WARN]), "late")
    assert (s.values[0].key, s.values[0].value) == ("k", "v")
    assert m.header.stamp.sec == 2

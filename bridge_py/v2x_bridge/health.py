"""The bridge's health on ``/diagnostics`` (docs/NODES.md, "Diagnostics"), with the same
levels and thresholds as the Rust nodes (``nodes/graph/src/health.rs``):

- ``sim_bridge: inputs``: the age of the newest command array (cav mode, once a step has
  been published): WARN above ``INPUT_WARN`` s, ERROR above ``INPUT_ERROR`` s;
- ``sim_bridge: fail-safe``: step timeouts (lock-step) and missed steps (real time) are
  deadline misses, ignored commands are rejected messages, and vehicle-steps of minimal-risk
  manoeuvre are fallbacks: any of them within the last ``WINDOW`` s is WARN,
  ``ERROR_COUNT`` or more deadline misses there ERROR.

Plain code with the clock passed in; ``diagnostics_msg`` alone needs the ROS messages.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

INPUT_WARN = 2.0  # [s]
INPUT_ERROR = 10.0  # [s]
WINDOW = 10.0  # [s]
ERROR_COUNT = 3

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


@dataclass(frozen=True)
class Counters:
    """The bridge's running totals at one moment."""

    deadline_misses: int = 0  # lock-step timeouts + real-time missed steps
    rejected: int = 0  # ignored command entries
    mrm_vehicle_steps: int = 0
    command_messages: int = 0


@dataclass(frozen=True)
class Status:
    level: int
    component: str
    message: str
    values: list[tuple[str, str]] = field(default_factory=list)


def _assess(component: str, findings: list[tuple[int, str]], ok: str, values) -> Status:
    if not findings:
        return Status(OK, component, ok, values)
    level = max(level for level, _ in findings)
    return Status(level, component, "; ".join(m for lv, m in findings if lv == level), values)


class Health:
    """Keeps enough history to count what happened within the last ``WINDOW`` s."""

    def __init__(self, cav: bool):
        self.cav = cav
        self.history: deque[tuple[float, Counters]] = deque()
        self.last_command: float | None = None  # [s monotonic]
        self.running_since: float | None = None  # when step 0 went out

    def commands_arrived(self, now: float) -> None:
        self.last_command = now

    def step_published(self, now: float) -> None:
        if self.running_since is None:
            self.running_since = now

    def _recent(self, now: float, c: Counters) -> Counters:
        """The increase of every counter over the last WINDOW s (since the newest
        snapshot at least WINDOW old, or since the start)."""
        self.history.append((now, c))
        while len(self.history) > 1 and now - self.history[1][0] >= WINDOW:
            self.history.popleft()
        t0, base = self.history[0]
        if now - t0 < WINDOW:
            base = Counters()
        return Counters(*(getattr(c, f) - getattr(base, f) for f in Counters.__dataclass_fields__))

    def report(self, now: float, c: Counters) -> list[Status]:
        recent = self._recent(now, c)
        findings, values = [], [("command messages", str(c.command_messages))]
        since = self.last_command if self.last_command is not None else self.running_since
        if self.cav and since is not None:
            age = now - since
            values.append(("/v2x/acceleration_commands age [s]", f"{age:.3f}"))
            if age > INPUT_ERROR:
                findings.append((ERROR, f"/v2x/acceleration_commands silent for {age:.1f} s"))
            elif age > INPUT_WARN:
                findings.append((WARN, f"/v2x/acceleration_commands late by {age:.1f} s"))
        inputs = _assess("inputs", findings, "inputs current", values)

        w = int(WINDOW)
        findings = []
        if recent.deadline_misses >= ERROR_COUNT:
            findings.append((ERROR, f"{recent.deadline_misses} deadlines missed in {w} s"))
        elif recent.deadline_misses:
            findings.append((WARN, f"{recent.deadline_misses} deadline(s) missed in {w} s"))
        if recent.rejected:
            findings.append((WARN, f"{recent.rejected} command(s) rejected in {w} s"))
        if recent.mrm_vehicle_steps:
            findings.append((WARN, f"{recent.mrm_vehicle_steps} vehicle-step(s) of minimal-risk manoeuvre in {w} s"))
        values = [("deadline misses", str(c.deadline_misses)), ("rejected messages", str(c.rejected)),
                  ("minimal-risk vehicle-steps", str(c.mrm_vehicle_steps))]
        return [inputs, _assess("fail-safe", findings, "every vehicle on a valid command", values)]


def diagnostics_msg(stamp, node: str, statuses: list[Status]):
    """The ``diagnostic_msgs/DiagnosticArray`` of ``statuses``, named ``"<node>: <component>"``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp = stamp
    for s in statuses:
        msg.status.append(DiagnosticStatus(
            level=bytes([s.level]), name=f"{node}: {s.component}", message=s.message, hardware_id=node,
            values=[KeyValue(key=k, value=v) for k, v in s.values]))
    return msg

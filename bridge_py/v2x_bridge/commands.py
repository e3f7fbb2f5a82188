"""Collecting the planner's acceleration commands for a step (pure, no ROS).

Lock-step: a step may advance once every vehicle that still drives (on the road and not
crashed) has a command *for that step*. Commands for other steps, for vehicles that are
not driving, or with a non-finite value are ignored and counted. When the wait times out,
each missing vehicle gets its previous command (``hold``) or the braking default
(``brake``; also used by ``hold`` for a vehicle that never had a command).

Real-time: the latest command of each vehicle is used whatever step it answered.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

MissingPolicy = Literal["hold", "brake"]


@dataclass
class CommandBuffer:
    lockstep: bool = True
    on_missing: MissingPolicy = "hold"
    brake: float = -3.0  # [m/s^2]
    step: int = 0
    pending: dict[str, float] = field(default_factory=dict)
    previous: dict[str, float] = field(default_factory=dict)
    ignored: Counter = field(default_factory=Counter)  # reason -> count
    defaulted: int = 0  # vehicle-steps that got a default command

    def __post_init__(self) -> None:
        if self.on_missing not in ("hold", "brake"):
            raise ValueError(f"on_missing must be 'hold' or 'brake', got {self.on_missing!r}")
        if not (math.isfinite(self.brake) and self.brake <= 0):
            raise ValueError(f"brake must be a finite value <= 0, got {self.brake}")

    def offer(self, step: int, commands: Iterable[tuple[str, float]], driving: Sequence[str]) -> list[str]:
        """Takes one command message; returns a description of each ignored entry."""
        problems = []
        if self.lockstep and step != self.step:
            reason = "stale_step" if step < self.step else "future_step"
            n = sum(1 for _ in commands)
            self.ignored[reason] += n
            return [f"{n} command(s) for step {step} while at step {self.step} ({reason})"]
        live = set(driving)
        for vid, acc in commands:
            if vid not in live:
                self.ignored["unknown_vehicle"] += 1
                problems.append(f"command for vehicle {vid!r}, which is not driving")
            elif not math.isfinite(acc):
                self.ignored["non_finite"] += 1
                problems.append(f"non-finite acceleration {acc} for {vid!r}")
            else:
                self.pending[vid] = acc
        return problems

    def complete(self, driving: Sequence[str]) -> bool:
        return all(v in self.pending for v in driving)

    def missing(self, driving: Sequence[str]) -> list[str]:
        return [v for v in driving if v not in self.pending]

    def take(self, driving: Sequence[str]) -> dict[str, float]:
        """The commands to apply now for the ``driving`` vehicles (defaults for the
        missing ones, counted); then moves to the next step."""
        out = {}
        for v in driving:
            if v in self.pending:
                out[v] = self.pending[v]
            else:
                self.defaulted += 1
                out[v] = self.previous.get(v, self.brake) if self.on_missing == "hold" else self.brake
            self.previous[v] = out[v]
        self.step += 1
        if self.lockstep:
            self.pending = {}
        return out

"""``none``: always go. Robots avoid walls (their planner) but not each other."""

from __future__ import annotations

from swarm.policies import GO, Decision, Entry, Observation


class NoPolicy:
    name = "none"
    reach_m = 0.0

    def decide(self, obs: Observation) -> Decision:
        return GO

    def reset(self, *, seed: int | None = None) -> None:
        pass


POLICY = Entry("none", lambda _arg: NoPolicy(), key="n", help="always go")

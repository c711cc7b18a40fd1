"""The two independent families of simulated users, by name.

``a``: :class:`tradedctl.intent.users.SimulatedUser` (one skewed bell-shaped
reach, beta-function time warp, palm turning in the first half);
``b``: :class:`tradedctl.intent.users_b.SimulatedUserB` (overlapping
minimum-jerk sub-movements via a pre-grasp point, pauses, late palm turn).
"""
from __future__ import annotations

FAMILIES = ("a", "b")


def make_user(family: str, kind: str = "normal", seed: int = 0, mapping=None):
    """A simulated user of ``family`` (a | b) and ``kind`` (normal | noisy | biased)."""
    if family == "a":
        from tradedctl.intent.users import SimulatedUser
        return SimulatedUser(kind, seed, mapping=mapping)
    if family == "b":
        from tradedctl.intent.users_b import SimulatedUserB
        return SimulatedUserB(kind, seed, mapping=mapping)
    raise ValueError(f"unknown user family {family!r}; known: {FAMILIES}")

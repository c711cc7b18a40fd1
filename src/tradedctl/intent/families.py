"""The two independent families of simulated users, by name.

``a``: :class:`tradedctl.intent.users.SimulatedUser` (one skewed bell-shaped
reach, beta-function time warp, palm turning in the first half);
``b``: :class:`tradedctl.intent.users_b.SimulatedUserB` (overlapping
minimum-jerk sub-movements via a pre-grasp point, pauses, late palm turn);
``c``: a held-out condition, family B's motion model with persons drawn from
wider ranges (:meth:`tradedctl.intent.users_b.PersonB.draw_wide`): for
testing only, never trained on or used in a choice (session 10: but see ``d``);
``d``: a held-out condition made in session 10, family A's motion model with persons
drawn from wider ranges (:meth:`tradedctl.intent.users.Person.draw_wide`), for testing
only. Session 10 trains a model on family B *and* family c's wide draw (``train_set
--families b c``), for which c is no longer held out; ``d`` is held out for every model.
"""
from __future__ import annotations

FAMILIES = ("a", "b", "c", "d")


def make_user(family: str, kind: str = "normal", seed: int = 0, mapping=None):
    """A simulated user of ``family`` (a | b | c | d) and ``kind`` (normal | noisy | biased)."""
    if family == "a":
        from tradedctl.intent.users import SimulatedUser
        return SimulatedUser(kind, seed, mapping=mapping)
    if family == "b":
        from tradedctl.intent.users_b import SimulatedUserB
        return SimulatedUserB(kind, seed, mapping=mapping)
    if family == "c":
        import numpy as np
        from tradedctl.intent.users_b import PersonB, SimulatedUserB
        seed_c = int(seed) + 500000       # its own random streams, not family B's person of this seed
        return SimulatedUserB(kind, seed_c, mapping=mapping, family="c",
                              person=PersonB.draw_wide(np.random.default_rng([seed_c, 21])))
    if family == "d":
        import numpy as np
        from tradedctl.intent.users import Person, SimulatedUser
        seed_d = int(seed) + 700000       # its own random streams, not family A's person of this seed
        return SimulatedUser(kind, seed_d, mapping=mapping, family="d",
                             person=Person.draw_wide(np.random.default_rng([seed_d, 31])))
    raise ValueError(f"unknown user family {family!r}; known: {FAMILIES}")

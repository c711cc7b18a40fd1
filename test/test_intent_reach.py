"""The reach-extent goal-geometry term (session 9, setmodel.REACH_TERMS): causal, the same in streaming
and batch, and the same for one minimum-jerk reach played at two speeds."""
import numpy as np
import pytest

from tradedctl.intent import dataset, setmodel as sm
from tradedctl.intent.hand import FRAME_RATE
from tradedctl.intent.layout import random_layout
from tradedctl.intent.predictor import IntentPredictor, predict_set
from tradedctl.intent.users_b import SimulatedUserB

D = 0.35                                     # m, the reach
REST = np.array([0.35, 0.05, 0.25])          # m, base frame: where the palm rests
U = np.array([0.8, -0.6, 0.0])               # the reach's direction (unit)


def _min_jerk_reach(T, rest=0.6, hold=0.6, seed=0):
    """Base-frame arrays of a rest, a minimum-jerk reach of D over T s (Flash & Hogan 1985) and a
    hold, at 180 Hz, with 1 mm jitter -> palm, normal, direction, grab, onset row."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round((rest + T + hold) * FRAME_RATE))) / FRAME_RATE
    tau = np.clip((t - rest) / T, 0.0, 1.0)
    s = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
    palm = REST + s[:, None] * D * U + rng.normal(0, 0.001, (len(t), 3))
    normal = np.repeat([[0.0, 0.0, -1.0]], len(t), 0)
    direction = np.repeat([[1.0, 0.0, 0.0]], len(t), 0)
    return palm, normal, direction, np.zeros(len(t)), int(round(rest * FRAME_RATE))


def _objects():
    """Object 0 at the reach's end (its top aim point where the palm stops), object 1 nearer
    (0.7 of the way, 35 deg off), origins in the base frame."""
    c, s = np.cos(np.radians(35)), np.sin(np.radians(35))
    u1 = np.array([c * U[0] - s * U[1], s * U[0] + c * U[1], 0.0])
    return np.array([REST + D * U, REST + 0.7 * D * u1]) - sm.AIMS[0]


def _features(T):
    palm, normal, direction, grab, onset = _min_jerk_reach(T)
    ref = sm.running_reference(palm, normal, direction, grab)
    hand, objects = sm.window_features(palm, normal, direction, grab, _objects(), ref)
    return hand, objects, onset


def test_extent_is_causal_streams_as_in_batch_and_does_not_depend_on_the_tempo():
    out = {}
    for T in (1.2, 2.4):
        hand, objects, onset = _features(T)
        R = sm.reach_state(hand)
        # causal: a prefix gives the prefix's rows; the tracker, one row at a time, the same numbers
        k = onset + int(0.7 * T * FRAME_RATE)
        np.testing.assert_array_equal(sm.reach_state(hand[:k]), R[:k])
        tr = sm.ReachTracker()
        np.testing.assert_array_equal(np.array([tr.update(h) for h in hand]), R)
        # unknown at rest and before the speed has peaked (the peak is half way in time)
        assert np.isnan(R[:onset + int(0.5 * T * FRAME_RATE), 0]).all()
        g = sm.goal_geometry(objects, None, ("extent",), hand, R)[..., 0]
        assert (g[np.isnan(R[:, 0])] == 0).all()
        rows = [onset + int(f * T * FRAME_RATE) for f in (0.75, 0.8, 0.9, 1.0)] + [len(hand) - 1]
        v = 6 * np.linalg.norm(hand[:, sm.COL_DISP_SIXTH], axis=1) / sm.MAG
        peak = onset + int(0.5 * T * FRAME_RATE) + sm.LAGS[0] // 2     # the 1/6 s window's middle at the peak
        out[T] = R[rows, 0], g[rows], v[peak]
    (E1, g1, v1), (E2, g2, v2) = out[1.2], out[2.4]
    assert v1 / v2 == pytest.approx(2.0, rel=0.05)        # the speed halves at half the tempo ...
    np.testing.assert_allclose(E1, E2, rtol=0.02)           # ... the extent does not
    np.testing.assert_allclose(E1, D, rtol=0.05)            # the reach's length, from its phase
    np.testing.assert_allclose(g1, g2, atol=0.01)
    assert (g1[:, 0] > g1[:, 1] + 0.05).all()               # the far object, not the nearer one


def test_extent_terms_need_the_reach_state_and_are_no_network_input():
    hand, objects, _ = _features(1.2)
    with pytest.raises(ValueError, match="reach"):
        sm.goal_geometry(objects, None, ("progress", "extent"), hand)
    with pytest.raises(ValueError, match="unknown geometry inputs"):
        sm.IntentSet(8, geometry_inputs=("extent",))
    assert not sm.needs_reach(None) and not sm.needs_reach({"terms": list(sm.GEOMETRY_TERMS)})


def test_predictor_with_an_extent_term_streams_as_in_batch():
    layout = random_layout(4, n=3)
    ep = SimulatedUserB("normal", 2207).episode(layout, layout.names[0], "top", seed=3)
    p = IntentPredictor("set", goal_rule="calibrated")
    assert not sm.needs_reach(p.geometry)                   # the committed metadata do not read it
    geo = dict(p.geometry)
    geo["terms"] = list(geo.get("terms", sm.GEOMETRY_TERMS_S6)) + ["extent"]
    geo["weights"] = list(geo["weights"]) + [3.0]
    p.geometry = geo
    got = [r for r in (p.update(f, layout.as_dict()) for f in ep.frames) if r is not None]
    seq = dataset.to_set_sequence(ep, p.mapping)
    po, _ = predict_set(p.model, seq, p.T_object, p.T_direction, geo)
    assert np.allclose(po, [r.object_probabilities for r in got], atol=1e-4)
    R = sm.reach_state(seq.hand)
    assert np.isfinite(R[:, 0]).any() and np.isnan(R[0, 0])  # known once the speed peaked, not at rest

"""The ``intent`` node's core: hand frames in, ``Intent`` out, with the one goal
rule (``intent.goal``, configured in config/intent.yaml) over the objects
still on the table. No subscriptions and no parameter server here: the script
passes the private parameters as a dict, a frames mapping (``ros.frames.TfFrames``
in the node; any ``{frame_id: T_base_frame}`` in a test), and the publisher;
pytest drives it with messages and no master.

Objects: the tracker's ObjectsState (``on_objects``), or the fixed
``object_positions`` param (base frame), which wins. An object absent from the
tracker output for ``object_timeout`` s (by message stamps) drops out of the
goal's candidates; the 3-object models (``mlp``, ``gru``) still get its last
position as input (``keep_missing``; unset: true for them, false for ``set``).
Bad frames are skipped, counted and logged (each reason once, then throttled).
"""
from __future__ import annotations

import threading
from typing import Callable

from tradedctl.intent.predictor import IntentPredictor
from tradedctl.ros.intent import (TrackedObjects, hand_msg_to_frame, intent_msg, objects_state_stamp,
                                  objects_state_to_positions, positions_from_param)
from tradedctl.ros.leap import LeapDecoder, human_to_frame


class IntentCore:
    def __init__(self, params: dict, frames, publish: Callable, diag=None,
                 log: Callable[[str], None] = lambda s: None, debug: Callable[[str], None] = lambda s: None,
                 now: Callable[[], float] = lambda: 0.0, keep_layout: Callable[[dict], None] = None):
        """``publish(Intent)``; ``diag``: a ``ros.health.NodeDiagnostics`` (or None);
        ``log`` warns once per reason, ``debug`` gets the repeats; ``now()`` is the
        fallback time of a frame without a stamp; ``keep_layout({name: [x, y, z]})`` is told the
        objects kept (``keep_missing``) whenever a new one appears, and ``params['known_objects']``
        seeds them, so that a respawned node has the layout's objects after a pick (the node
        keeps them in its ``~known_objects`` parameter). ValueError for a bad predictor config."""
        self.params, self.frames, self.publish, self.diag = dict(params or {}), frames, publish, diag
        self.log, self.debug, self.now = log, debug, now
        self.lock = threading.Lock()
        self.warned = set()
        self.pred = IntentPredictor.from_params(self.params)
        keep = self.params.get("keep_missing", None)
        keep = self.pred.n_objects == 3 if keep is None or keep == "" else bool(keep)
        self.tracked = TrackedObjects(float(self.params.get("object_timeout", 1.0)), keep)
        self.keep_layout = keep_layout
        if keep and self.params.get("known_objects"):
            try:
                self.tracked.update(positions_from_param(self.params["known_objects"]), 0.0)
            except ValueError as e:
                self.warn(f"known_objects ignored: {e}")
        self.positions, self.fixed = {}, False
        if self.params.get("object_positions") is not None:
            try:
                self.positions = positions_from_param(self.params["object_positions"])
                self.fixed = True
            except ValueError as e:
                self.warn(f"object_positions ignored: {e}")
        self.decoder = LeapDecoder()

    def summary(self) -> str:
        return (f"model {self.pred.kind}, goal rule {self.pred.rule.name} {self.pred.rule.to_dict()}, objects "
                f"{sorted(self.positions) if self.fixed else 'from topic'}")

    def warn(self, reason: str):
        if self.diag is not None:
            self.diag.error(reason)
            self.diag.count("inputs skipped")
        if reason not in self.warned:
            self.warned.add(reason)
            self.log(f"{reason} (logged once per reason)")
        else:
            self.debug(reason)

    def _tick(self, name):
        if self.diag is not None:
            self.diag.tick(name)

    # -- inputs ------------------------------------------------------------------
    def on_objects(self, msg):
        self._tick("objects")
        try:
            pos = objects_state_to_positions(msg, self.frames)
        except Exception as e:  # noqa: BLE001 - broken data must not kill the node
            self.warn(f"objects_state skipped: {e}")
            return
        stamp = objects_state_stamp(msg) or self.now()
        with self.lock:
            new = set(pos) - set(self.tracked.seen)
            self.tracked.update(pos, stamp)
            layout = {n: [float(x) for x in v[0]] for n, v in self.tracked.seen.items()}
        if new and self.tracked.keep_missing and self.keep_layout is not None:
            self.keep_layout(layout)

    def on_hand(self, msg):
        self._tick("hand")
        try:
            frame = hand_msg_to_frame(msg)
        except Exception as e:  # noqa: BLE001
            self.warn(f"hand frame skipped: {e}")
            return
        self.process(frame, msg.header)

    def on_leap(self, anymsg):
        self._tick("hand")
        try:
            human = self.decoder.decode(anymsg)
            frame = human_to_frame(human)
        except Exception as e:  # noqa: BLE001
            self.warn(f"leap_motion message skipped: {e}")
            return
        self.process(frame, human.header)

    def process(self, frame, header):
        """One hand frame -> one ``Intent`` (published), or a counted skip."""
        from std_msgs.msg import Header
        with self.lock:
            t = header.stamp.to_sec() or self.now()
            positions = self.positions if self.fixed else self.tracked.current(t)
            candidates = None if self.fixed else self.tracked.on_table(t)
            try:
                res = self.pred.update(frame, positions, candidates)
            except Exception as e:  # noqa: BLE001
                self.warn(f"frame skipped: {e}")
                return None
            if res is None:
                self.warn(f"frame skipped: {self.pred.last_skip}")
                return None
        m = intent_msg(res, Header(stamp=header.stamp, frame_id=header.frame_id))
        self.publish(m)
        return m

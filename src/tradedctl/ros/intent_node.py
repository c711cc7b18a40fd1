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

Hand frames are queued, not answered in the callback (session 11, issue 13): each is queued
with the objects as they stand at its stamp, and one worker (``threaded``; the node) takes
whatever is queued, at most ``max_batch`` frames, through ``IntentPredictor.update_many``
(the set model's network and evidence as one batch, the goal rule frame by frame) and
publishes one ``Intent`` per frame, in order; a frame's age (s from its arrival here to its
Intent's publication) goes to /diagnostics (the Intent message is the contract's, unchanged). So a node that falls behind pays less a frame until it has caught up.
Over ``max_queue`` frames waiting, the oldest are dropped, counted on /diagnostics
(``frames dropped (behind)``) and logged; /diagnostics also shows the queue and the ages.
Without ``threaded`` (tests, scripts) each frame is answered before ``on_hand`` returns.
"""
from __future__ import annotations

import collections
import threading
import time
from typing import Callable

from tradedctl.intent.predictor import IntentPredictor
from tradedctl.ros.intent import (TrackedObjects, hand_msg_to_frame, intent_msg, objects_state_stamp,
                                  objects_state_to_positions, positions_from_param)
from tradedctl.ros.leap import LeapDecoder, human_to_frame


#: Frames waiting for the worker at most (param ``max_queue``): 2 s of 180 Hz hand frames. Past it
#: the oldest are dropped (counted, logged): a node that far behind would answer for a hand that has
#: long moved on. Not tuned: batched, the 4-member ensemble's frames waited 65 ms at most (12 frames;
#: ``ros.intent_pace``, session 11, load 5-7); one frame at a time it filled this queue.
MAX_QUEUE = 360
#: Frames answered in one batch at most (param ``max_batch``): 1 s of frames. The cost a frame falls
#: with the batch and levels off by then (``experiments.intent_cost``, session 11, ensemble, 3 / 7
#: objects, load 1.7-3.6: 1 frame 4.9 / 5.3 ms, 8: 1.2 / 1.4, 32: 0.75 / 1.06, 180: 0.65 / 0.71 ms).
#: A smaller bound gave no shorter lag (``ros.intent_pace --seed 0``, ensemble, load 2.0-2.6; 1 / 3 / 3
#: runs): max_batch 8 / 32 / 180, frame age median 7.2 / 7.2-12.2 / 7.8-21.5 ms, p99 15 / 17-40 / 29-49
#: ms, following the CPU share the process got (0.53-0.92), not the bound.
MAX_BATCH = 180
#: Seconds between two logged warnings of dropped frames (each drop is counted on /diagnostics).
DROP_LOG_PERIOD = 5.0


class IntentCore:
    def __init__(self, params: dict, frames, publish: Callable, diag=None,
                 log: Callable[[str], None] = lambda s: None, debug: Callable[[str], None] = lambda s: None,
                 now: Callable[[], float] = lambda: 0.0, keep_layout: Callable[[dict], None] = None,
                 threaded: bool = False, clock: Callable[[], float] = time.monotonic,
                 on_age: Callable = None):
        """``publish(Intent)``; ``diag``: a ``ros.health.NodeDiagnostics`` (or None);
        ``log`` warns once per reason, ``debug`` gets the repeats; ``now()`` is the
        fallback time of a frame without a stamp; ``keep_layout({name: [x, y, z]})`` is told the
        objects kept (``keep_missing``) whenever a new one appears, and ``params['known_objects']``
        seeds them, so that a respawned node has the layout's objects after a pick (the node
        keeps them in its ``~known_objects`` parameter). ``threaded``: a worker thread answers the
        queued hand frames (the node; :meth:`close` stops it); otherwise :meth:`on_hand` answers
        before it returns. ``clock``: wall-clock seconds for the age of each Intent (its frame's
        arrival to its publication: on /diagnostics, and told to ``on_age(Intent, age)``, a
        benchmark's hook; the Intent message itself is the contract's and carries no age).
        ValueError for a bad predictor config."""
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
        self.clock, self.on_age = clock, on_age
        self.max_queue = max(1, int(self.params.get("max_queue", MAX_QUEUE)))
        self.max_batch = max(1, int(self.params.get("max_batch", MAX_BATCH)))
        self.queue = collections.deque()
        self.cv = threading.Condition()        # guards the queue
        self.run_lock = threading.Lock()       # one caller of the predictor at a time
        self.dropped, self._drop_logged = 0, -float("inf")
        self.ages = collections.deque(maxlen=180)      # s, of the last Intents published
        self._stop, self.worker = False, None
        if threaded:
            self.worker = threading.Thread(target=self._work, daemon=True, name="intent worker")
            self.worker.start()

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
        self.submit(frame, msg.header)

    def on_leap(self, anymsg):
        self._tick("hand")
        try:
            human = self.decoder.decode(anymsg)
            frame = human_to_frame(human)
        except Exception as e:  # noqa: BLE001
            self.warn(f"leap_motion message skipped: {e}")
            return
        self.submit(frame, human.header)

    def submit(self, frame, header, answer: bool = None) -> list:
        """Queue one hand frame with the objects as they stand at its stamp (what a node that
        keeps up would give it). ``answer`` (None: unless a worker does): answer what is queued
        now (:meth:`drain`). Returns the Intents published before it returns."""
        arrived = self.clock()
        with self.lock:
            t = header.stamp.to_sec() or self.now()
            positions = self.positions if self.fixed else self.tracked.current(t)
            candidates = None if self.fixed else self.tracked.on_table(t)
        drop = 0
        with self.cv:
            self.queue.append((frame, header, positions, candidates, arrived))
            while len(self.queue) > self.max_queue:
                self.queue.popleft()
                drop += 1
            self.cv.notify()
        if drop:
            self._dropped(drop)
        answer = self.worker is None if answer is None else answer
        return self.drain() if answer else []

    def _dropped(self, n: int):
        self.dropped += n
        if self.diag is not None:
            self.diag.count("frames dropped (behind)", n)
        now = self.clock()
        if now - self._drop_logged >= DROP_LOG_PERIOD:
            self._drop_logged = now
            self.log(f"behind: dropped the oldest hand frame(s), {self.dropped} so far (more than "
                     f"max_queue = {self.max_queue} frames waiting)")

    def drain(self) -> list:
        """Answer every queued frame, in order, at most ``max_batch`` at a time: one ``Intent``
        published per usable frame, a counted skip for the others. Returns the Intents."""
        out = []
        with self.run_lock:
            while True:
                with self.cv:
                    batch = [self.queue.popleft() for _ in range(min(len(self.queue), self.max_batch))]
                    waiting = len(self.queue)
                if not batch:
                    return out
                out += self._answer(batch, waiting)

    def _answer(self, batch, waiting: int) -> list:
        from std_msgs.msg import Header
        try:
            results = self.pred.update_many([(f, p, c) for f, _, p, c, _ in batch])
            skips = self.pred.last_skips
        except Exception as e:  # noqa: BLE001 - broken data must not kill the node
            self.warn(f"frame skipped: {e}")
            return []
        msgs = []
        for (_, header, _, _, arrived), res, skip in zip(batch, results, skips):
            if res is None:
                self.warn(f"frame skipped: {skip}")
                continue
            m = intent_msg(res, Header(stamp=header.stamp, frame_id=header.frame_id))
            age = self.clock() - arrived
            self.publish(m)
            self.ages.append(age)
            if self.on_age is not None:
                self.on_age(m, age)
            msgs.append(m)
        if self.diag is not None and self.ages:
            a = sorted(self.ages)
            self.diag.value("frame age ms (median / max, last 180)",
                            f"{1e3 * a[len(a) // 2]:.1f} / {1e3 * a[-1]:.1f}")
            self.diag.value("frames queued", f"{waiting} (last batch {len(batch)})")
        return msgs

    def _work(self):
        while True:
            with self.cv:
                while not self.queue and not self._stop:
                    self.cv.wait()
                if self._stop:
                    return
            try:
                self.drain()
            except Exception as e:  # noqa: BLE001 - e.g. a publisher closed at shutdown
                self.warn(f"intent worker: {e}")

    def close(self):
        """Stop the worker (frames still queued are not answered)."""
        with self.cv:
            self._stop = True
            self.cv.notify()
        if self.worker is not None:
            self.worker.join(timeout=5.0)

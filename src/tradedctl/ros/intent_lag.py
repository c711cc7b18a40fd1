"""The intent-lag listener of ``scripts/intent_lag`` (see its docstring): the intent node's
lag and rate while the system runs; a benchmark tool, not a node of teleop.launch."""
import json
import os
import threading
import time

import numpy as np
import rospy

from tradedctl.msg import Hand, Intent


class Lag:
    def __init__(self):
        self.lock = threading.Lock()
        self.hand, self.intent, self.present = {}, {}, 0
        self.hand_t, self.intent_t, self.ros_lag = [], [], []
        rospy.Subscriber(rospy.get_param("~hand_topic", "/hand"), Hand, self.on_hand, queue_size=5000,
                         tcp_nodelay=True)
        rospy.Subscriber("/intent", Intent, self.on_intent, queue_size=5000, tcp_nodelay=True)
        self.done = False
        topic = rospy.get_param("~done_topic", "/traded_control/status")
        if topic:
            try:
                from tradedctl.msg import TradedControlStatus
                rospy.Subscriber(topic, TradedControlStatus, self.on_status, queue_size=5)
            except ImportError:
                pass

    def on_status(self, msg):
        if getattr(msg, "phase", "") == "done":
            self.done = True

    def on_hand(self, msg):
        now = time.time()
        with self.lock:
            self.hand_t.append(now)
            if msg.is_present:
                self.present += 1
                self.hand[msg.header.stamp.to_nsec()] = now

    def on_intent(self, msg):
        now = time.time()
        with self.lock:
            self.intent_t.append(now)
            self.intent[msg.header.stamp.to_nsec()] = now
            self.ros_lag.append((rospy.Time.now() - msg.header.stamp).to_sec())

    def summary(self):
        with self.lock:
            lags = np.array([self.intent[k] - self.hand[k] for k in self.intent if k in self.hand])
            ros_lag = np.array(self.ros_lag)

            def rate(ts):
                ts = np.asarray(ts)
                if len(ts) < 2:
                    return 0.0
                gaps = np.diff(ts)
                busy = gaps[gaps < 0.5].sum()       # time inside demonstrations (gaps > 0.5 s: between them)
                return float((gaps < 0.5).sum() / busy) if busy > 0 else 0.0
            pct = (lambda a, q: float(np.percentile(a, q)) if len(a) else float("nan"))
            return {"hand_frames": len(self.hand_t), "present_frames": self.present, "intents": len(self.intent_t),
                    "matched": int(len(lags)), "share_answered": len(lags) / max(self.present, 1),
                    "lag_ms_median": 1e3 * pct(lags, 50), "lag_ms_p95": 1e3 * pct(lags, 95),
                    "lag_ms_p99": 1e3 * pct(lags, 99), "lag_ms_max": 1e3 * float(lags.max()) if len(lags) else None,
                    "ros_lag_ms_median": 1e3 * pct(ros_lag, 50), "ros_lag_ms_p95": 1e3 * pct(ros_lag, 95),
                    "hand_rate_hz": rate(self.hand_t), "intent_rate_hz": rate(self.intent_t),
                    "load_avg": os.getloadavg()}


def main():
    import rosgraph
    while not rosgraph.is_master_online():      # started beside a launch: wait for its master
        time.sleep(0.5)
    rospy.init_node("intent_lag")
    lag = Lag()
    duration = float(rospy.get_param("~duration", 0.0))
    t0 = time.time()
    idle = float(rospy.get_param("~idle", 60.0))     # s without a hand frame after some: the episode is over
    while not rospy.is_shutdown() and not lag.done and (duration <= 0 or time.time() - t0 < duration):
        time.sleep(0.2)
        if lag.hand_t and time.time() - lag.hand_t[-1] > idle:
            break
    s = lag.summary()
    out = rospy.get_param("~out", "")
    if out:
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        with open(out, "w") as f:
            json.dump(s, f, indent=1)
    rospy.loginfo("intent_lag: %s", json.dumps(s))
    print("RESULT " + " ".join(f"{k}={v}" for k, v in s.items()), flush=True)

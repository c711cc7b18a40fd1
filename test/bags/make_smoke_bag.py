"""Writes test/bags/smoke_hand.bag: 10 /hand frames at 10 Hz, frames 0-3 with no hand.

Run: python test/bags/make_smoke_bag.py  (committed output; re-run to remake)."""
from pathlib import Path

from tradedctl.bagio import BagWriter, header


def main(path=Path(__file__).with_name("smoke_hand.bag")):
    with BagWriter(path) as bag:
        Hand, V3, P = bag.cls("tradedctl/Hand"), bag.cls("geometry_msgs/Vector3"), bag.cls("geometry_msgs/Point")
        import numpy as np
        for i in range(10):
            t = 1.0 + 0.1 * i
            msg = Hand(header=header(bag.ts, t, "leap", i), is_present=i >= 4, confidence=1.0,
                       roll=0.0, pitch=0.0, yaw=0.0, direction=V3(0.0, 0.0, -1.0),
                       normal=V3(0.0, -1.0, 0.0), grab_strength=0.1 * i, pinch_strength=0.0,
                       palm_velocity=np.zeros(3, dtype=np.float32), palm_center=P(0.0, 0.2 + 0.01 * i, 0.0))
            bag.write("/hand", "tradedctl/Hand", msg, t)
    return path


if __name__ == "__main__":
    print(main())

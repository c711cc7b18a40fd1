"""Bags written with rosbags read back with Debian's rosbag (md5s match catkin's)."""
import rosbag

from tradedctl.bagio import BagWriter, header
from tradedctl.msg import Hand


def test_written_bag_reads_back(tmp_path):
    path = tmp_path / "x.bag"
    with BagWriter(path) as bag:
        H, V3, P = bag.cls("tradedctl/Hand"), bag.cls("geometry_msgs/Vector3"), bag.cls("geometry_msgs/Point")
        import numpy as np
        for i in range(3):
            bag.write("/hand", "tradedctl/Hand",
                      H(header=header(bag.ts, 1 + i, "leap", i), is_present=True, confidence=0.5,
                        roll=0, pitch=0, yaw=0.25, direction=V3(0, 0, -1), normal=V3(0, -1, 0),
                        grab_strength=0, pinch_strength=0,
                        palm_velocity=np.array([1, 2, 3], np.float32), palm_center=P(0, 0.2, 0)), 1 + i)
    with rosbag.Bag(str(path)) as b:
        msgs = [m for _, m, _ in b.read_messages(topics=["/hand"])]
        conn_md5 = b.get_type_and_topic_info().topics["/hand"].msg_type
    assert len(msgs) == 3 and msgs[2].header.seq == 2
    assert abs(msgs[0].yaw - 0.25) < 1e-6 and list(msgs[0].palm_velocity) == [1, 2, 3]
    assert msgs[0]._md5sum == Hand._md5sum and conn_md5 == "tradedctl/Hand"

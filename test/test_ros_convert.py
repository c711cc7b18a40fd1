"""Message conversions (genpy classes only; no master needed)."""
import numpy as np
import pytest
from geometry_msgs.msg import Pose

from tradedctl import geometry as G
from tradedctl.ros import convert as C
from tradedctl.scene.camera import CameraModel


def test_pose_msg_roundtrip_and_bad_input():
    T = G.make_pose(G.rot_y(0.4), [0.1, -0.2, 0.9])
    assert np.allclose(C.msg_to_pose(C.pose_to_msg(T)), T)
    bad = Pose()
    bad.orientation.w = 2.0
    with pytest.raises(ValueError, match="unit quaternion"):
        C.msg_to_pose(bad)
    bad.orientation.w, bad.position.x = 1.0, float("nan")
    with pytest.raises(ValueError, match="NaN"):
        C.msg_to_pose(bad)


def test_depth_encodings():
    d = np.full((4, 5), 1.25, np.float32)
    d[0, 0] = np.nan
    back = C.depth_image_to_array(C.array_to_depth_image(d, "head_camera"))
    assert np.isnan(back[0, 0]) and np.allclose(back[1:], 1.25)
    m = C.array_to_depth_image(d, "head_camera")
    mm = np.full((4, 5), 1250, np.uint16)
    mm[1, 1] = 0
    m.encoding, m.step, m.data = "16UC1", 10, mm.tobytes()
    out = C.depth_image_to_array(m)
    assert np.isnan(out[1, 1]) and out[2, 2] == pytest.approx(1.25)
    m.encoding = "8UC1"
    with pytest.raises(ValueError, match="encoding"):
        C.depth_image_to_array(m)


def test_camera_info_roundtrip():
    cam = CameraModel()
    info = C.camera_info_msg(cam)
    cam2 = C.camera_from_info(info)
    assert np.allclose(cam.K, cam2.K) and (cam2.width, cam2.height) == (640, 480)


@pytest.mark.parametrize("K,size", [([0.0] * 9, (640, 480)), ([float("nan")] * 9, (640, 480)),
                                    ([500, 0, float("inf"), 0, 500, 240, 0, 0, 1], (640, 480)),
                                    ([500, 0, 320, 0, -500, 240, 0, 0, 1], (640, 480)),
                                    ([500, 0, 320, 0, 500, 240, 0, 0, 1], (0, 0))])
def test_camera_from_info_refuses_bad_intrinsics(K, size):
    """NaN fails every comparison: a NaN K was accepted and rebuilt the trackers' filters (probe #96/#97)."""
    from sensor_msgs.msg import CameraInfo
    with pytest.raises(ValueError, match="no valid intrinsics"):
        C.camera_from_info(CameraInfo(width=size[0], height=size[1], K=K))

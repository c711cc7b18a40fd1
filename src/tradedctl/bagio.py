"""Write ROS 1 bags from plain Python with ``rosbags`` (no master, no rospy).

Tests and data scripts make bags from code with this: the typestore knows
ROS Noetic's standard messages plus this package's ``msg/`` (and any extra
``.msg`` texts registered by the caller, e.g. ``leap_motion/Human``).
Debian's ``rosbag`` reads these bags back (the md5 sums match catkin's).

Example::

    with BagWriter("hand.bag") as bag:
        msg = bag.new("tradedctl/Hand", is_present=True, ...)
        bag.write("/hand", "tradedctl/Hand", msg, t_sec=1.0)
"""
from __future__ import annotations

from pathlib import Path

from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from tradedctl import PACKAGE_ROOT


def _full(msgtype: str) -> str:
    """``pkg/Type`` -> ``pkg/msg/Type`` (rosbags' names)."""
    parts = msgtype.split("/")
    return msgtype if len(parts) == 3 else f"{parts[0]}/msg/{parts[1]}"


def make_typestore(extra: dict | None = None):
    """Noetic typestore + tradedctl's messages + ``extra`` {``pkg/Type``: msg text}."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    types = {}
    for f in sorted((PACKAGE_ROOT / "msg").glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"tradedctl/msg/{f.stem}"))
    for name, text in (extra or {}).items():
        types.update(get_types_from_msg(text, _full(name)))
    ts.register(types)
    return ts


class BagWriter:
    """A ROS 1 bag being written; one connection per (topic, type)."""

    def __init__(self, path, extra_types: dict | None = None):
        self.path = Path(path)
        if self.path.exists():
            self.path.unlink()
        self.ts = make_typestore(extra_types)
        self._writer = Writer(self.path)
        self._conns = {}

    def __enter__(self):
        self._writer.open()
        return self

    def __exit__(self, *exc):
        self._writer.close()

    def cls(self, msgtype: str):
        """The rosbags dataclass of a message type (``pkg/Type``)."""
        return self.ts.types[_full(msgtype)]

    def write(self, topic: str, msgtype: str, msg, t_sec: float, latching: bool = False):
        key = (topic, msgtype)
        if key not in self._conns:
            self._conns[key] = self._writer.add_connection(
                topic, _full(msgtype), typestore=self.ts, latching=1 if latching else None)
        data = self.ts.serialize_ros1(msg, _full(msgtype))
        self._writer.write(self._conns[key], int(round(t_sec * 1e9)), data)


def stamp(ts, t_sec: float):
    """A ``builtin_interfaces/Time`` of the typestore at t seconds."""
    Time = ts.types["builtin_interfaces/msg/Time"]
    sec = int(t_sec)
    return Time(sec=sec, nanosec=int(round((t_sec - sec) * 1e9)))


def header(ts, t_sec: float, frame_id: str = "", seq: int = 0):
    Header = ts.types["std_msgs/msg/Header"]
    return Header(seq=seq, stamp=stamp(ts, t_sec), frame_id=frame_id)

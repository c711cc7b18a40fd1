"""tradedctl: traded-control teleoperation from hand gestures (library side, no rospy)."""
from pathlib import Path as _Path


def _package_root() -> _Path:
    # In a catkin devel space this file is exec'd from a generated __init__
    # whose __file__ lies in devel/; the source folder is on __path__.
    for p in list(globals().get("__path__", [])) + [_Path(__file__).parent]:
        if (_Path(p) / "geometry.py").is_file():
            return _Path(p).resolve().parents[1]
    raise ImportError("tradedctl: cannot find the package root")


#: Root of the catkin package (holds meshes/, models/, config/).
PACKAGE_ROOT = _package_root()

__version__ = "0.1.0"

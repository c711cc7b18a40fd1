"""House rule: only tradedctl.ros imports rospy; the library stays testable without a master."""
import re
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "tradedctl"


def test_only_the_ros_package_imports_rospy():
    pattern = re.compile(r"^\s*(import rospy\b|from rospy\b)", re.M)
    offenders = [str(p.relative_to(SRC)) for p in SRC.rglob("*.py")
                 if "ros" not in p.relative_to(SRC).parts[:1] and pattern.search(p.read_text())]
    assert offenders == [], f"rospy imported outside tradedctl/ros: {offenders}"

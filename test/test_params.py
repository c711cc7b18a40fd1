"""Strict parameters: an unknown key is an error naming it; the shipped configs
hold only keys that something reads. Strict JSON: no NaN in a result file."""
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from tradedctl.params import check_params, strict_json
from tradedctl.planning.config import PlannerConfig

CONFIG = Path(__file__).resolve().parents[1] / "config"


def test_unknown_keys_are_named():
    with pytest.raises(ValueError, match="unknown parameter.*lift_heigth"):
        PlannerConfig.from_dict({"lift_heigth": 0.2, "margin": 0.03})
    assert PlannerConfig.from_dict({"margin": 0.03}).margin == 0.03
    with pytest.raises(ValueError, match="node: unknown parameter.*bar, foo"):
        check_params({"foo": 1, "bar": 2, "a": 3}, {"a": 0}, "node")
    assert check_params({"a": 3}, {"a": 0, "b": 1}, "node") == {"a": 3, "b": 1}


def test_shipped_configs_are_strict():
    from tradedctl.ros.planning import NODE_PARAMS
    from tradedctl.ros.traded_control import PARAMS
    planner = yaml.safe_load((CONFIG / "planner.yaml").read_text())
    check_params(planner, NODE_PARAMS, "planner.yaml")
    PlannerConfig.from_dict(planner["planner"])
    check_params(yaml.safe_load((CONFIG / "traded_control.yaml").read_text()), PARAMS, "traded_control.yaml")


def test_strict_json():
    x = {"a": float("nan"), "b": [np.float32(1.5), np.inf, None], "c": np.int64(3), "d": np.bool_(True),
         "e": np.array([np.nan, 2.0]), "f": "s"}
    y = strict_json(x)
    assert json.loads(json.dumps(y, allow_nan=False)) == {"a": None, "b": [1.5, None, None], "c": 3, "d": True,
                                                          "e": [None, 2.0], "f": "s"}


def test_traded_control_refuses_an_unknown_parameter_and_reports_a_typed_status():
    from tradedctl.control.supervisor import Supervisor
    from tradedctl.ros.traded_control import TradedControlNode, status_msg
    with pytest.raises(ValueError, match="traded_control: unknown parameter.*consecutive_frame\\b"):
        TradedControlNode({"mode": "late", "consecutive_frame": 80})
    sv = Supervisor(mode="late", n_picks=3)
    sv.demo_started(0.0, "cup", "top")
    sv.intent(0.5, "cube", "right", False)
    sv.demo_ended(1.0)
    m = status_msg(sv, sv.phase.value, "pick 0: demonstration ended", {"/planner/plan"})
    assert (m.mode, m.phase, m.pick, m.picks_total, m.object_name, m.direction) == \
        ("late", "planning", 0, 3, "cube", "right")
    assert list(m.unavailable) == ["/planner/plan"]


def test_unsupported_dbot_tracker_parameters_are_refused_by_name():
    import yaml
    from tradedctl import PACKAGE_ROOT
    from tradedctl.params import DBOT_UNSUPPORTED, check_dbot_unsupported
    for kind in ("particle", "gaussian"):
        cfg = yaml.safe_load((PACKAGE_ROOT / "config" / f"{kind}_tracker.yaml").read_text())
        check_dbot_unsupported(cfg, kind)                  # the shipped configs pass ...
        ns = cfg[f"{kind}_filter"]
        assert not set(DBOT_UNSUPPORTED) & (set(cfg) | set(ns))   # ... and do not carry them
        check_dbot_unsupported({f"{kind}_filter": dict(ns, use_gpu=False, center_object_frame=True)}, kind)
        for key, bad in (("use_gpu", True), ("moving_average_update_rate", 0.5), ("center_object_frame", False)):
            with pytest.raises(ValueError, match=f"{kind}_filter/{key}"):
                check_dbot_unsupported({f"{kind}_filter": dict(ns, **{key: bad})}, kind)
        with pytest.raises(ValueError, match="gpu"):
            check_dbot_unsupported({f"{kind}_filter": dict(ns, gpu={"sample_count": 6400})}, kind)

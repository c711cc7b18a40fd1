"""Physical picks: grasp candidates from tilted / symmetric perceived poses, the
drop-off raised for tall held objects, and whole picks (grasp -> close ->
retrieve to the episode's drop-off off the table) lifted in the sim from noisy
poses, as ``control/episode.py`` runs them (``experiments/picks.py``)."""
import numpy as np
import pytest

from tradedctl.geometry import make_pose, rot_x, rot_y, rot_z
from tradedctl.planning.grasps import grasp_candidates, upright_pose
from tradedctl.scene.workspace import TABLE_TOP_Z

P = np.array([0.70, -0.20, TABLE_TOP_Z])


def _resting(R, centre_height=0.02):
    """A 4 cm cube resting on the table with orientation R (origin = bottom-face centre of R's frame)."""
    c = P + [0, 0, centre_height]
    return make_pose(R, c - R[:, 2] * centre_height)


@pytest.mark.parametrize("R", [rot_x(np.deg2rad(6)) @ rot_z(0.4),          # slightly tilted
                               rot_y(np.deg2rad(-12)) @ rot_x(np.deg2rad(5)),
                               rot_x(np.pi / 2) @ rot_z(0.2),               # its y axis up
                               rot_y(np.pi) @ rot_x(np.deg2rad(4))])        # upside down
def test_tilted_cube_keeps_candidates(R):
    T = _resting(R)
    U = upright_pose("cube", T)
    assert np.allclose(U[:3, 2], [0, 0, 1], atol=1e-9)
    assert np.linalg.norm(U[:3, 3] - P) < 0.006
    for d in ("top", "right"):
        c = grasp_candidates("cube", T, d)
        assert len(c) >= (4 if d == "top" else 16), d
        # the grasp point is the cube's centre height (+ the finger clearance raise)
        z = np.array([g.T_grasp[2, 3] for g in c]) - TABLE_TOP_Z
        assert np.all((z > 0.012) & (z < 0.04)), z


def test_far_tilt_left_alone():
    T = make_pose(rot_x(np.deg2rad(40)), P)
    assert np.allclose(upright_pose("cup", T), T)
    T = make_pose(rot_z(0.7) @ rot_x(np.deg2rad(10)), P)
    U = upright_pose("cup", T)
    assert np.allclose(U[:3, 2], [0, 0, 1]) and abs(np.arctan2(U[1, 0], U[0, 0]) - 0.7) < 0.05


@pytest.fixture(scope="module")
def planner():
    from tradedctl.control.episode import DROPOFF_POSITION
    from tradedctl.planning.planner import GraspPlanner
    return GraspPlanner({"dropoff_position": DROPOFF_POSITION})


@pytest.fixture(scope="module")
def world():
    from tradedctl.sim.world import World
    w = World(seed=0)
    yield w
    w.close()


@pytest.mark.parametrize("names,seed,target,direction", [
    (["jug", "cube", "bowl"], 1, "jug", "top"),
    (["teapot", "cup", "sphere"], 2, "teapot", "right"),
    (["cup", "lego_toy", "bowl"], 3, "cup", "right"),
])
def test_pick_lifted_from_noisy_poses(planner, world, names, seed, target, direction):
    from tradedctl.experiments.picks import run_pick
    lifted, stage, msg = run_pick(world, planner, names, seed, target, direction,
                                  np.random.default_rng(seed))
    assert lifted, f"{stage}: {msg}"


@pytest.mark.parametrize("name", ["jug", "cup"])
def test_side_rim_pinch_for_every_yaw(name):
    """The handle / lip facing the arm moves the pinch round the rim instead of leaving none."""
    for yaw in np.deg2rad(np.arange(0, 360, 15)):
        c = grasp_candidates(name, make_pose(rot_z(yaw), P), "right")
        assert len(c) >= 12, np.rad2deg(yaw)


def test_grasp_starts_with_fingers_shallowly_in_the_target(planner):
    """A retry with the fingers still at the target (a failed grasp, the object knocked
    1 cm sideways) moves out of it; a start inside another object stays an error."""
    from tradedctl.scene import scenes
    poses = scenes.place(["cup", "cube", "bowl"], 0)
    g = planner.plan(baxter_ready(), poses, "cube", "top", "grasp")
    assert g.success, g.message
    q = g.positions[-1]
    knocked = dict(poses)
    knocked["cube"] = poses["cube"].copy()
    knocked["cube"][:3, 3] += 0.012 * g.T_grasp[:3, 1]     # along the closing axis: into a finger
    r = planner.plan(q, knocked, "cube", "top", "grasp")
    assert r.success, r.message
    r = planner.plan(q, knocked, "cup", "top", "grasp")
    assert not r.success and "start state in collision" in r.message and "cube" in r.message, r.message


def baxter_ready():
    from tradedctl.scene import baxter
    return baxter.named_pose("ready")


@pytest.mark.parametrize("dz", [-0.012, 0.015])
def test_height_error_stands_on_table(dz):
    T = make_pose(rot_z(0.3), P + [0, 0, dz])
    U = upright_pose("cube", T)
    assert abs(U[2, 3] - TABLE_TOP_Z) < 1e-9
    assert len(grasp_candidates("cube", T, "top")) == 4
    lifted = make_pose(rot_z(0.3), P + [0, 0, 0.05])     # held / stacked: left alone
    assert np.allclose(upright_pose("cube", lifted), lifted)


def test_tipped_tracker_pose_planned_upright(planner):
    """A teapot the tracker has tipped 60 deg (its centre right) is planned as standing."""
    from tradedctl.scene import scenes
    poses = scenes.place(["teapot", "cube", "bowl"], 4)
    T = poses["teapot"]
    c = T[:3, 3] + [0, 0, 0.065]
    R = rot_x(np.deg2rad(60)) @ T[:3, :3]
    tipped = dict(poses)
    tipped["teapot"] = make_pose(R, c - R[:, 2] * 0.065)
    r = planner.plan(baxter_ready(), tipped, "teapot", "top", "grasp")
    assert r.success, r.message
    knob = T[:3, 3] + [0, 0, 0.124]
    assert np.linalg.norm(r.T_grasp[:3, 3] - knob) < 0.01

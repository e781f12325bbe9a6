"""Arm pairs from robots' published models in the closed loop (dualarm.robot.model_robots,
dualarm.robot.model_plant): the pairs' kinematics against MuJoCo's on the plant generated from
the model file, the Panda from its URDF against the DH Panda pair, the plant's actuated joints
and limits against the model's, a clear error without the models, and a grasp (slow)."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from dualarm.errors import ScenarioError  # noqa: E402
from dualarm.robot.model_chains import compile_model, example_robot_data  # noqa: E402

if example_robot_data() is None:
    pytest.skip("extra 'models' (example-robot-data) not installed", allow_module_level=True)

from dualarm.robot import model_robots  # noqa: E402
from dualarm.robot.loop_controller import pair_named  # noqa: E402
from dualarm.robot.loop_plant import build_model  # noqa: E402
from dualarm.robot.models import panda_pair  # noqa: E402
from dualarm.scenario_kind import load_scenario  # noqa: E402

SIDES = ("right", "left")


def _plant(name: str):
    sc = load_scenario("grasp")
    ob = next(o for o in sc.arms.obstacles if o.name == sc.object)
    return build_model(pair_named(name), SIDES, [["f1", "f2"], ["f1", "f2"]], ob, 0.002)


def _configurations(chain, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(chain.lower, -np.pi), np.minimum(chain.upper, np.pi)
    return lo + (hi - lo) * rng.random((count, chain.n))


def _kinematics(chain, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The tool poses and Jacobians at every row of ``qs`` (eager: cheaper than compiling)."""
    poses = np.stack([np.asarray(chain.fk(q)) for q in qs])
    return poses, np.stack([np.asarray(chain.jacobian(q)) for q in qs])


@pytest.mark.parametrize(
    "name",
    [pytest.param("baxter", marks=pytest.mark.slow), "ur5"],  # (≈ 3 s each)
)
def test_the_pairs_kinematics_are_the_generated_plants(name):
    """FK and the geometric Jacobian of each arm's chain equal MuJoCo's mj_kinematics and
    mj_jacSite at the TCP site of the plant built from the model file (1e-10)."""
    pair, lm = pair_named(name), _plant(name)
    model, data = lm.model, mujoco.MjData(lm.model)
    pose_err = jac_err = 0.0
    for a, side in enumerate(SIDES):
        chain = pair.arms[side]
        site = model.site(f"{side}_tcp").id
        dofs = [int(model.jnt_dofadr[model.joint(f"{side}_j{i + 1}").id]) for i in range(chain.n)]
        qs = _configurations(chain, 2, seed=a)
        poses, jacobians = _kinematics(chain, qs)
        for q, T, J in zip(qs, poses, jacobians, strict=True):
            data.qpos[:] = model.qpos0
            data.qpos[lm.qadr[a]] = q
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            R = data.site_xmat[site].reshape(3, 3)
            pose_err = max(pose_err, np.abs(T[:3, 3] - data.site_xpos[site]).max(),
                           np.abs(T[:3, :3] - R).max())  # fmt: skip
            jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, data, jp, jr, site)
            jac_err = max(jac_err, np.abs(J - np.vstack([jp, jr])[:, dofs]).max())
    assert pose_err < 1e-10 and jac_err < 1e-10, (pose_err, jac_err)


def test_the_panda_from_its_urdf_is_the_dh_panda_pair():
    """The oracle: the Panda pair read from Franka's URDF, mounted where the DH pair stands,
    has the DH pair's kinematics and joint limits (1e-12)."""
    urdf, dh = pair_named("panda-urdf"), panda_pair()
    worst = 0.0
    for side in SIDES:
        a, b = urdf.arms[side], dh.arms[side]
        np.testing.assert_allclose(a.lower, b.lower, atol=1e-12)
        np.testing.assert_allclose(a.upper, b.upper, atol=1e-12)
        np.testing.assert_allclose(a.velocity, b.velocity, atol=1e-12)
        qs = _configurations(b, 2, seed=7)
        for x, y in zip(_kinematics(a, qs), _kinematics(b, qs), strict=True):
            worst = max(worst, float(np.abs(x - y).max()))
    assert worst < 1e-12, worst


def test_the_plants_actuated_joints_and_limits_are_the_models():
    """Baxter's plant: one actuator per chain joint on that joint, ranges and torque limits the
    URDF's (effort), the model's other joints (gripper fingers, head) left out, and the
    fingertips on their slides; the arms' collision geoms are the arms' contact classes."""
    pair, lm = pair_named("baxter"), _plant("baxter")
    model = lm.model
    source, _ = compile_model(example_robot_data(model_robots.BAXTER_MODEL))
    effort = model_robots.urdf_limits(example_robot_data(model_robots.BAXTER_MODEL), "effort")
    for side in SIDES:
        for i, joint in enumerate(pair.arms[side].joints):
            plant_joint = model.joint(f"{side}_j{i + 1}")
            np.testing.assert_array_equal(plant_joint.range, source.joint(joint.name).range)
            act = model.actuator(f"{side}_a{i + 1}")
            assert int(act.trnid[0]) == plant_joint.id
            assert act.forcerange.tolist() == [-effort[joint.name], effort[joint.name]]
    names = {model.joint(j).name for j in range(model.njnt)}
    assert not {"head_pan", "l_gripper_l_finger_joint", "r_gripper_r_finger_joint"} & names
    arm_joints = {f"{s}_j{i + 1}" for s in SIDES for i in range(7)}
    fingers = {f"{s}_f{k}_{ax}" for s in SIDES for k in (1, 2) for ax in "xyz"}
    assert names == arm_joints | fingers | {"object"}
    bits = {int(model.geom_contype[g]) for g in range(model.ngeom)}
    assert {4, 8} <= bits  # both arms collide, the rest as the DH pairs' classes


def test_the_fitted_capsules_hold_the_plants_arm_geoms():
    """Every collision geom of an arm in the UR5 plant lies inside the controller's capsules of
    that arm (its mesh vertices, at random configurations): the safety filter guards what
    collides."""
    from dualarm.robot.collision_capsules import geom_balls
    from dualarm.robot.link_clearance import arm_capsules

    pair, lm = pair_named("ur5"), _plant("ur5")
    model, data = lm.model, mujoco.MjData(lm.model)
    worst = -np.inf
    for a, side in enumerate(SIDES):
        chain = pair.arms[side]
        geoms = [g for g in range(model.ngeom) if int(model.geom_contype[g]) == 4 << a]
        assert geoms
        for q in _configurations(chain, 2, seed=3):
            data.qpos[lm.qadr[a]] = q
            mujoco.mj_kinematics(model, data)
            ends, radii = (np.asarray(v) for v in arm_capsules(chain, q, pair.hand))
            for g in geoms:
                pts, rho = geom_balls(model, g)
                world = pts @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
                inside = np.full(len(world), np.inf)
                for (p0, p1), r in zip(ends, radii, strict=True):
                    d = p1 - p0
                    t = np.clip((world - p0) @ d / max(d @ d, 1e-18), 0.0, 1.0)
                    gap = np.linalg.norm(world - (p0 + t[:, None] * d), axis=1) + rho - r
                    inside = np.minimum(inside, gap)
                worst = max(worst, float(inside.max()))
    assert worst <= 1e-9, worst


def test_without_the_models_the_robot_is_refused_naming_the_fix(monkeypatch):
    """No example-robot-data: one error on --robot naming the extra, exit status 2."""
    from typer.testing import CliRunner

    from dualarm.cli import app

    monkeypatch.setattr(model_robots, "example_robot_data", lambda relative="": None)
    model_robots.model_pair.cache_clear()
    try:
        with pytest.raises(ScenarioError, match=r"pip install 'dualarm\[models\]'"):
            model_robots.model_pair("baxter")
        res = CliRunner().invoke(app, ["run", "grasp", "--robot", "mujoco-baxter"])
    finally:
        model_robots.model_pair.cache_clear()
    assert res.exit_code == 2, res.output
    assert "--robot" in res.output and "pip install 'dualarm[models]'" in res.output


def test_list_robots_says_which_run_the_closed_loop():
    from typer.testing import CliRunner

    from dualarm.cli import app

    res = CliRunner().invoke(app, ["list", "robots"])
    lines = {line.split()[0]: line for line in res.output.splitlines() if line.strip()}
    for robot in ("mujoco-baxter", "mujoco-ur5", "mujoco-panda-urdf"):
        assert "closed loop" in lines[robot] and "no closed loop" not in lines[robot]


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["mujoco-baxter", "mujoco-ur5"])
def test_a_published_robot_grasps_lifts_and_holds(robot):
    """The built-in grasp in the closed loop on a published robot, from the scenario's start:
    every check passes (no collision, no joint past its range at any physics step)."""
    from dualarm.robot.loop_settings import LoopSettings
    from dualarm.robot.physics_loop import LoopProblem

    prob = LoopProblem(robot, load_scenario("grasp"), "hybrid", LoopSettings(record=False))
    res = prob.run(prob.start_configuration())
    assert res.success, res.reason
    assert all(res.checks.values()), res.checks
    assert res.metrics["object_rise"] >= 0.8 * 0.05

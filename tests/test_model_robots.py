"""Arm pairs from robots' published models in the closed loop (dualarm.robot.model_robots,
dualarm.robot.model_plant): the pairs' kinematics against MuJoCo's on the plant generated from
the model file, the Panda from its URDF against the DH Panda pair, the plant's actuated joints
and limits against the model's, a clear error without the models, and a grasp (slow)."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from typer.testing import CliRunner  # noqa: E402

from dualarm.cli import app  # noqa: E402
from dualarm.errors import ScenarioError  # noqa: E402
from dualarm.robot.model_chains import compile_model, example_robot_data  # noqa: E402

if example_robot_data() is None:
    pytest.skip("extra 'models' (example-robot-data) not installed", allow_module_level=True)

from dualarm.robot import model_robots  # noqa: E402
from dualarm.robot.loop_controller import pair_named  # noqa: E402
from dualarm.robot.loop_plant import build_model  # noqa: E402
from dualarm.robot.models import panda_pair  # noqa: E402
from dualarm.scenario_files import load_raw  # noqa: E402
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


@pytest.mark.slow  # ≈ 4.5 s cold; test_model_chains checks the URDF chain against the DH table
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


def _least_damping(M: np.ndarray, J: np.ndarray, kp, kv, gain: float, joint_damping: float):
    """The least damping ratio of the held hand's linearised loop: the joint servos
    (τ = k_p (q_cmd − q) + k_v (q̇_cmd − q̇), MuJoCo's joint damping on top) on the arm's
    inertia ``M``, the command integrating the resolved rate's q̇_cmd = −K J⁺J (q − q*)."""
    n = len(kp)
    Mi, P = np.linalg.inv(M), np.linalg.pinv(J) @ J
    Kp, Kv, Z = np.diag(kp), np.diag(kv), np.zeros((n, n))
    A = np.block([
        [Z, np.eye(n), Z],
        [-Mi @ (Kp + Kv @ (gain * P)), -Mi @ (Kv + joint_damping * np.eye(n)), Mi @ Kp],
        [-gain * P, Z, Z],
    ])  # fmt: skip
    ev = np.linalg.eigvals(A)
    ev = ev[np.abs(ev) > 1e-6]  # the null space's integrators: no motion
    return float((-ev.real / np.abs(ev)).min())


def test_the_joint_damping_is_critical_at_each_joints_largest_inertia():
    """k_v = 2 √(k_p I), I the most each joint's inertia (MuJoCo's mass matrix, with the
    armature) reaches within its limits: fresh random configurations of the model do not
    exceed the bound by more than 10 %."""
    pair = pair_named("baxter")
    pub = pair.published
    file = example_robot_data(model_robots.BAXTER_MODEL)
    source, _ = compile_model(file)
    chain = pair.arms["right"]
    inertia = model_robots.joint_inertias(source, chain, pub.armature)
    np.testing.assert_allclose(pub.kv, 2 * model_robots.DAMPING_RATIO * np.sqrt(
        np.array(pub.kp) * inertia), rtol=1e-12)  # fmt: skip
    data = mujoco.MjData(source)
    dadr = [source.joint(j.name).dofadr[0] for j in chain.joints]
    qadr = [source.joint(j.name).qposadr[0] for j in chain.joints]
    M = np.zeros((source.nv, source.nv))
    for q in _configurations(chain, 10, seed=7):
        data.qpos[qadr] = q
        mujoco.mj_forward(source, data)
        mujoco.mj_fullM(source, data, M)
        assert (np.diag(M)[dadr] + pub.armature <= 1.1 * inertia).all()


@pytest.mark.slow  # ≈ 3.5 s cold
def test_baxters_held_hands_are_damped():
    """Baxter at its home posture, the hands held by the resolved rate (gain 20 1/s) through
    the joint servos on the plant's inertia: the coupled loop's least damped mode has ζ ≥ 0.2
    (the Panda pair's is 0.21 at its start); with k_v = k_p / 12, the earlier fixed ratio, it
    was 0.03 — Baxter's shoulders (I ≈ 4 kg·m², k_p 400 N·m/rad) a 1.6 Hz servo under a
    3.2 Hz outer loop, which shook the hands ±7 mm in the squeeze. The plant's servos carry
    the gains."""
    pair, lm = pair_named("baxter"), _plant("baxter")
    pub, gain = pair.published, pair.params.gain
    for side in SIDES:
        for i in range(pair.arms[side].n):
            bias = lm.model.actuator(f"{side}_a{i + 1}").biasprm[1:3]
            np.testing.assert_allclose(bias, [-pub.kp[i], -pub.kv[i]], rtol=1e-12)
    data = mujoco.MjData(lm.model)
    for a, side in enumerate(SIDES):
        data.qpos[lm.qadr[a]] = pair.home[side]
    mujoco.mj_forward(lm.model, data)
    M = np.zeros((lm.model.nv, lm.model.nv))
    mujoco.mj_fullM(lm.model, data, M)
    for a, side in enumerate(SIDES):
        Ma = M[np.ix_(lm.dadr[a], lm.dadr[a])]
        J = np.asarray(pair.arms[side].jacobian(pair.home[side]))
        damped = _least_damping(Ma, J, pub.kp, pub.kv, gain, pub.joint_damping)
        fixed_ratio = _least_damping(Ma, J, pub.kp, np.array(pub.kp) / 12, gain, pub.joint_damping)
        assert damped >= 0.2, (side, damped)
        assert fixed_ratio < 0.1, (side, fixed_ratio)  # what the fix is for


@pytest.mark.slow
def test_baxter_grasps_from_random_starts_where_its_fixed_ratio_failed():
    """Starts 3 and 5 of the study's draws (seed 1, as studies/closed_loop_grasp.py): with
    k_v = k_p / 12 both failed ``fingers_hold`` (the hands shook off the object in the
    squeeze); with the damping from the inertia both grasp, lift and hold."""
    from dataclasses import replace

    from dualarm.robot.loop_settings import LoopSettings
    from dualarm.robot.physics_loop import LoopProblem
    from dualarm.robot.start_sweep import StartDraws

    prob = LoopProblem("mujoco-baxter", load_scenario("grasp"), "hybrid", LoopSettings())
    draws = StartDraws(prob, seed=1)
    for i in (3, 5):
        res = prob.run(draws[i][0], settings=replace(prob.settings, seed=prob.settings.seed + i))
        assert res.success, (i, res.reason)
        assert all(res.checks.values()), (i, res.checks)


def test_a_scenario_names_its_robot_by_a_robot_table(tmp_path):
    """`dualarm show mujoco-ur5` prints UR5's [robot] table; a grasp scenario with it loads
    that table, and --robot mujoco-model builds the very pair `mujoco-ur5` drives."""
    from dualarm.robot.loop_settings import LoopSettings
    from dualarm.robot.model_robots import UR5, model_pair
    from dualarm.robot.physics_loop import loop_pair_name

    runner = CliRunner()
    shown = runner.invoke(app, ["show", "mujoco-ur5"])
    assert shown.exit_code == 0 and "[[robot.arms]]" in shown.output
    scenario = runner.invoke(app, ["show", "grasp"]).output + "\n" + shown.output
    path = tmp_path / "ur5.toml"
    path.write_text(scenario)
    sc = load_scenario(path)
    assert sc.robot == UR5
    pair = pair_named(loop_pair_name("mujoco-model", LoopSettings(), sc))  # as LoopProblem
    ur5 = model_pair("ur5")
    q = np.linspace(-1.0, 1.0, 6)
    for side in ("right", "left"):
        np.testing.assert_array_equal(pair.arms[side].fk(q), ur5.arms[side].fk(q))
        np.testing.assert_array_equal(pair.home[side], ur5.home[side])
    assert pair.published.kv == ur5.published.kv


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda t: t["arms"][1].update(side="right"), "robot.arms"),
        (lambda t: t["arms"][0].update(home=[0.0, 1.0]), "robot.arms.right.home"),
        (lambda t: t.update(wheels=4), "robot.wheels"),
        (lambda t: t["arms"][1].update(prefix="right_"), "robot.arms"),
    ],
)
def test_a_bad_robot_table_names_its_field(change, field):
    from dualarm.robot.loop_settings import LoopSettings
    from dualarm.robot.model_robots import UR5
    from dualarm.robot.physics_loop import LoopProblem

    raw = load_raw("grasp")
    raw["robot"] = UR5.model_dump()
    change(raw["robot"])
    with pytest.raises(ScenarioError) as err:
        LoopProblem("mujoco-model", load_scenario(raw), "hybrid", LoopSettings(record=False))
    assert str(err.value).replace(": ", ".", 1).startswith(field), err.value  # (robot: arms: …)


def test_mujoco_model_without_a_robot_table_is_one_line_exit_2():
    result = CliRunner().invoke(app, ["run", "grasp", "--robot", "mujoco-model"])
    assert result.exit_code == 2
    assert "robot" in result.output and "dualarm show mujoco-ur5" in result.output


@pytest.mark.slow  # a closed-loop run (≈ 10 s, its tick compiled once)
def test_the_robot_a_scenario_names_grasps_in_the_loop(tmp_path):
    from dualarm.robot.loop_settings import LoopSettings
    from dualarm.robot.model_robots import UR5
    from dualarm.robot.physics_loop import LoopProblem

    raw = load_raw("grasp")
    raw["robot"] = UR5.model_dump()
    prob = LoopProblem("mujoco-model", load_scenario(raw), "hybrid", LoopSettings(record=False))
    res = prob.run(prob.start_configuration())
    assert res.success, res.reason

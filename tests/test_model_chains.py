"""Chains read from a robot's own model (dualarm.robot.model_chains): forward kinematics and
the geometric Jacobian against MuJoCo's own kinematics and Jacobians, the published Panda URDF
against Franka's DH table, and clear errors on a bad model, base or tool."""

from __future__ import annotations

from dataclasses import replace

import jax
import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from dualarm.errors import ScenarioError  # noqa: E402
from dualarm.robot.model_chains import compile_model, example_robot_data, model_chain  # noqa: E402

PUBLISHED = example_robot_data()
needs_models = pytest.mark.skipif(PUBLISHED is None, reason="extra 'models' not installed")


def _random_configurations(chain, count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(chain.lower), chain.lower, -np.pi)
    hi = np.where(np.isfinite(chain.upper), chain.upper, np.pi)
    return lo + (hi - lo) * rng.random((count, chain.n))


def _against_mujoco(path, chain, tool_is_site: bool = False) -> tuple[float, float]:
    """The largest |Δ| of the tool pose and of the Jacobian against MuJoCo's, over random q."""
    model, _ = compile_model(path)
    data = mujoco.MjData(model)
    index = {model.joint(j.name).id: k for k, j in enumerate(chain.joints)}
    dofs = [int(model.jnt_dofadr[j]) for j in index]
    qadr = [int(model.jnt_qposadr[j]) for j in index]
    kind = mujoco.mjtObj.mjOBJ_SITE if tool_is_site else mujoco.mjtObj.mjOBJ_BODY
    tid = mujoco.mj_name2id(model, kind, chain.tool)
    pose_err = jac_err = 0.0
    fk, jacobian = jax.jit(chain.fk), jax.jit(chain.jacobian)
    for q in _random_configurations(chain, 6):
        data.qpos[:] = model.qpos0
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        if tool_is_site:
            p, R = data.site_xpos[tid], data.site_xmat[tid].reshape(3, 3)
            mujoco.mj_jacSite(model, data, jp, jr, tid)
        else:
            p, R = data.xpos[tid], data.xmat[tid].reshape(3, 3)
            mujoco.mj_jacBody(model, data, jp, jr, tid)
        T = np.asarray(fk(q))
        J = np.asarray(jacobian(q))
        pose_err = max(pose_err, np.abs(T[:3, 3] - p).max(), np.abs(T[:3, :3] - R).max())
        jac_err = max(jac_err, np.abs(J - np.vstack([jp, jr])[:, dofs]).max())
    return pose_err, jac_err


@needs_models
def test_the_published_panda_urdf_equals_mujoco_and_franka_dh_table():
    from dualarm.robot.models import panda_arm

    path = PUBLISHED / "panda_description" / "urdf" / "panda.urdf"
    chain = model_chain(path, "panda_link0", "panda_hand_tcp")
    assert [j.name for j in chain.joints] == [f"panda_joint{i}" for i in range(1, 8)]
    assert [j.velocity for j in chain.joints] == [2.175] * 4 + [2.61] * 3
    dh = replace(panda_arm("right"), base=np.eye(4))  # Franka's DH table, TCP of the Hand
    np.testing.assert_allclose(chain.lower, dh.lower, atol=1e-12)
    np.testing.assert_allclose(chain.upper, dh.upper, atol=1e-12)
    pose, jac = _against_mujoco(path, chain)
    assert pose < 1e-12 and jac < 1e-12, (pose, jac)
    fk, dh_fk = jax.jit(chain.fk), jax.jit(dh.fk)
    jacobian, dh_jacobian = jax.jit(chain.jacobian), jax.jit(dh.jacobian)
    for q in _random_configurations(chain, 6, seed=1):
        np.testing.assert_allclose(np.asarray(fk(q)), np.asarray(dh_fk(q)), atol=1e-12)
        np.testing.assert_allclose(np.asarray(jacobian(q)), np.asarray(dh_jacobian(q)), atol=1e-12)


@needs_models
@pytest.mark.parametrize(
    "file, base, tool",
    [
        ("ur_description/urdf/ur5_robot.urdf", "base_link", "tool0"),
        pytest.param(
            "so_arm_description/urdf/so101.urdf",
            "base_link",
            "gripper_frame_link",
            marks=pytest.mark.slow,
        ),  # its meshes take 2 s to load
        ("baxter_description/urdf/baxter.urdf", "torso", "left_gripper"),  # a dual-arm model,
        pytest.param(
            "baxter_description/urdf/baxter.urdf", "torso", "right_gripper", marks=pytest.mark.slow
        ),  # two named chains
    ],
)
def test_published_arms_equal_mujoco(file, base, tool):
    chain = model_chain(PUBLISHED / file, base, tool)
    assert chain.n >= 5
    pose, jac = _against_mujoco(PUBLISHED / file, chain)
    assert pose < 1e-12 and jac < 1e-12, (pose, jac)


MJCF = """
<mujoco>
  <worldbody>
    <body name="mount" pos="0.3 -0.2 0.5" quat="0.9 0.1 0.3 -0.2">
      <body name="upper" pos="0.05 0 0.1" euler="0.3 -0.2 0.7">
        <joint name="shoulder" type="hinge" axis="0.2 1 0.1" pos="0.01 0.02 0" range="-2 2"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
        <body name="slider" pos="0.3 0 0">
          <joint name="reach" type="slide" axis="1 0.5 0" range="0 0.2"/>
          <geom type="box" size="0.02 0.02 0.02"/>
          <body name="fixed_bracket" pos="0 0.04 0" euler="0 0.5 0">
            <body name="wrist" pos="0.1 0 0">
              <joint name="wrist" type="hinge" axis="0 0 1"/>
              <geom type="sphere" size="0.02"/>
              <site name="tcp" pos="0.05 0.01 -0.02" euler="0.4 0 0.1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_an_mjcf_chain_with_offsets_a_slide_a_fixed_body_and_a_site_equals_mujoco(tmp_path):
    path = tmp_path / "arm.xml"
    path.write_text(MJCF)
    chain = model_chain(path, "mount", "tcp")
    assert [j.kind for j in chain.joints] == ["hinge", "slide", "hinge"]
    assert chain.upper[2] == np.inf and chain.joints[0].velocity is None  # MJCF gives none
    pose, jac = _against_mujoco(path, chain, tool_is_site=True)
    assert pose < 1e-12 and jac < 1e-12, (pose, jac)


@pytest.mark.parametrize(
    "base, tool, field",
    [("nope", "tcp", "robot.base_body"), ("mount", "nope", "robot.tool"),
     ("wrist", "upper", "robot.tool")],
)  # fmt: skip
def test_a_bad_base_or_tool_names_the_field(tmp_path, base, tool, field):
    path = tmp_path / "arm.xml"
    path.write_text(MJCF)
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        model_chain(path, base, tool)


def test_a_missing_or_broken_model_is_one_error(tmp_path):
    with pytest.raises(ScenarioError, match="robot.model.*no such file"):
        model_chain(tmp_path / "absent.urdf", "a", "b")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body name='x'><joint type='hinge'/></worldbody>")
    with pytest.raises(ScenarioError, match="robot.model"):
        model_chain(broken, "x", "x")
    urdf = tmp_path / "pkg" / "urdf" / "arm.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(
        '<robot name="r"><link name="a"><collision><geometry>'
        '<mesh filename="package://elsewhere/m.stl"/></geometry></collision></link></robot>'
    )
    with pytest.raises(ScenarioError, match="package 'elsewhere'"):
        model_chain(urdf, "a", "a")

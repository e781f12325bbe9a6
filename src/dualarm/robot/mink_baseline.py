"""The closed loop's baseline controller: mink's differential inverse kinematics (issue 25).

``--loop controller=mink`` drives the arms in the approach with `mink
<https://github.com/kevinzakka/mink>`_ — the field's standard for bimanual reaching in MuJoCo —
instead of the agents' law: each tick one quadratic program over the joint velocities of both
arms (centralized, unlike the agents), solved by DAQP through qpsolvers:

* a :class:`mink.FrameTask` per hand: its TCP site to its grasp goal (the leader's goal and the
  follower's formation image of it, at the task height, the tool frame turned to the goal's
  heading), with gain ``K_TASK · dt`` (a first-order approach, time constant 1/K_TASK);
* a :class:`mink.PostureTask` toward the start posture, cost ``POSTURE_COST`` (the redundancy);
* limits: the joints' soft ranges (:class:`mink.ConfigurationLimit` on a model whose ranges are
  the controller's soft limits, approached at the agents' damper rate), their velocity limits,
  and :class:`mink.CollisionAvoidanceLimit` between the two arms and between each arm's links
  and the object (and the Panda's pedestal; the hand, which closes on the object, is not
  guarded, as in the agents' filter), with the loop's own ``safety_distance`` and
  ``link_clearance`` as its minimum and detection distances;
* every other degree of freedom (fingers, the object's free joint, the planar base's lift)
  frozen (:class:`mink.DofFreezingTask`).

Its joint velocities enter the plant as the agents' do (the integrated command, the same
windup bound and velocity feed-forward), and everything after the approach — lowering,
closing, squeezing, lifting, holding — is the loop's own, and so is the re-planning (an arm
pressing a joint on its limit, or both when the hands stall, retreat to the start posture; the
retreat is the tick's): the two controllers are compared on the same task, starts and checks,
with ``--loop retreats=0`` as the controllers alone.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping

import numpy as np

from dualarm.end_effectors.assemble import edge_map
from dualarm.errors import ScenarioError
from dualarm.robot.loop_controller import LIMIT_RATE, RETREAT_NEAR

K_TASK = 2.0  # 1/s: the frame tasks' first-order gain
POSTURE_COST = 1e-3  # per rad, against the frame tasks' 1 per m (and 0.5 per rad)
DAMPING = 1e-3  # mink's Levenberg–Marquardt damping of the QP's Hessian
SOLVER = "daqp"


def import_mink():
    try:
        import mink
    except ImportError:
        raise ScenarioError(
            "--loop controller", "mink is not installed; pip install 'dualarm[baseline]'"
        ) from None
    return mink


class MinkApproach:
    """One run's mink controller on the loop's MuJoCo model ``lm`` (the plant's own)."""

    def __init__(self, prob, lm, c, s) -> None:
        mink = import_mink()
        self.mink, self.prob = mink, prob
        model = copy.deepcopy(lm.model)  # its own: its joint ranges change
        # the controller's soft limits are the configuration limit's ranges
        for a, side in enumerate(prob.sides):
            for j in range(prob.pair.arms[side].n):
                jid = model.joint(f"{side}_j{j + 1}").id
                model.jnt_range[jid] = (c.soft_lo[a][j], c.soft_hi[a][j])
        self.model = model
        self.cfg = mink.Configuration(model)
        self.dadr = np.asarray(lm.dadr)
        self.qadr = np.asarray(lm.qadr)
        self.dt, self.ratio, self.windup = s.dt, np.asarray(c.ratio), float(c.windup)
        self.soft_lo, self.soft_hi = np.asarray(c.soft_lo), np.asarray(c.soft_hi)
        self.frames = [
            mink.FrameTask(f"{side}_tcp", "site", position_cost=1.0, orientation_cost=0.5,
                           gain=min(1.0, K_TASK * s.dt), lm_damping=DAMPING)
            for side in prob.sides
        ]  # fmt: skip
        self.posture = mink.PostureTask(model, cost=POSTURE_COST, gain=min(1.0, K_TASK * s.dt))
        arm_dofs = set(self.dadr.ravel().tolist())
        frozen = [d for d in range(model.nv) if d not in arm_dofs]
        self.freeze = [mink.DofFreezingTask(model, dof_indices=frozen)] if frozen else []
        velocity = {
            f"{side}_j{j + 1}": float(prob.pair.arms[side].velocity[j])
            for side in prob.sides
            for j in range(prob.pair.arms[side].n)
        }
        arms = [mink.get_subtree_geom_ids(model, model.body(f"{side}_link1").id)
                for side in prob.sides]  # fmt: skip
        # against the object, the links (the hand, whose fingertips close on it and whose palm
        # sits 1.5 cm above its rim at the grasp, is not guarded: as in the agents' filter)
        links = [
            [model.geom(f"{side}_g{j + 1}").id for j in range(prob.pair.arms[side].n)]
            for side in prob.sides
        ]
        environment = [model.geom("object").id]
        if prob.pair.kind == "spatial":
            environment.append(model.geom("pedestal").id)
        pairs = [(arms[0], arms[1]), (links[0] + links[1], environment)]
        self.limits = [
            # the joints approach a soft limit no faster than the agents' command may (the
            # loop's damper, LIMIT_RATE × the distance): with mink's default gain (0.95 of the
            # distance per tick) the servo carried a joint past its hard range in 1 of 37 starts
            mink.ConfigurationLimit(model, gain=min(0.95, LIMIT_RATE * s.dt)),
            mink.VelocityLimit(model, velocity),
            mink.CollisionAvoidanceLimit(
                model, pairs, minimum_distance_from_collisions=max(s.safety_distance, 1e-3),
                collision_detection_distance=max(s.link_clearance, s.safety_distance + 0.01),
            ),
        ]  # fmt: skip
        self.posture_set = False

    def targets(self, goals: np.ndarray, height: float) -> list:
        """The hands' SE(3) goals: ``goals`` (A, 3) at ``height``, tool frame R_z(θ) R0."""
        SE3, SO3 = self.mink.SE3, self.mink.SO3
        R0 = self.prob.pair.task.R0
        out = []
        for x, y, th in goals:
            c, s = np.cos(th), np.sin(th)
            Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            out.append(SE3.from_rotation_and_translation(
                SO3.from_matrix(Rz @ R0), np.array([x, y, height])))  # fmt: skip
        return out

    def command(
        self, out: Mapping[str, np.ndarray], qpos: np.ndarray, q_cmd: np.ndarray, height: float,
        retreat: np.ndarray,
    ) -> None:  # fmt: skip
        """Overwrite the tick's joint command in ``out`` (``qdot``, ``q_cmd``, ``ctrl``) with
        mink's, from the measured configuration ``qpos``, for every arm not retreating
        (``retreat``: the loop's re-planning moves that one, in the tick), and ``pressing``
        (whether mink's command presses a joint on its soft limit: the retreats' trigger)."""
        self.cfg.update(qpos)
        if not self.posture_set:  # the start posture, once
            self.posture.set_target_from_configuration(self.cfg)
            self.posture_set = True
        for task, target in zip(self.frames, self.targets(grasp_goals(self.prob, out), height),
                                strict=True):  # fmt: skip
            task.set_target(target)
        try:
            v = self.mink.solve_ik(
                self.cfg, [*self.frames, self.posture], self.dt, SOLVER, DAMPING,
                limits=self.limits, constraints=self.freeze,
            )  # fmt: skip
        except self.mink.NoSolutionFound:
            v = np.zeros(self.model.nv)  # an infeasible QP: the arms stop this tick
        qd = v[self.dadr]
        q = qpos[self.qadr]
        q_c = np.clip(q_cmd + self.dt * qd, self.soft_lo, self.soft_hi)
        q_c = np.clip(q_c, q - self.windup, q + self.windup)
        qd_ff = np.where(((q_c >= self.soft_hi) & (qd > 0)) | ((q_c <= self.soft_lo) & (qd < 0)),
                         0.0, qd)  # fmt: skip
        near = RETREAT_NEAR
        pressing = ((q - self.soft_lo < near) & (qd < 0)) | ((self.soft_hi - q < near) & (qd > 0))
        own = np.asarray(retreat) <= 0  # the arms mink drives this tick
        out["qdot"][own] = qd[own]
        out["q_cmd"][own] = q_c[own]
        out["ctrl"][own] = (q_c + self.ratio * qd_ff)[own]
        out["pressing"][own] = pressing.any(axis=1)[own]


def grasp_goals(prob, out: Mapping[str, np.ndarray]) -> np.ndarray:
    """Each hand's grasp goal (A, 3): a leader's own (the tick's, which follows a re-planned
    object), a follower's the formation's image of its source's goal."""
    goals = np.array(out["goal"], float)
    sc = prob.grasp.arms
    index = {a.name: i for i, a in enumerate(sc.agents)}
    for edge in sc.formation:
        target = index[edge.target]
        if sc.agents[target].goal is None:
            goals[target] = edge_map(edge).apply(goals[index[edge.source]])
    return goals


__all__ = ["K_TASK", "POSTURE_COST", "MinkApproach", "grasp_goals"]

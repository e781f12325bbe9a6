"""What a robot run is: the plan (arm pair, which agent drives which arm, start
configurations) and the result (the agents' trajectory, the arms' tracking, physics), with
its summary and files. The modules that compute and draw runs import this one."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dualarm.netcdf_files import write_netcdf
from dualarm.output_sets import output_set, published
from dualarm.outputs import write_text_atomic
from dualarm.robot.models import ArmPair
from dualarm.robot.resolved_rate import Reference, Tracking


@dataclass
class RobotPlan:
    robot: str
    pair: ArmPair
    sides: dict[str, str]  # agent name → arm side
    q0: dict[str, np.ndarray]  # side → start configuration
    grasp: Any = None  # the GraspScenario when kind = "grasp"
    arms_scenario: Any = None  # the end-effector scenario (obstacles, agents)


def _arm_summary(plan: RobotPlan, side: str, tr: Tracking) -> dict[str, Any]:
    chain = plan.pair.arms[side]
    margin = np.minimum(tr.q - chain.lower, chain.upper - tr.q)
    t_idx, j = np.unravel_index(np.argmin(margin), margin.shape)
    frac = margin / (chain.upper - chain.lower)
    return {
        "agent": next(a for a, s in plan.sides.items() if s == side),
        "chain": chain.name,
        "joints": chain.n,
        "position_error_max": float(tr.position_error.max()),
        "position_error_rms": float(np.sqrt(np.mean(tr.position_error**2))),
        "position_error_final": float(tr.position_error[-1]),
        "orientation_error_max": float(tr.orientation_error.max()),
        "orientation_error_rms": float(np.sqrt(np.mean(tr.orientation_error**2))),
        "joint_limit_margin_min": float(margin[t_idx, j]),
        "joint_limit_margin_joint": int(j) + 1,
        "joint_limit_margin_fraction_min": float(frac.min()),
        "manipulability_min": float(tr.manipulability.min()),
        "damping_max": float(tr.damping.max()),
        "joint_speed_max_fraction": float((np.abs(tr.qdot) / chain.velocity).max()),
    }


@dataclass
class RobotResult:
    """The agents' trajectory plus what the arms did (per side :class:`Tracking`): the data,
    its summary and its files (:class:`dualarm.robot.run.RobotRun` adds the pictures)."""

    plan: RobotPlan
    traj: Any
    ref: Reference
    tracks: dict[str, Tracking]
    physics: dict[str, Any] | None = None
    frame: np.ndarray | None = None  # a MuJoCo render (H, W, 3), if one was made
    mujoco: tuple | None = None  # the replay's (model, data), for renders
    mujoco_history: dict[str, Any] | None = None  # its joint history, for the animation

    def summary(self) -> dict[str, Any]:
        s = self.traj.summary()
        pair = self.plan.pair
        s["robot"] = {
            "robot": self.plan.robot,
            "arms_model": pair.name,
            "time_scaling": {
                "v_max": pair.v_max,
                "w_max": pair.w_max,
                "agent_duration_s": float(self.traj.data.time.values[-1]),
                "arm_duration_s": float(self.ref.t[-1]),
            },
            "control": {
                "dt": pair.params.dt,
                "gain": pair.params.gain,
                "damping_max": pair.params.damping_max,
                "w0": pair.params.w0,
                "null_gain": pair.params.null_gain,
            },
            "arms": {side: _arm_summary(self.plan, side, tr) for side, tr in self.tracks.items()},
        }
        if self.physics is not None:
            s["robot"]["physics"] = self.physics
        return s

    def write_outputs(self, out: Path, csv: bool = False) -> dict[str, Path]:
        """The agents' outputs, ``summary.json`` with the robot section, and ``robot.nc``, as
        one set (all or none)."""
        import json

        import xarray as xr

        with output_set(Path(out)) as staging:
            written = self.traj.write_files(staging, csv=csv)
            write_text_atomic(written["summary"], json.dumps(self.summary(), indent=2) + "\n")
            ds = xr.Dataset(coords={"time": self.ref.t})
            for side, tr in self.tracks.items():
                ds[f"{side}_q"] = (("time", f"{side}_joint"), tr.q)
                ds[f"{side}_pose"] = (("time", "pose"), tr.pose)
                ideal = self.ref.pose[:, self.agent_index(side)]
                ds[f"{side}_ideal"] = (("time", "pose"), ideal)
                ds[f"{side}_position_error"] = ("time", tr.position_error)
                ds[f"{side}_manipulability"] = ("time", tr.manipulability)
            ds = ds.assign_coords(pose=["x", "y", "theta"])
            written["robot"] = write_netcdf(ds, staging / "robot.nc")
        return published(written, staging, Path(out))

    def agent_index(self, side: str) -> int:
        agents = [str(a) for a in self.traj.data.agent.values]
        return agents.index(next(a for a, s in self.plan.sides.items() if s == side))

"""The trajectory of a grasp: the hands' run and every fingertip's, on one time axis."""

from __future__ import annotations

from typing import Any

import numpy as np

from dualarm.end_effectors.trajectory import Trajectory

REST_SPEED = 1e-4  # m/s: a fingertip pressed against the object is at rest below this


class GraspTrajectory(Trajectory):
    """End effectors (every variable of :class:`Trajectory`) plus ``finger_offset`` (hand frame)
    and ``finger_position`` (world) over (time, finger, axis), ``finger_margin`` over
    (time, finger, constraint) and ``finger_hand`` (finger) naming each finger's hand."""

    def summary(self) -> dict[str, Any]:
        s = super().summary()
        d = self.data
        last = d.isel(time=-1)
        fingers: list[dict[str, Any]] = []
        for name in d.finger.values:
            gap = float(last.finger_gap.sel(finger=name))
            err = float(
                np.linalg.norm(
                    last.finger_offset.sel(finger=name).values
                    - d.finger_goal.sel(finger=name).values
                )
            )
            low = d.finger_margin.sel(finger=name).min("time")
            pressing = "finger_goal_inside" in d and bool(d.finger_goal_inside.sel(finger=name))
            speed = float(d.finger_final_speed.sel(finger=name)) if pressing else None
            fingers.append(
                {
                    "name": str(name),
                    "hand": str(d.finger_hand.sel(finger=name).values),
                    "position_error": err,
                    "gap_to_object": gap,
                    # a goal inside the object (avoid_object): the fingertip rests on it
                    "goal_inside_object": pressing,
                    "final_speed": speed,
                    "min_margin": {
                        str(c): float(low.sel(constraint=c)) for c in d.constraint.values
                    },
                }
            )
        grip = float(d.attrs["grip_distance"])
        fingers_ok = all(
            0 < f["gap_to_object"] <= grip
            and (
                f["position_error"] <= 1e-4
                or f["goal_inside_object"]
                and f["final_speed"] <= REST_SPEED
            )
            for f in fingers
        )
        never_inside = bool(float(d.finger_gap.min()) > 0)
        s["kind"] = "grasp"
        s["fingers"] = fingers
        # the fingers' own integrations (one per hand): steps taken and steps refused for
        # leaving the feasible set (0 where Theorem 5.1 alone keeps every margin positive)
        s["finger_steps"] = int(d.attrs.get("finger_steps", 0))
        s["finger_rejected_steps"] = int(d.attrs.get("finger_rejected_steps", 0))
        s["min_margin"] = {
            str(c): float(d.finger_margin.sel(constraint=c).min()) for c in d.constraint.values
        }
        s["grasp"] = {
            "held": bool(s["converged"] and fingers_ok and never_inside),
            "hands_converged": s["converged"],
            "fingers_closed": fingers_ok,
            "fingers_never_inside_object": never_inside,
            "grip_distance": grip,
            "hands_t_final": float(d.attrs.get("hands_t_final", s["t_final"])),
        }
        return s

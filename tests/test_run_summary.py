"""The terminal's summary lines (run_summary.py): headings wrapped, a grasp's verdict in words."""

from __future__ import annotations

import math

from dualarm.run_summary import run_summary_lines
from dualarm.scenario_kind import kind_named


def _summary(**extra):
    agent = {"name": "leader", "final": [0.1, 0.0, -math.pi / 2],
             "goal": [0.1, 0.0, 3 * math.pi / 2], "position_error": 1e-4,
             "heading_error": 1e-6}  # fmt: skip
    return {"scenario": "s", "law": "hybrid", "solver": "rk4", "reason": "converged",
            "t_final": 1.0, "steps": 10, "rejected_steps": 0, "wall_s": 0.1, "agents": [agent],
            "V_initial": 1.0, "V_final": 0.0, "min_clearance": 0.01, **extra}  # fmt: skip


def test_goal_headings_print_wrapped_like_the_final_ones():
    row = run_summary_lines(_summary())[2]
    assert row.count("-1.571") == 2 and "4.712" not in row, row


def test_a_grasp_says_whether_the_object_is_held():
    held = {"held": True, "hands_converged": True, "fingers_closed": True}
    grasp_lines = kind_named("grasp").summary_lines  # the grasp kind adds its verdict
    assert grasp_lines(_summary(grasp=held))[-1] == (
        "grasp: the object is held (hands arrived, fingers closed)"
    )
    dropped = {"held": False, "hands_converged": True, "fingers_closed": False,
               "fingers_never_inside_object": False}  # fmt: skip
    assert grasp_lines(_summary(grasp=dropped))[-1] == (
        "grasp: the object is not held (hands arrived, fingers did not close, "
        "a fingertip entered the object)"
    )


def test_a_swarm_says_how_many_arrived_and_a_constant_v_shows_its_change():
    agent = {"final": [0.0, 0.0, 0.0], "goal": [0.0, 0.0, 0.0], "heading_error": 0.0}
    agents = [{**agent, "name": f"a{i}", "position_error": 0.02 if i < 3 else 1e-4}
              for i in range(30)]  # fmt: skip
    lines = run_summary_lines(_summary(agents=agents, V_initial=30.0, V_final=30.0 - 7e-15,
                                       tolerances={"position": 0.01, "heading": 0.05}))  # fmt: skip
    assert "agents at their goals: 27 of 30 (within 0.01 m, 0.05 rad)" in lines
    assert lines[-1].startswith("V: 30 → 30 (ΔV = -7.1e-15)")
    two = run_summary_lines(_summary())  # a few agents: the table says it all, V changes
    assert not any(line.startswith("agents at their goals") for line in two)
    assert two[-1].startswith("V: 1 → 0;")


def test_refused_steps_are_explained_where_there_are_any():
    assert not any(line.startswith("refused steps") for line in run_summary_lines(_summary()))
    lines = run_summary_lines(_summary(rejected_steps=3))
    assert "3 refused" in lines[0] and lines[1].startswith("refused steps: 3 tried and taken")

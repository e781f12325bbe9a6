"""How the pictures draw each kind of run: one :class:`Drawing` per figure kind.

A scenario kind (:mod:`dualarm.kinds`) chooses its drawing (``ScenarioKind.drawing`` for a run,
``scenario_drawing`` for a scenario before it runs), so the generic picture code — the
animation (:mod:`~dualarm.viz.animate`), the interactive page (:mod:`~dualarm.viz.view`) and the
field slices (:mod:`~dualarm.viz.field`) — asks the drawing, never the kind's name. A plugin
kind that wants these pictures returns a :class:`Drawing` subclass of its own.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from dualarm.viz import animate, field, view

Margin = tuple[str, Any, str]  # label, series over time, colour


class Drawing:
    """The end effectors' drawing (the default): agents in the plane, their fields, their
    clearance over time. Subclasses override what their runs draw differently."""

    fingers_in_hand_frame = False  # a finger's field drawn in its moving hand's frame
    planar_fingers = False  # the end effectors carry fingers in their plane (a grasp)

    def check(self, sc: Any) -> None:
        """Refuse what this drawing cannot show (called before drawing)."""

    def three_d(self, sc: Any) -> bool:
        return False

    def agent_names(self, sc: Any) -> list[str]:
        """Whose fields can be drawn."""
        return [a.name for a in sc.agents]

    def field_arms(self, sc: Any) -> Any | None:
        """The end-effector scenario whose agents' fields span the arm extent (None: none)."""
        return sc

    def field_needs_run(self, agent: str) -> bool:
        """Whether ``agent``'s field at t = 0 needs the run (placed by it)."""
        return False

    def field_slice(
        self, sc: Any, traj: Any, k: int | None, agent: str, t: float, n: int, extent: Any,
        hand_frame: bool,
    ) -> field.FieldSlice:  # fmt: skip
        return field.arm_field_slice(sc, sc, traj, k, agent, t, n, extent, hand_frame)

    def animation_scene(self, traj: Any, size: int, dpi: int):
        return animate.arm_scene(traj, size, dpi, wide=False)

    def view_scene(self, b: Any, traj: Any, sc: Any, d: Any, three_d: bool) -> None:
        view.arm_view_scene(b, traj, sc, d, with_fingers=False)

    def margins(self, traj: Any) -> Iterator[Margin]:
        return view.clearance_margins(traj, with_fingers=False)


class FingerDrawing(Drawing):
    """The fingertips of one hand in their sectors, in 2D or 3D."""

    def three_d(self, sc: Any) -> bool:
        return sc.hand.dim == 3

    def agent_names(self, sc: Any) -> list[str]:
        return [f.name for f in sc.fingers]

    def field_arms(self, sc: Any) -> None:
        return None

    def field_slice(self, sc, traj, k, agent, t, n, extent, hand_frame) -> field.FieldSlice:
        return field.finger_field_slice(sc, traj, k, agent, t, n)

    def animation_scene(self, traj: Any, size: int, dpi: int):
        return animate.finger_scene(traj, size, dpi)

    def view_scene(self, b, traj, sc, d, three_d: bool) -> None:
        view.finger_view_scene(b.fig, b.add, sc, d, b.upto, three_d)

    def margins(self, traj: Any) -> Iterator[Margin]:
        return view.finger_margins(traj)


class NetworkDrawing(Drawing):
    """Agents with neighbour sets, their edges' allowed regions (2D only)."""

    def check(self, sc: Any) -> None:
        from dualarm.viz.network import require_2d

        require_2d(sc)

    def agent_names(self, sc: Any) -> list[str]:
        moving = {e.agent for _, e in sc.all_edges()}  # those with neighbours have a φ
        return [a.name for a in sc.agents if a.name in moving]

    def field_arms(self, sc: Any) -> None:
        return None

    def field_slice(self, sc, traj, k, agent, t, n, extent, hand_frame) -> field.FieldSlice:
        return field.network_field_slice(sc, traj, k, agent, t, n)

    def animation_scene(self, traj: Any, size: int, dpi: int):
        from dualarm.viz.animate_network import network_scene

        return network_scene(traj, size, dpi)

    def view_scene(self, b, traj, sc, d, three_d: bool) -> None:
        from dualarm.viz.view_network import network_scene

        network_scene(b.fig, b.add, sc, d, b.upto)

    def margins(self, traj: Any) -> Iterator[Margin]:
        return view.edge_margins(traj)


class GraspDrawing(Drawing):
    """End effectors carrying planar fingers: the object closer beside the agents."""

    fingers_in_hand_frame = True
    planar_fingers = True

    def agent_names(self, sc: Any) -> list[str]:
        arms = [a.name for a in sc.arms.agents]
        return arms + [f"{h.agent}.{f.name}" for h in sc.hands for f in h.fingers]

    def field_arms(self, sc: Any) -> Any:
        return sc.arms

    def field_slice(self, sc, traj, k, agent, t, n, extent, hand_frame) -> field.FieldSlice:
        return field.arm_field_slice(sc, sc.arms, traj, k, agent, t, n, extent, hand_frame)

    def animation_scene(self, traj: Any, size: int, dpi: int):
        return animate.arm_scene(traj, size, dpi, wide=True)

    def view_scene(self, b, traj, sc, d, three_d: bool) -> None:
        view.arm_view_scene(b, traj, sc, d, with_fingers=True)

    def margins(self, traj: Any) -> Iterator[Margin]:
        return view.clearance_margins(traj, with_fingers=True)


class Grasp3dDrawing(GraspDrawing):
    """End effectors carrying hands lifted to 3D: the fingers in their hands' frames."""

    fingers_in_hand_frame = False
    planar_fingers = False

    def three_d(self, sc: Any) -> bool:
        return True

    def field_needs_run(self, agent: str) -> bool:
        return "." in agent  # a finger's field is placed where the run put its hand

    def field_slice(self, sc, traj, k, agent, t, n, extent, hand_frame) -> field.FieldSlice:
        return field.arm_field_slice(
            sc, sc.arms, traj, k, agent, t, n, extent, hand_frame, fingers_3d=True
        )

    def animation_scene(self, traj: Any, size: int, dpi: int):
        from dualarm.viz.animate_grasp3d import grasp3d_scene

        return grasp3d_scene(traj, size, dpi)

    def view_scene(self, b, traj, sc, d, three_d: bool) -> None:
        from dualarm.viz.view_grasp3d import grasp3d_scene

        grasp3d_scene(b.fig, b.add, sc, d, b.upto)


__all__ = [
    "Drawing",
    "FingerDrawing",
    "GraspDrawing",
    "Grasp3dDrawing",
    "Margin",
    "NetworkDrawing",
]

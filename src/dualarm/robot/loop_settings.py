"""Settings of the closed loop (``dualarm run … --robot mujoco --loop KEY=VALUE``), validated:
a bad value is a one-line :class:`~dualarm.errors.ScenarioError` naming the key and the fix."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from dualarm.errors import ScenarioError

EVALUATIONS = ("auto", "native", "xla")  # how the tick is compiled (robot.loop_controller)
CONTROLLERS = ("agents", "mink")  # what drives the arms in the approach (robot.mink_baseline)
# the arms' collision model: capsules on the DH rows' links, or fitted to the robot's
# published collision meshes (the Panda pair; robot.models.panda_mesh_pair)
LINK_GEOMETRIES = ("rows", "meshes")
PHYSICS_HZ = (250, 2000)  # the MuJoCo step rate's range; the control period is whole steps
SHORT_HOLD = 1.0  # s: a hold up to this long runs without no-slip iterations ("auto")
NOSLIP_LONG = 5  # no-slip iterations of a longer hold or a pushed object


@dataclass(frozen=True)
class LoopSettings:
    rate_hz: float = 250.0  # control rate (Hz): physics_hz / rate_hz must be a whole number
    physics_hz: float = 500.0  # MuJoCo steps per second (its timestep 1 / physics_hz: 2 ms)
    noise_position: float = 0.0  # m: std of the Gaussian noise on each sensed x, y
    noise_heading: float = 0.0  # rad: std of the noise on each sensed heading
    delay_ticks: int = 0  # the law sees poses this many control ticks old
    seed: int = 0  # of the noise
    u_max: float | None = None  # m/s: (u, ω) saturation; default the arm pair's v_max
    omega_max: float | None = None  # rad/s; default the arm pair's w_max
    torque_scale: float = 1.0  # actuator torque limits × this (actuator saturation)
    lift: float = 0.05  # m the object is lifted
    hold: float = 1.0  # s it must stay held after the lift
    noslip: int | None = None  # MuJoCo's no-slip iterations; None ("auto"): NOSLIP_LONG for a
    # hold longer than SHORT_HOLD or a push on the object, else 0 (the studies' runs)
    approach_time: float = 40.0  # s: the hands must enclose the object within this
    finger_time: float = 12.0  # s: the fingers must close within this
    finger_speedup: float = 4.0  # the finger law (5.3) run this many times faster (time scale)
    arrive_position: float = 0.015  # m: a hand has arrived within this of its goal
    arrive_heading: float = 0.05  # rad
    stall_window: float = 3.0  # s: the hands' distance to their goals must shrink 1 % per window
    Kw: float = 10.0  # 1/s: the law's heading gain on the robot is at most this
    arrive_radius: float = 0.01  # m: the hybrid law's arrive radius on the robot
    retreats: int = 3  # joint-space retreats to the start posture per arm and run (0: none)
    link_clearance: float = 0.08  # m: d₀ of the links' null-space clearance (0: off)
    clearance_gain: float = 20.0  # rad/s: its gain k_c
    arm_obstacles: float = 0.0  # m: the other arm's links, grown by this, in each hand's
    # field (capsule obstacles; 0: off)
    windup: float = 0.02  # rad: the integrated joint command stays this close to the measured
    safety_distance: float = 0.02  # m: the safety filter keeps each link this clear (0: off)
    safety_rate: float = 5.0  # 1/s: γ, how fast a clearance may shrink toward it, per metre
    move_object_x: float = 0.0  # m: someone moves the object by this (x, y) at move_object_at
    move_object_y: float = 0.0  # (a disturbance; the grasp follows the sensed object)
    move_object_at: float = 1.0  # s
    push_object_x: float = 0.0  # N: a side force on the held object (x, y, at its centre of
    push_object_y: float = 0.0  # mass), push_object_at s into the hold, for push_object_for s
    push_object_at: float = 1.0  # s after the hold begins
    push_object_for: float = 1.0  # s
    record: bool = True  # keep every tick's state (animation, robot.nc)
    evaluate: str = "auto"  # the tick as generated C ("native"), with XLA ("xla"), or "auto"
    controller: str = "agents"  # the approach: the agents' law, or the mink IK baseline
    link_geometry: str = "rows"  # the links' capsules (plant and controller): LINK_GEOMETRIES

    @property
    def noslip_iterations(self) -> int:
        """``noslip``, or what "auto" means for this run: MuJoCo's soft friction lets a held
        object creep ≈ 2 mm/s between the fingertips, harmless over the studies' 1 s hold, a
        slip 3 s into a 30 s one; the no-slip iterations remove the creep for ≈ 11 % more
        wall time (docs/robot.md, "Long holds")."""
        if self.noslip is not None:
            return self.noslip
        pushed = self.push_object_x != 0.0 or self.push_object_y != 0.0
        return NOSLIP_LONG if self.hold > SHORT_HOLD or pushed else 0

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def substeps(self) -> int:
        return round(self.physics_hz / self.rate_hz)


KEYS = {f.name: f for f in fields(LoopSettings)}
# the keys that name one of a few choices
CHOICES = {"evaluate": EVALUATIONS, "controller": CONTROLLERS, "link_geometry": LINK_GEOMETRIES}
RULES = {  # key: (lowest, highest, what the number is)
    "noise_position": (0.0, 0.05, "m"),
    "noise_heading": (0.0, 0.5, "rad"),
    "delay_ticks": (0, 100, "control ticks"),
    "u_max": (1e-3, 5.0, "m/s"),
    "omega_max": (1e-3, 20.0, "rad/s"),
    "torque_scale": (1e-3, 1.0, "(fraction of the rated torque)"),
    "lift": (1e-3, 0.15, "m"),
    "hold": (0.0, 30.0, "s"),
    "approach_time": (0.1, 600.0, "s"),
    "finger_time": (0.1, 600.0, "s"),
    "finger_speedup": (0.1, 100.0, "×"),
    "arrive_position": (1e-4, 0.05, "m"),
    "arrive_heading": (1e-3, 0.5, "rad"),
    "stall_window": (0.1, 60.0, "s"),
    "seed": (0, 2**32 - 1, ""),
    "retreats": (0, 20, "retreats per arm"),
    "link_clearance": (0.0, 0.3, "m"),
    "clearance_gain": (0.0, 100.0, "rad/s"),
    "safety_distance": (0.0, 0.1, "m"),
    "windup": (1e-3, 1.0, "rad"),
    "arm_obstacles": (0.0, 0.2, "m"),
    "safety_rate": (0.1, 100.0, "1/s"),
    "noslip": (0, 100, "iterations"),
    "move_object_x": (-0.2, 0.2, "m"),
    "move_object_y": (-0.2, 0.2, "m"),
    "move_object_at": (0.0, 600.0, "s"),
    "push_object_x": (-50.0, 50.0, "N"),
    "push_object_y": (-50.0, 50.0, "N"),
    "push_object_at": (0.0, 30.0, "s into the hold"),
    "push_object_for": (0.004, 30.0, "s"),
    "Kw": (0.01, 1000.0, "1/s"),
    "arrive_radius": (1e-5, 0.05, "m"),
}


def approach_driver(law: str, controller: str) -> str:
    """What drives the arms in the approach, for summaries: "hybrid law", "mink IK baseline"."""
    return f"{law} law" if controller == "agents" else f"{controller} IK baseline"


def _number(key: str, text: str, integer: bool) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(
            f"--loop {key}", f"{text!r} is not a number; give e.g. {key}=1"
        ) from None
    if not math.isfinite(value):
        raise ScenarioError(f"--loop {key}", "must be finite")
    if integer and value != int(value):
        raise ScenarioError(f"--loop {key}", f"{text!r} must be a whole number")
    return int(value) if integer else value


def check_settings(s: LoopSettings) -> LoopSettings:
    """Every value inside its range; the control period a whole number of physics steps."""
    for key, (lo, hi, unit) in RULES.items():
        v = getattr(s, key)
        if v is not None and not lo <= v <= hi:
            raise ScenarioError(f"--loop {key}", f"{v:g} is outside [{lo:g}, {hi:g}] {unit}")
    r, p = s.rate_hz, s.physics_hz
    if not PHYSICS_HZ[0] <= p <= PHYSICS_HZ[1]:
        raise ScenarioError(
            "--loop physics_hz", f"{p:g} Hz is outside [{PHYSICS_HZ[0]}, {PHYSICS_HZ[1]}] Hz"
        )
    if not (50 <= r <= p) or abs(p / r - round(p / r)) > 1e-9:
        raise ScenarioError(
            "--loop rate_hz",
            f"{r:g} Hz: must divide the {p:g} Hz physics rate (e.g. {p:g}, {p / 2:g}, {p / 4:g})",
        )
    return s


def parse_loop(items: list[str] | None, base: LoopSettings | None = None) -> LoopSettings:
    """``["rate_hz=250", "noise_position=0.001", …]`` → :class:`LoopSettings`."""
    s = base or LoopSettings()
    values: dict[str, Any] = {}  # key → value of that field (keys from the command line)
    for item in items or []:
        key, eq, text = item.partition("=")
        key = key.strip().replace("-", "_")
        if not eq:
            raise ScenarioError("--loop", f"{item!r}: write KEY=VALUE, e.g. rate_hz=250")
        if key not in KEYS:
            raise ScenarioError(f"--loop {key}", f"unknown key; one of {', '.join(KEYS)}")
        if key in CHOICES:
            if text not in CHOICES[key]:
                raise ScenarioError(f"--loop {key}", f"{text!r}: one of {', '.join(CHOICES[key])}")
            values[key] = text
            continue
        if key == "noslip" and text.strip().lower() == "auto":
            values[key] = None
            continue
        if key == "noslip" and not text.strip().lstrip("-").isdigit():
            raise ScenarioError("--loop noslip", f"{text!r}: a whole number of iterations, or auto")
        if key == "record":
            if text.lower() not in ("true", "false", "1", "0"):
                raise ScenarioError("--loop record", "must be true or false")
            values[key] = text.lower() in ("true", "1")
            continue
        whole = key in ("delay_ticks", "seed", "retreats", "noslip")
        values[key] = _number(key, text.strip(), whole)
    return check_settings(replace(s, **values))


__all__ = [
    "CONTROLLERS",
    "KEYS",
    "LINK_GEOMETRIES",
    "NOSLIP_LONG",
    "SHORT_HOLD",
    "LoopSettings",
    "check_settings",
    "parse_loop",
]

"""The fingertips of a hand (Chapter 5): scenarios, simulation and figures."""

from dualarm.fingers.model import Finger, FingerScenario, Hand
from dualarm.fingers.run import FingerTrajectory, simulate_fingers

__all__ = ["Finger", "FingerScenario", "FingerTrajectory", "Hand", "simulate_fingers"]

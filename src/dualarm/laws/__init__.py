"""Feedback laws (4.1) and (4.4) for the end-effector agents."""

from dualarm.laws.feedback import LAWS, LawOutput, feedback, heading_error
from dualarm.laws.heading import THETA_NH_READINGS, desired_heading

__all__ = ["LAWS", "THETA_NH_READINGS", "LawOutput", "desired_heading", "feedback", "heading_error"]

"""Feedback laws of the end-effector agents: (4.1), (4.4), the hybrid and modulated laws and the
CBF-QP baseline, by name.

Each law module registers its law (:mod:`dualarm.laws.registry`, a
:class:`~dualarm.registry.Registry` that imports this package's modules the first time a law
is asked for): a new law is one new file in this package.
"""

from dualarm.laws.feedback import feedback
from dualarm.laws.heading import THETA_NH_READINGS, desired_heading
from dualarm.laws.registry import Law, LawOutput, law_named, law_names, register_law
from dualarm.laws.terms import heading_error

__all__ = [
    "THETA_NH_READINGS",
    "Law",
    "LawOutput",
    "desired_heading",
    "feedback",
    "heading_error",
    "law_named",
    "law_names",
    "register_law",
]

"""The end effectors (Chapter 4) as a scenario kind's package, like :mod:`dualarm.fingers`,
:mod:`dualarm.network` and :mod:`dualarm.grasp`: unicycle agents under a dipolar navigation
function and a feedback law (:mod:`dualarm.laws`).

* :mod:`~dualarm.end_effectors.assemble` — a validated scenario as the arrays the law reads;
* :mod:`~dualarm.end_effectors.run` — the closed loop (field → law → unicycle), compiled;
* :mod:`~dualarm.end_effectors.batch` — many scenarios as one batched computation;
* :mod:`~dualarm.end_effectors.analysis` — V, V̇ and the clearances along a run;
* :mod:`~dualarm.end_effectors.outcome` — why a run stopped where it did (stall causes);
* :mod:`~dualarm.end_effectors.trajectory` — the run as a record (:class:`Trajectory`);
* :mod:`~dualarm.end_effectors.swarm` — a ``[swarm]`` table expanded into agents.

The scenario model itself (``Scenario``) is :mod:`dualarm.scenario`'s: the grasp's arms are
one, and the field types it is made of are every kind's.
"""

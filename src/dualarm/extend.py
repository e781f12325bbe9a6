"""The extension API: everything a law, an obstacle shape or a scenario kind written outside the
package needs, from one module (docs/extending.md has a worked example of each).

A plugin is a Python module that defines its types and registers them::

    from dualarm.extend import Law, LawOutput, own_gradients, register_law
    register_law(Law(name="mine", title="my law", evaluate=my_evaluate, branches={60: "mine"}))

and is loaded with ``dualarm --plugin my_law.py run fig4 --law mine`` (a file), through the
entry-point group ``dualarm.plugins`` of an installed package (``[project.entry-points.
"dualarm.plugins"] mine = "my_package.my_law"``), or in Python by importing it (the API takes
a :class:`Law` instance wherever it takes a law's name: ``dualarm.simulate(sc, law=MY_LAW)``).

* **Laws** (unicycle agents): :class:`Law`, :class:`LawOutput`, :func:`register_law`; what a
  law reads from the field: :class:`DipolarSystem` (the agents, goals, obstacles, gains),
  :func:`own_gradients` (each agent's own field φ_i and its gradient, (3.2)),
  :func:`desired_heading` (the heading (4.7)), :func:`surroundings_of` (clearances, normals
  and reference directions of every agent to everything it senses, the modulated law's view).
* **Obstacle shapes**: subclass :class:`ObstacleShape` (``kind``, ``parameters``,
  ``core_distance_sq``, ``outline``, ``bounding_circle``; optional ``reference_point``) and
  decorate it with :func:`register_shape`; a scenario then writes ``shape = "<kind>"``
  (:data:`Length` and :data:`Vector`: the validated field types of the built-in shapes).
* **Scenario kinds**: subclass :class:`ScenarioKind` (its model — a :class:`StrictModel` —
  ``simulate``, ``trajectory_class`` and the hooks it supports: ``solver``/``bodies`` (its
  work estimate), ``t_max``, ``summary_lines``, ``plot``, the sweep hooks) and
  :func:`register_kind` an instance; its runs are :class:`RunRecord` objects (the end
  effectors' :class:`Trajectory` is one), its sweep rows' ``status`` the solvers' codes
  (:data:`CONVERGED`, :data:`TIME_LIMIT`, … of :data:`REASONS`).
"""

from __future__ import annotations

from dualarm.end_effectors.trajectory import Trajectory
from dualarm.errors import ScenarioError
from dualarm.fields.dipolar import DipolarSystem, OwnGradient, own_gradients
from dualarm.fields.obstacles import Length, ObstacleShape, Vector, register_shape, unregister_shape
from dualarm.laws.heading import desired_heading
from dualarm.laws.modulated import surroundings as surroundings_of
from dualarm.laws.registry import Law, LawOutput, register_law, unregister_law
from dualarm.plugins import ENTRY_POINT_GROUP, load_entry_points, load_plugin_file
from dualarm.scenario import StrictModel
from dualarm.scenario_kind import ScenarioKind, SweepColumns, register_kind, unregister_kind
from dualarm.solvers import CONVERGED, REASONS, TIME_LIMIT
from dualarm.trajectory import RunRecord

__all__ = [
    "CONVERGED",
    "ENTRY_POINT_GROUP",
    "REASONS",
    "TIME_LIMIT",
    "DipolarSystem",
    "Law",
    "LawOutput",
    "Length",
    "ObstacleShape",
    "OwnGradient",
    "ScenarioError",
    "ScenarioKind",
    "StrictModel",
    "SweepColumns",
    "RunRecord",
    "Trajectory",
    "Vector",
    "desired_heading",
    "load_entry_points",
    "load_plugin_file",
    "own_gradients",
    "register_kind",
    "register_law",
    "register_shape",
    "surroundings_of",
    "unregister_kind",
    "unregister_law",
    "unregister_shape",
]

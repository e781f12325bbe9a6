"""The robot: end-effector agents driving two simulated arms (kinematics and MuJoCo).

The arms and their kinematics
  :mod:`.chains` (serial chains from modified-DH rows, forward kinematics in JAX, Jacobians by
  autodiff), :mod:`.models` (the arm pairs: planar 4R on a common base, two Franka Panda on a
  torso), :mod:`.reach` (every start and goal reachable within the joint limits, checked before
  a run), :mod:`.small_spd` (the unrolled Cholesky of the small systems the tick solves),
  :mod:`.model_chains` (chains read from a robot's URDF or MJCF through MuJoCo's compiler, their
  kinematics in JAX; not yet driven by the loops).

The agents' path replayed by the arms (``--robot planar|spatial|mujoco-replay``)
  :mod:`.run` (``plan_robot`` before the simulation, ``drive`` after it), :mod:`.result` (the
  plan and what the arms did), :mod:`.resolved_rate` (damped least-squares resolved rate),
  :mod:`.link_clearance` (the links kept clear through the null space), :mod:`.mujoco_model`
  (the MJCF and the physics replay of ``grasp``), :mod:`.plot`, :mod:`.animate` (its pictures).

The laws in MuJoCo's loop (``--robot mujoco|mujoco-panda``)
  :mod:`.physics_loop` (the problem and the loop: each tick measure, control, step),
  :mod:`.loop_plant` (MuJoCo's model of a scenario on an arm pair, one run's state in it),
  :mod:`.loop_phases` (the supervisor: the grasp's phases, one handler each),
  :mod:`.loop_replanning` (the retreats to the start posture), :mod:`.loop_checks` (what every
  tick watches, and the verdict), :mod:`.loop_controller` (the tick as one compiled
  function), :mod:`.safety_filter` (the
  control-barrier filter on the joint rates), :mod:`.loop_mjcf` (the two pairs' MJCF),
  :mod:`.loop_settings` (``--loop KEY=VALUE``), :mod:`.loop_command` (``dualarm run``'s closed
  loop: report, files), :mod:`.loop_animate` (its figure and animation).

Random arm starts (``dualarm sweep grasp --robot mujoco --random-starts N``)
  :mod:`.random_starts` (feasible start configurations), :mod:`.start_sweep` (the rows),
  :mod:`.start_processes` (the same rows on one process per core), :mod:`.sweep_command` (the
  command: table, summary, files).
"""

from dualarm.robot.result import RobotPlan, RobotResult
from dualarm.robot.run import ROBOTS, RobotRun, drive, plan_robot

__all__ = ["ROBOTS", "RobotPlan", "RobotResult", "RobotRun", "drive", "plan_robot"]

#!/usr/bin/env bash
# Regenerate every figure in docs/figures (and the summaries beside them).
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p docs/figures
for name in fig4 fig5 fig6 fig7 fig4_first robust ring3 fig8 fig9 fig10 fig11 fig12 fig13 grasp grasp3d consensus neighbours; do
  dualarm run --allow-unconverged "$name" --plot "docs/figures/$name.png" --json > "docs/figures/$name.json"
done
dualarm run --allow-unconverged fig4 --law 1 --set solver.t_max=5 --plot docs/figures/fig4_first_law_k80.png --json \
  > docs/figures/fig4_first_law_k80.json
dualarm run --allow-unconverged fig7 --set field.k=72 --set field.eps_nh=0.1 --set solver.t_max=20 \
  --plot docs/figures/fig7_k72.png --json > docs/figures/fig7_k72.json
for robot in planar spatial mujoco-replay; do
  dualarm run --allow-unconverged grasp --robot "$robot" --plot "docs/figures/robot_grasp_$robot.png" --json \
    > "docs/figures/robot_grasp_$robot.json"
done
# the modulated law (the default) in a cluttered cell (docs/convergence.md)
dualarm run cluttered --plot docs/figures/cluttered.png --json > /dev/null
# the animations and field pictures shown in README.md, docs/visualization.md and docs/robot.md
dualarm animate grasp --out docs/figures/grasp.gif --size 720 --max-frames 100
dualarm run grasp --robot planar --animate docs/figures/robot_grasp_planar.gif --json > /dev/null
dualarm field fig4 --agent leader --time 3 --out docs/figures/field_fig4_leader.png
dualarm field fig8 --agent thumb --out docs/figures/field_fig8_thumb.png
dualarm field fig11 --agent finger --out docs/figures/field_fig11_finger.png
# the laws in MuJoCo's physics loop (docs/robot.md, "The laws in the loop")
dualarm run grasp --robot mujoco --plot docs/figures/robot_loop_planar.png \
  --animate docs/figures/robot_loop_planar.gif --json > docs/figures/robot_loop_planar.json
dualarm run grasp --robot mujoco-panda --plot docs/figures/robot_loop_panda.png \
  --animate docs/figures/robot_loop_panda.gif --json > docs/figures/robot_loop_panda.json

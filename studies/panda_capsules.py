"""How far the published Panda's collision meshes reach outside the closed loop's hand-written
link capsules, and the capsules fitted to those meshes (robot/collision_capsules.py).

    python studies/panda_capsules.py [--configurations 200] [--seed 0]

Needs the extra ``models`` (example-robot-data). Puts the URDF's chain (``panda_link0`` →
``panda_hand_tcp``) on the right arm's base of :func:`dualarm.robot.models.panda_arm` (the
URDF's link frames are Franka's modified-DH frames: the tool poses agree to 1e-12,
tests/test_model_chains.py), draws joint configurations uniformly within the limits, and
reports per link the farthest collision-mesh vertex outside every hand-written capsule of
:func:`dualarm.robot.link_clearance.arm_capsules` — and the fitted capsules' radii.
"""

from __future__ import annotations

import argparse

import numpy as np

from dualarm.robot.collision_capsules import body_balls, chain_capsules, segment_distance
from dualarm.robot.link_clearance import arm_capsules
from dualarm.robot.model_chains import compile_model, example_robot_data, model_chain
from dualarm.robot.models import PANDA_HAND, panda_arm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configurations", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    path = example_robot_data("panda_description/urdf/panda.urdf")
    if path is None:
        raise SystemExit("install the extra 'models' (pip install -e '.[models]')")
    model, _ = compile_model(path)
    dh = panda_arm("right")
    urdf = model_chain(path, "panda_link0", "panda_hand_tcp")
    urdf = type(urdf)(**{**urdf.__dict__, "base": dh.base @ urdf.base})
    names = [model.body(i).name for i in range(model.nbody)]
    vertices = [body_balls(model, names.index(b))[0] for b in urdf.bodies]
    rng = np.random.default_rng(args.seed)
    outside = dict.fromkeys(urdf.bodies, -np.inf)
    for _ in range(args.configurations):
        q = rng.uniform(dh.lower, dh.upper)
        ends, radii = (np.asarray(x) for x in arm_capsules(dh, q, PANDA_HAND))
        for body, T, v in zip(urdf.bodies, np.asarray(urdf.frames(q))[1:-1], vertices, strict=True):
            if len(v) == 0:
                continue
            world = v @ T[:3, :3].T + T[:3, 3]
            pairs = zip(ends, radii, strict=True)
            gaps = [segment_distance(world, e[0], e[1]) - r for e, r in pairs]
            gap = np.min(gaps, axis=0)
            outside[body] = max(outside[body], float(gap.max()))
    fitted = {c.body: c.radius for c in chain_capsules(model, urdf) if c is not None}
    print("| link | farthest mesh vertex outside the hand-written capsules (mm) "
          "| fitted radius (mm) |")  # fmt: skip
    print("|---|---|---|")
    for body, worst in outside.items():
        if body in fitted:
            print(f"| {body} | {1000 * worst:.1f} | {1000 * fitted[body]:.1f} |")
    print(f"\nhand-written: link radius {1000 * dh.link_radius:.0f} mm, palm capsule "
          f"{1000 * float(np.hypot(PANDA_HAND.palm_half[0], PANDA_HAND.palm_half[2])):.1f} mm; "
          f"{args.configurations} configurations, seed {args.seed}")  # fmt: skip


if __name__ == "__main__":
    main()

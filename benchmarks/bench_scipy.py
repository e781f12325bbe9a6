"""Benchmark 3: fig4 written the way a careful user would without dualarm, side by side.

    python benchmarks/bench_scipy.py [--t-end 5]

The baseline builds φ_i of (3.2)–(3.6) symbolically with SymPy (same scenario numbers, taken
from the fig4 scenario file), differentiates it with respect to the agent's own pose,
``lambdify``-s value and gradient to NumPy, implements the second law (4.4) with the dipole
reading of θ_nh, and integrates with ``scipy.integrate.solve_ivp``. Both codes run to
``t_end`` (before convergence, so no stopping rule is involved) in the same process.

Equal final accuracy: a tight reference (dualarm RK4 at dt = 2e-6, cross-checked by
solve_ivp DOP853 at rtol = 1e-12) gives the final poses; dualarm at the scenario's dt = 2e-4
has some error e; solve_ivp (RK45 and DOP853) is run with rtol = atol = 1e-3, 1e-4, … and
the loosest tolerance whose final error is ≤ e is timed. Results: results/scipy.json.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import sympy as sp
from _common import best_of, write
from scipy.integrate import solve_ivp

import dualarm as da
from dualarm.end_effectors.assemble import assemble_system, initial_poses, step_control
from dualarm.end_effectors.run import segment_runner
from dualarm.fields.dipolar import split_structure

da.configure()  # float64 and the reproducible ISA: these use the lower layers directly


def sympy_fig4(sc):
    """Value and own-pose gradient of φ_1, φ_2 as NumPy functions of the 6 pose numbers."""
    s = assemble_system(sc)
    f = sc.field
    x = sp.symbols("x0 y0 t0 x1 y1 t1", real=True)
    p = [sp.Matrix(x[0:3]), sp.Matrix(x[3:6])]
    A, b = sp.Matrix(s.edge_A[0]), sp.Matrix(s.edge_b[0])
    sigma, c = float(s.edge_sigma[0]), float(s.edge_c[0])
    lam = f.lam

    def nsq(d):
        return d[0] ** 2 + d[1] ** 2 + lam * d[2] ** 2

    target = sp.Matrix([*(A * p[0][:2, :] + b), sigma * p[0][2] + c])  # T(p_leader)
    err = p[1] - target
    goals = [sp.Matrix(s.goal[0]), target]
    gammas = [nsq(p[0] - goals[0]) + f.Kc * nsq(err), nsq(err)]
    center, r_obst = s.obstacle_center[0], float(s.obstacle_radius[0])
    funcs = []
    for i in range(2):
        gd = goals[i]
        along = (p[i][0] - gd[0]) * sp.cos(gd[2]) + (p[i][1] - gd[1]) * sp.sin(gd[2])
        H = f.eps_nh + f.h * along**2
        j = 1 - i
        G = ((p[i][0] - p[j][0]) ** 2 + (p[i][1] - p[j][1]) ** 2) * (
            (p[i][0] - center[0]) ** 2 + (p[i][1] - center[1]) ** 2 - r_obst**2
        )
        phi = gammas[i] / (gammas[i] ** f.k + H * G) ** (1 / f.k)
        grad = [sp.diff(phi, v) for v in p[i]]
        goal_num = sp.lambdify([x], list(gd), "numpy")
        funcs.append((sp.lambdify([x], grad, "numpy"), goal_num))
    return funcs


def make_rhs(sc, funcs):
    g = sc.gains

    def rhs(_t, y):
        out = np.empty(6)
        for i, (grad_f, goal_f) in enumerate(funcs):
            px, py, th = y[3 * i : 3 * i + 3]
            gx, gy, gth = grad_f(y)
            xd, yd, thd = goal_f(y)
            c, s_ = np.cos(th), np.sin(th)
            S = gx * c + gy * s_
            Z = g.Ku * (gx * gx + gy * gy) + g.Kz * ((px - xd) ** 2 + (py - yd) ** 2)
            sd = 1.0 if (px - xd) * np.cos(thd) + (py - yd) * np.sin(thd) >= 0 else -1.0
            th_nh = np.arctan2(sd * gy, sd * gx) if (gx != 0 or gy != 0) else 0.0
            e = (th_nh - th + np.pi) % (2 * np.pi) - np.pi
            delta = g.Kw * gth * e - abs(S) * Z
            omega = g.Kw * e if delta < 0 else -g.Kw * gth
            u = -(1.0 if S >= 0 else -1.0) * Z
            out[3 * i : 3 * i + 3] = (u * c, u * s_, omega)
        return out

    return rhs


DUALARM_CONFIGS = [  # (label, overrides): the scenario's own RK4 step, and adaptive DOPRI5
    ("rk4 dt=2e-4 (fig4 default)", {"solver.method": "rk4", "solver.dt": 2e-4}),
    ("rk4 dt=1e-3", {"solver.method": "rk4", "solver.dt": 1e-3}),
    ("dopri5 rtol=1e-6", {"solver.method": "dopri5", "solver.rtol": 1e-6, "solver.atol": 1e-9}),
    ("dopri5 rtol=1e-8", {"solver.method": "dopri5", "solver.rtol": 1e-8, "solver.atol": 1e-11}),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=5.0)
    args = ap.parse_args()
    T = args.t_end
    base = {"solver.t_max": T, "solver.record_dt": T / 10}
    sc = da.load_scenario("fig4", base)
    y0 = np.array([a.start for a in sc.agents]).reshape(-1)

    def scenario(overrides):
        return da.load_scenario("fig4", {**base, **overrides})

    def final(traj):
        d = traj.data
        return np.stack([d.x.values[-1], d.y.values[-1], d.theta.values[-1]], axis=1).reshape(-1)

    def runner_only(s):
        """The compiled integration alone (what simulate() drives segment by segment)."""
        numbers, structure = split_structure(assemble_system(s))
        run = segment_runner(s.law, s.theta_nh, s.solver.method, 2, structure)
        args_ = (numbers, initial_poses(s), step_control(s), 0.0, T, s.solver.dt)
        tol = (s.stop.position_tol, s.stop.heading_tol)
        return lambda: np.asarray(run(*args_, *tol).y_final).reshape(-1)

    t0 = time.perf_counter()
    funcs = sympy_fig4(sc)
    rhs = make_rhs(sc, funcs)
    sympy_build_s = time.perf_counter() - t0

    ref = final(da.simulate(scenario({"solver.dt": 2e-6})))
    with np.errstate(all="ignore"):  # the direct formula overflows (γ^80) in rejected trials
        ref_scipy = solve_ivp(rhs, (0, T), y0, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]

    dualarm_rows = []
    for label, overrides in DUALARM_CONFIGS:
        s = scenario(overrides)
        t0 = time.perf_counter()
        y = final(da.simulate(s))  # includes compilation
        first = time.perf_counter() - t0
        fn = runner_only(s)
        fn()
        dualarm_rows.append(
            {
                "config": label,
                "error": float(np.max(np.abs(y - ref))),
                "runner_error": float(np.max(np.abs(fn() - ref))),
                "simulate_first_call_s": first,
                "simulate": best_of(lambda s=s: da.simulate(s), 3),
                "runner_only": best_of(fn, 5),
            }
        )
        print(dualarm_rows[-1]["config"], dualarm_rows[-1]["error"], flush=True)

    scipy_rows = []
    for method in ("RK45", "DOP853"):
        for tol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11):
            with np.errstate(all="ignore"):
                timing = best_of(
                    lambda m=method, t=tol: solve_ivp(rhs, (0, T), y0, method=m, rtol=t, atol=t),
                    2,
                )
                sol = solve_ivp(rhs, (0, T), y0, method=method, rtol=tol, atol=tol)
            err = float(np.max(np.abs(sol.y[:, -1] - ref)))
            scipy_rows.append(
                {"method": method, "tol": tol, "timing": timing, "nfev": sol.nfev, "error": err}
            )
            print(f"{method} tol={tol:g}: {timing['wall_s']:.3f} s, nfev={sol.nfev}, err {err:.2e}")
    comparisons = []
    for row in dualarm_rows:
        matched = [r for r in scipy_rows if r["error"] <= row["error"]]
        if not matched:
            comparisons.append({"config": row["config"], "scipy": None})
            continue
        best = min(matched, key=lambda r: r["timing"]["wall_s"])
        comparisons.append(
            {
                "config": row["config"],
                "dualarm_error": row["error"],
                "scipy": f"{best['method']} tol={best['tol']:g}",
                "scipy_error": best["error"],
                "scipy_wall_s": best["timing"]["wall_s"],
                "ratio_vs_simulate": best["timing"]["wall_s"] / row["simulate"]["wall_s"],
                "ratio_vs_runner": best["timing"]["wall_s"] / row["runner_only"]["wall_s"],
                "ratio_vs_simulate_first_call": best["timing"]["wall_s"]
                / row["simulate_first_call_s"],
            }
        )
    for c in comparisons:
        print(c)
    result = {
        "t_end": T,
        "reference": "dualarm rk4 dt=2e-6",
        "reference_vs_scipy_dop853_1e-12": float(np.max(np.abs(ref - ref_scipy))),
        "sympy_build_s": sympy_build_s,
        "dualarm_runs": dualarm_rows,
        "scipy_runs": scipy_rows,
        "comparisons": comparisons,
    }
    print(write("scipy", result))


if __name__ == "__main__":
    main()

"""Shooting in flat coordinates, a one-off investigation; prints one JSON object.

The arm is differentially flat in θ: with x = (θ, θ̇, θ̈, θ⃛) and u = θ⁗ constant per stage the
dynamics are a chain of integrators (exact, linear gaps: no Hessian), τ = M θ̈ + C θ̇ + G + F θ̇,
τ̇ and μ = τ̈ follow from the inverse dynamics and its derivatives (no M⁻¹), and their bounds
are path rows at the nodes.  The equilibrium start and end are θ̇ = θ̈ = θ⃛ = 0.  The integrand
is integrated by 3-point Gauss-Legendre on each stage's exact polynomial.  Same graded grid as
reachlab.ocp.shooting (40 stages); smooth single-cost models; IPOPT and FATROP on one NLP
against the production collocation solve (end point, cost).  CPU time, medians over the 5
postures.  Run: ``.venv/bin/python bench/ocp_flat.py [--models a,b]``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca
import numpy as np

from reachlab import arm, costs
from reachlab.ocp import get_solver
from reachlab.ocp import problem as pb
from reachlab.ocp.collocation import mesh_fractions

N_STAGES = 40
TH_SCALE = np.array([1.0, 1.0, 5.0, 5.0, 20.0, 20.0, 300.0, 300.0])  # θ, θ̇, θ̈, θ⃛
U_SCALE = 1e4  # θ⁗, rad/s⁴
GAUSS = np.polynomial.legendre.leggauss(3)


def _taylor(x: ca.SX, u: ca.SX, t: ca.SX) -> ca.SX:
    """x(t) of the chain of integrators from x (θ, θ̇, θ̈, θ⃛) with θ⁗ = u."""
    th, d1, d2, d3 = x[0:2], x[2:4], x[4:6], x[6:8]
    return ca.vertcat(
        th + d1 * t + d2 * t**2 / 2 + d3 * t**3 / 6 + u * t**4 / 24,
        d1 + d2 * t + d3 * t**2 / 2 + u * t**3 / 6,
        d2 + d3 * t + u * t**2 / 2,
        d3 + u * t,
    )


def _torques(prm: arm.ArmParams, x: ca.SX, u: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """τ, τ̇, μ = τ̈ of the inverse dynamics along the flat state x with θ⁗ = u."""
    z, v = ca.SX.sym("z", 8), ca.SX.sym("v", 2)
    tau = ca.vertcat(*arm.inverse_dynamics(prm, z[0], z[1], z[2], z[3], z[4], z[5]))
    zd = ca.vertcat(z[2:8], v)  # d/dt of the flat state
    dtau = ca.jtimes(tau, z, zd)
    mu = ca.jtimes(dtau, z, zd)
    out = ca.substitute(ca.vertcat(tau, dtau, mu), ca.vertcat(z, v), ca.vertcat(x, u))
    return out[0:2], out[2:4], out[4:6]


def build(weights: np.ndarray):
    lay = pb.LAYOUT
    n = N_STAGES
    p = ca.SX.sym("p", lay.size + 2)  # LAYOUT, then θ0
    prm = arm.ArmParams(*ca.vertsplit(p[lay.arm]))
    T = p[lay.duration]
    mesh = np.repeat(mesh_fractions(n // 2) / 2, 2)
    xs = [ca.SX.sym(f"X{k}", 8) for k in range(n + 1)]
    us = [ca.SX.sym(f"U{k}", 2) for k in range(n)]
    active = np.flatnonzero(weights > 0)
    obj, g, lbg, ubg, ng = 0, [], [], [], []
    lim = np.array([100.0, 100.0, 500.0, 500.0, 5000.0, 5000.0])
    for k in range(n + 1):
        x = xs[k] * TH_SCALE
        path, lo, hi = [], [], []
        if k < n:
            h = T * mesh[k]
            u = us[k] * U_SCALE
            xn = _taylor(x, u, h) / TH_SCALE
            g.append(xs[k + 1] - xn)
            lbg.append(np.zeros(8))
            ubg.append(np.zeros(8))
            for node, w in zip((GAUSS[0] + 1) / 2, GAUSS[1] / 2, strict=True):
                xt = _taylor(x, u, node * h)
                tau, dtau, mu = _torques(prm, xt, u)
                q = ca.vertcat(xt[0:4], tau, dtau)
                pt = costs.Point(q=q, prm=prm, u=mu, accel=xt[4:6], jerk=xt[6:8])
                terms = [costs.COSTS[i].value(pt, "smooth", p[lay.gain]) for i in active]
                obj += (
                    w * h * sum(p[lay.weights][i] * t for i, t in zip(active, terms, strict=True))
                )
                obj += (
                    w * h * pb.CONTROL_REGULARISER * ca.sumsqr(mu / 1000) / (T * p[lay.inv_scale])
                )
            tau, dtau, mu = _torques(prm, x, u)
            path.append(ca.vertcat(tau, dtau, mu) / np.repeat([10.0, 100.0, 1000.0], 2))
            lo.append(-lim / np.repeat([10.0, 100.0, 1000.0], 2))
            hi.append(lim / np.repeat([10.0, 100.0, 1000.0], 2))
        if k == 0:
            path.append(xs[0] - ca.vertcat(p[lay.size :], ca.SX.zeros(6)))
            lo.append(np.zeros(8))
            hi.append(np.zeros(8))
        if k == n:
            hand = arm.fingertip(prm, x[0], x[1])
            path.append(ca.vertcat((hand[0] - arm.BAR_FRACTION * (prm.l1 + prm.l2)) / 0.1,
                                   xs[n][2:8]))  # fmt: skip
            lo.append(np.zeros(7))
            hi.append(np.zeros(7))
        g.append(ca.vertcat(*path))
        lbg.append(np.concatenate(lo))
        ubg.append(np.concatenate(hi))
        ng.append(int(sum(r.numel() for r in path)))
    w = ca.vertcat(*[v for k in range(n) for v in (xs[k], us[k])], xs[n])
    nlp = {"x": w, "p": p, "f": obj * p[lay.inv_scale], "g": ca.vertcat(*g)}
    struct = {"structure_detection": "manual", "N": n, "nx": [8] * (n + 1), "nu": [2] * n + [0],
              "ng": ng}  # fmt: skip
    lbg, ubg = np.concatenate(lbg), np.concatenate(ubg)
    struct["equality"] = (lbg == ubg).tolist()
    node_lo = np.r_[-math.pi, 0.0, -10.0, -10.0, [-np.inf] * 4] / TH_SCALE
    node_hi = np.r_[math.pi, math.pi, 10.0, 10.0, [np.inf] * 4] / TH_SCALE
    lbx = np.r_[np.tile(np.r_[node_lo, -np.inf, -np.inf], n), node_lo]
    ubx = np.r_[np.tile(np.r_[node_hi, np.inf, np.inf], n), node_hi]
    edges = np.concatenate([[0.0], np.cumsum(mesh)])
    return nlp, struct, lbg, ubg, lbx, ubx, edges


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--models", default="angle_jerk,hand_jerk,torque_change,effort")
    args = ap.parse_args()
    subject = arm.Subject.from_anthropometry(70.0, 1.76)
    ref = get_solver("bar")
    out: dict = {"load_average_1min": os.getloadavg()[0], "models": {}}
    for model in args.models.split(","):
        wts = costs.MODELS[model]
        nlp, struct, lbg, ubg, lbx, ubx, edges = build(wts)
        solvers = {
            "ipopt": ca.nlpsol("ip", "ipopt", nlp, {"print_time": False, "ipopt": {
                "print_level": 0, "sb": "yes", "tol": 1e-8, "fast_step_computation": "yes",
                "mumps_scaling": 0, "mumps_permuting_scaling": 0}}),
            "fatrop": ca.nlpsol("fa", "fatrop", nlp, {**struct, "print_time": False,
                                                       "fatrop": {"print_level": 0, "tol": 1e-8}}),
        }  # fmt: skip
        rec: dict = {k: {"cpu": [], "it": [], "ok": 0, "end_mm": [], "cost_pct": [], "evals": []}
                     for k in solvers}  # fmt: skip
        rec["collocation"] = {"cpu": [], "it": []}
        for post in arm.POSTURES.values():
            c0 = time.process_time()
            sol = ref.solve(wts, subject, post.theta, post.duration)
            rec["collocation"]["cpu"].append(time.process_time() - c0)
            rec["collocation"]["it"].append(sol.iterations)
            th_end = pb.default_end_angles(subject, post.theta, "bar", None)
            t = edges * post.duration
            # the default guess's angles and their derivatives by differences of the profile
            s = t / post.duration
            prof = [35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7,
                    (140 * s**3 - 420 * s**4 + 420 * s**5 - 140 * s**6) / post.duration,
                    (420 * s**2 - 1680 * s**3 + 2100 * s**4 - 840 * s**5) / post.duration**2,
                    (840 * s - 5040 * s**2 + 8400 * s**3 - 4200 * s**4) / post.duration**3]  # fmt: skip
            d = th_end - post.theta
            xg = np.column_stack(
                [post.theta + np.outer(prof[0], d)] + [np.outer(q, d) for q in prof[1:]]
            )
            w0 = np.concatenate(
                [np.r_[xg[k] / TH_SCALE, 0, 0] for k in range(N_STAGES)] + [xg[-1] / TH_SCALE]
            )
            pv = np.r_[pb.parameter_vector(wts, subject, post.duration, None), post.theta]
            for name, f in solvers.items():
                kw = dict(x0=w0, p=pv, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
                f(**kw)
                c0 = time.process_time()
                res = f(**kw)
                rec[name]["cpu"].append(time.process_time() - c0)
                st = f.stats()
                rec[name]["evals"].append(
                    sum(v for k, v in st.items() if k.startswith("t_proc_nlp"))
                )
                rec[name]["it"].append(int(st["iter_count"]))
                rec[name]["ok"] += bool(st["success"])
                x_end = np.asarray(res["x"]).ravel()[-8:] * TH_SCALE
                hand = arm.fingertip(subject, x_end[0], x_end[1])
                rec[name]["end_mm"].append(1000 * float(np.hypot(*np.subtract(hand, sol.endpoint))))
                cost = float(res["f"]) / pv[pb.LAYOUT.inv_scale]
                rec[name]["cost_pct"].append(100 * (cost / sol.cost - 1))
        out["models"][model] = {
            k: {"cpu_ms_median": 1000 * statistics.median(r["cpu"]),
                "iterations_median": statistics.median(r["it"]),
                **({"evals_ms_median": 1000 * statistics.median(r["evals"]),
                    "converged": f"{r['ok']}/5", "max_end_point_difference_mm": max(r["end_mm"]),
                    "cost_difference_pct": [round(c, 3) for c in r["cost_pct"]]}
                   if "ok" in r else {})}
            for k, r in rec.items()
        }  # fmt: skip
    out["load_average_1min_end"] = os.getloadavg()[0]
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()

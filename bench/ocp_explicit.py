"""The Radau NLP with θ̈, θ⃛ eliminated (explicit dynamics) vs the engine's implicit one; JSON.

An experiment behind a claim of reachlab/ocp/solver.py: is IPOPT's per-iteration cost the size
of the KKT system?  The explicit form drops the θ̈/θ⃛ variables and their implicit-dynamics rows
(1091 instead of 1571 KKT rows at 20 intervals) at the price of a costlier Hessian.  Both NLPs
get the same start (the default guess), options and tolerance; the optima agree.  CPU time
summed over the 5 postures, split into function evaluations and the rest (IPOPT + MUMPS).
Run: ``.venv/bin/python bench/ocp_explicit.py [--model hand_jerk]``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("REACHLAB_OCP_COMPILE", "0")  # both in CasADi's virtual machine

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca
import numpy as np

from reachlab import arm, costs
from reachlab.ocp import get_solver
from reachlab.ocp import problem as pb
from reachlab.ocp.collocation import DEGREE


def explicit_nlp(tr, weights: np.ndarray):
    """(nlp, rows): the explicit NLP and the indices of its variables in ``tr``'s layout."""
    n, d, lay, p = tr.nodes, DEGREE, pb.LAYOUT, tr.p
    prm = arm.ArmParams(*ca.vertsplit(p[lay.arm]))
    qs = ca.SX.sym("q", pb.N_STATES)
    f = costs.dynamics(prm, qs * pb.Q_SCALE, ca.SX.zeros(2))
    acc = f[2:4]
    aj = ca.Function("aj", [qs, p], [acc / pb.A_SCALE,
                                     ca.jtimes(acc, qs, f / pb.Q_SCALE) / pb.J_SCALE])  # fmt: skip
    active = np.flatnonzero(weights > 0)
    xs = [ca.SX.sym(f"X{k}", pb.N_STATES) for k in range(n + 1)]
    zs = [[ca.SX.sym(f"Z{k}_{j}", pb.N_STATES) for j in range(d - 1)] for k in range(n)]
    us = [[ca.SX.sym(f"U{k}_{j}", pb.N_CONTROLS) for j in range(d)] for k in range(n)]
    obj, g, w, rows = 0, [], [], []
    for k in range(n):
        w += [xs[k], *zs[k], *us[k]]
        rows += [tr.index("X", k), *(tr.index("Z", k, j) for j in range(1, d)),
                 *(tr.index("U", k, j) for j in range(1, d + 1))]  # fmt: skip
        h = p[lay.duration] * tr.mesh[k]
        pts = [xs[k], *zs[k], xs[k + 1]]
        for j in range(1, d + 1):
            a_, j_ = aj(pts[j], p)
            fj, tj, rj, *_ = tr.point_fn(pts[j], us[k][j - 1], a_, j_, ca.SX.zeros(2), p)
            g.append(sum(tr.C[r, j] * pts[r] for r in range(d + 1)) / h - fj)
            obj += tr.B[j] * h * (ca.dot(p[lay.weights][active], tj[active]) + rj)
    w.append(xs[n])
    rows.append(tr.index("X", n))
    term = tr.manifold.rows(prm, xs[n] * pb.Q_SCALE, p[lay.target])
    g.append(term / tr.manifold.row_scale)
    gg = ca.vertcat(*g)
    fo, go = ca.vertsplit(ca.cse(ca.vertcat(obj * p[lay.inv_scale], gg)), [0, 1, 1 + gg.numel()])
    return {"x": ca.vertcat(*w), "p": p, "f": fo, "g": go}, np.concatenate(rows)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="hand_jerk")
    args = ap.parse_args()
    subject = arm.Subject.from_anthropometry(70.0, 1.76)
    ref = get_solver("bar")
    tr, weights = ref.tr, costs.MODELS[args.model]
    nlp, rows = explicit_nlp(tr, weights)
    explicit = ca.nlpsol("explicit", "ipopt", nlp, {"print_time": False, "ipopt": ref._ipopt})
    solvers = {
        "implicit": (ref._instance("cold", weights), slice(None), tr.n_w + tr.n_g),
        "explicit": (explicit, rows, nlp["x"].numel() + nlp["g"].numel()),
    }
    rec = {k: {"cpu_s": 0.0, "evals_s": 0.0, "iterations": 0, "converged": 0, "objective": []}
           for k in solvers}  # fmt: skip
    for post in arm.POSTURES.values():
        pv = pb.parameter_vector(weights, subject, post.duration, None)
        lbx, ubx = tr.bounds(pb.equilibrium_state(subject, post.theta))
        end = pb.default_end_angles(subject, post.theta, "bar", None)
        x0 = np.clip(ref._guess(subject, post.theta, post.duration, end), lbx, ubx)
        for name, (solver, idx, _) in solvers.items():
            bounds = {"lbg": tr.lbg, "ubg": tr.ubg} if name == "implicit" else {"lbg": 0, "ubg": 0}
            solver(x0=x0[idx], p=pv, lbx=lbx[idx], ubx=ubx[idx], **bounds)  # warm caches
            c0 = time.process_time()
            res = solver(x0=x0[idx], p=pv, lbx=lbx[idx], ubx=ubx[idx], **bounds)
            r = rec[name]
            r["cpu_s"] += time.process_time() - c0
            st = solver.stats()
            r["evals_s"] += sum(v for k, v in st.items() if k.startswith("t_proc_nlp"))
            r["iterations"] += int(st["iter_count"])
            r["converged"] += bool(st["success"])
            r["objective"].append(float(res["f"]))
    out: dict = {"model": args.model, "load_average_1min": os.getloadavg()[0], "nlps": {}}
    for name, r in rec.items():
        it = max(r["iterations"], 1)
        out["nlps"][name] = {
            "kkt_rows": solvers[name][2],
            "iterations": r["iterations"],
            "converged": f"{r['converged']}/5",
            "ms_per_iteration": 1000 * r["cpu_s"] / it,
            "evals_ms_per_iteration": 1000 * r["evals_s"] / it,
            "rest_ms_per_iteration": 1000 * (r["cpu_s"] - r["evals_s"]) / it,
        }
    obj = {k: np.array(r["objective"]) for k, r in rec.items()}
    out["max_objective_relative_difference"] = float(
        np.max(np.abs(obj["explicit"] / obj["implicit"] - 1))
    )
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()

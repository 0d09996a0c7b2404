"""Old vs new OCP engine, side by side in one process; prints one JSON object.

Variants: ``baseline`` (the engine of ``--baseline``, collocation + IPOPT), and of this tree
``collocation``, ``shooting_ipopt``, ``shooting_fatrop`` and ``shooting`` (the shooting default:
FATROP; in ocp_compare_shooting_vm.json still FATROP cold and IPOPT warm), all on the 45 model x
posture pairs, interleaved solve by solve.

The machine this runs on is usually loaded, so absolute times drift between runs: the figure to
read is the *ratio* baseline/new, measured here with the two implementations interleaved solve by
solve (same process, same moment).  The baseline is the ``reachlab`` package of a git revision
(``--baseline``, default ``main``), extracted to a temporary directory and imported under its own
module objects.  CPU time (``time.process_time``), medians over the 5 postures (mean
participant, bar target): cold solve from the default guess and warm re-solve after a 10 %
change of the objective (as in bench/ocp.py).  Where the time goes, per solve, summed over all
IPOPT runs of the solve strategy: ``evals`` (CasADi function evaluations, IPOPT's ``t_proc_nlp_*``
statistics), ``ipopt`` (the rest of the IPOPT calls: linear algebra and the algorithm) and
``python`` (everything else: guesses, packing, solution object, certificate).  Also the largest
end-point and cost differences between the two (equal optima), the summed iterations, CPU time
per iteration and split, the largest interior Hamiltonian variation of the certificate, and how
many of the new engine's IPOPT instances call compiled C (reachlab.ocp.compiled: libraries
already in the cache are used; ``REACHLAB_OCP_COMPILE=1`` compiles the missing ones during the
warm-up, ``=0`` runs the virtual machine only).  Run:
``.venv/bin/python bench/ocp_compare.py [--baseline REV] [--models a,b]``.
"""

from __future__ import annotations

import argparse
import json
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import importlib
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# variant -> (engine, get_solver keywords); the baseline engine takes none
VARIANTS = {
    "baseline": ("baseline", {}),
    "collocation": ("new", {"transcription": "collocation"}),
    "shooting_ipopt": ("new", {"transcription": "shooting", "backend": "ipopt"}),
    "shooting_fatrop": ("new", {"transcription": "shooting", "backend": "fatrop"}),
    "shooting": ("new", {"transcription": "shooting"}),
}


def _import_engine(path: Path | None):
    """(arm, costs, ocp) of the reachlab package under ``path`` (None: this tree)."""
    saved = {k: sys.modules.pop(k) for k in list(sys.modules) if k.split(".")[0] == "reachlab"}
    if path is not None:
        sys.path.insert(0, str(path))
    try:
        mods = tuple(importlib.import_module(f"reachlab.{m}") for m in ("arm", "costs", "ocp"))
    finally:
        if path is not None:
            sys.path.remove(str(path))
            for k in [k for k in sys.modules if k.split(".")[0] == "reachlab"]:
                del sys.modules[k]
            sys.modules.update(saved)
    return mods


class _Probe:
    """Wraps OcpSolver._run/_solution of one implementation to split a solve's CPU time."""

    def __init__(self, solver_mod) -> None:
        self.evals = self.run = self.post = 0.0
        cls = solver_mod.OcpSolver
        run, solution = cls._run, cls._solution
        probe = self

        def _run(self, weights, *args, warm=None, **kw):
            c0 = time.process_time()
            out = run(self, weights, *args, warm=warm, **kw)
            probe.run += time.process_time() - c0
            used = getattr(self, "last_instances", None) or [
                self._instance("warm" if warm is not None else "cold", weights)
            ]
            for inst in used:
                st = inst.stats()
                probe.evals += sum(v for k, v in st.items() if k.startswith("t_proc_nlp_"))
            return out

        def _solution(self, *args, **kw):
            c0 = time.process_time()
            out = solution(self, *args, **kw)
            probe.post += time.process_time() - c0
            return out

        cls._run, cls._solution = _run, _solution

    def take(self) -> tuple[float, float]:
        """(evals, ipopt rest) since the last call."""
        out = (self.evals, self.run - self.post - self.evals)
        self.evals = self.run = self.post = 0.0
        return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--baseline", default="main", help="git revision of the old implementation")
    ap.add_argument("--models", default=None, help="comma-separated model names (default all)")
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated variants")
    ap.add_argument("--out", default=None, help="also write the JSON to this file")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="reachlab-baseline-"))
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.baseline],
                         check=True, capture_output=True, text=True).stdout.strip()  # fmt: skip
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "reachlab"],
                             check=True, capture_output=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
    mods = {"baseline": _import_engine(tmp), "new": _import_engine(None)}
    from bench.ocp import perturbed

    variants = args.variants.split(",")
    eng_of = {v: VARIANTS[v][0] for v in variants}
    mod_probes = {k: _Probe(e[2]) for k, e in mods.items()}
    probes = {v: mod_probes[eng_of[v]] for v in variants}
    solvers = {v: mods[eng_of[v]][2].get_solver("bar", **VARIANTS[v][1]) for v in variants}
    subjects = {v: mods[eng_of[v]][0].Subject.from_anthropometry(70.0, 1.76) for v in variants}
    engines = {v: mods[eng_of[v]] for v in variants}
    model_names = mods["new"][1].MODELS
    models = args.models.split(",") if args.models else list(model_names)
    postures = list(mods["new"][0].POSTURES.values())
    for k, sv in solvers.items():  # build every IPOPT instance first: timings are solves only
        for m in models:
            w = engines[k][1].MODELS[m]
            p = postures[0]
            sol = sv.solve(w, subjects[k], p.theta, p.duration)
            sv.solve(perturbed(w, m), subjects[k], p.theta, p.duration, warm_start=sol)
        probes[k].take()
    out: dict = {"baseline": rev, "load_average_1min": os.getloadavg()[0], "models": {}}
    total = {k: 0.0 for k in engines}
    iters = {k: 0 for k in engines}
    parts = {k: {"evals": 0.0, "ipopt": 0.0, "python": 0.0} for k in engines}
    cert = {k: 0.0 for k in engines}
    d_end = {k: 0.0 for k in engines}
    d_cost = {k: 0.0 for k in engines}
    d_path = {k: 0.0 for k in engines}
    for m in models:
        rec: dict = {k: {"cold": [], "warm": [], "it_cold": [], "it_warm": [], "ok": 0,
                         "split": [], "split_warm": [], "diff": []} for k in engines}  # fmt: skip
        for p in postures:
            ends = {}
            for k, sv in solvers.items():
                w = engines[k][1].MODELS[m]
                c0 = time.process_time()
                sol = sv.solve(w, subjects[k], p.theta, p.duration)
                c1 = time.process_time()
                ev, ip = probes[k].take()
                sol2 = sv.solve(perturbed(w, m), subjects[k], p.theta, p.duration, warm_start=sol)
                c2 = time.process_time()
                ev2, ip2 = probes[k].take()
                r = rec[k]
                r["cold"].append(c1 - c0)
                r["warm"].append(c2 - c1)
                r["it_cold"].append(sol.iterations)
                r["it_warm"].append(sol2.iterations)
                r["ok"] += sol.converged and sol2.converged
                r["split"].append((ev, ip, (c1 - c0) - ev - ip))
                r["split_warm"].append((ev2, ip2, (c2 - c1) - ev2 - ip2))
                for part, v in zip(
                    ("evals", "ipopt", "python"),
                    np.add(r["split"][-1], r["split_warm"][-1]),
                    strict=True,
                ):
                    parts[k][part] += v
                total[k] += c2 - c0
                iters[k] += sol.iterations + sol2.iterations
                cert[k] = max(cert[k], *(abs(s.certificate.get("hamiltonian_interior_relative_"
                                                                "variation", 0.0))
                                         for s in (sol, sol2)))  # fmt: skip
                ends[k] = (sol, sol2)
            ref = ends[variants[0]]
            for k, pair in ends.items():
                for kind, a, b in zip(("cold", "warm"), ref, pair, strict=True):
                    diff = (1000 * np.hypot(*np.subtract(a.endpoint, b.endpoint)),
                            1000 * np.linalg.norm(a.hand - b.hand, axis=1).max(),
                            100 * abs(b.cost / a.cost - 1))  # fmt: skip
                    rec[k]["diff"].append((m, p.name, kind, *diff))
                    d_end[k], d_path[k] = max(d_end[k], diff[0]), max(d_path[k], diff[1])
                    d_cost[k] = max(d_cost[k], diff[2])
        row = {}
        for k, r in rec.items():
            split = np.median(np.array(r["split"]), axis=0)
            split_w = np.median(np.array(r["split_warm"]), axis=0)
            row[k] = {
                "cold_cpu_ms": 1000 * statistics.median(r["cold"]),
                "warm_cpu_ms": 1000 * statistics.median(r["warm"]),
                "cold_iterations": statistics.median(r["it_cold"]),
                "warm_iterations": statistics.median(r["it_warm"]),
                "cold_ms_per_iteration": 1000
                * statistics.median(
                    [t / max(i, 1) for t, i in zip(r["cold"], r["it_cold"], strict=True)]
                ),
                "warm_ms_per_iteration": 1000
                * statistics.median(
                    [t / max(i, 1) for t, i in zip(r["warm"], r["it_warm"], strict=True)]
                ),
                "cold_split_ms": dict(
                    zip(("evals", "ipopt", "python"), (1000 * split).round(2).tolist(), strict=True)
                ),
                "warm_split_ms": dict(
                    zip(
                        ("evals", "ipopt", "python"),
                        (1000 * split_w).round(2).tolist(),
                        strict=True,
                    )
                ),
                "converged": f"{r['ok']}/{len(postures)}",
                # to the reference variant: end point mm, path mm, cost %, the largest pair
                "max_difference": {
                    q: max(r["diff"], key=lambda d, i=i: d[i])[1:]
                    for i, q in ((3, "end_point_mm"), (4, "path_mm"), (5, "cost_pct"))
                }
                if r["diff"]
                else {},
            }
        base = variants[0]
        for k in variants[1:]:
            row[f"ratio_cold_{k}"] = row[base]["cold_cpu_ms"] / row[k]["cold_cpu_ms"]
            row[f"ratio_warm_{k}"] = row[base]["warm_cpu_ms"] / row[k]["warm_cpu_ms"]
        out["models"][m] = row
    out["summed_cpu_s"] = total
    out["ratio_summed"] = {k: total[variants[0]] / total[k] for k in variants[1:]}
    out["summed_iterations"] = iters
    out["summed_ms_per_iteration"] = {k: 1000 * total[k] / max(iters[k], 1) for k in engines}
    out["summed_split_s"] = parts  # evals / rest of IPOPT (linear algebra, algorithm) / Python
    out["max_hamiltonian_interior_relative_variation"] = cert
    out["compiled_instances"] = {
        k: {e: f"{sum(sib.compiled.values())}/{len(sib.compiled)}"
            for e, sib in sv._siblings.items()}
        for k, sv in solvers.items()
    }  # fmt: skip
    out["REACHLAB_OCP_COMPILE"] = os.environ.get("REACHLAB_OCP_COMPILE", "cached")
    out["reference"] = variants[0]  # the differences below are to this variant
    out["max_end_point_difference_mm"] = d_end
    out["max_path_difference_mm"] = d_path
    out["max_cost_difference_pct"] = d_cost
    out["load_average_1min_end"] = os.getloadavg()[0]
    text = json.dumps(out, indent=1) + "\n"
    sys.stdout.write(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()

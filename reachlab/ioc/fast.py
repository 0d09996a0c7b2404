"""A fast inverse optimal control beyond the paper: a trust-region method on the exact
first-order model of the inner solution.

The bi-level search treats α ↦ Φ as a black box and needs ~2n+1 OCP rounds just to build its
first quadratic model.  Here every OCP round also returns d(fingertip path)/dα from the inner
problem's KKT system (``reachlab.ocp.sensitivity``, one sparse factorisation per condition), so
the simulated paths are modelled as ``h(α) ≈ h(αk) + J (α − αk)`` and the *exact* metric is
minimised over that model within a trust region:

- Φ1 (a sum of two maxima of absolute values) linearised per path sample is an LP, solved by
  HiGHS (scipy.optimize.linprog): the minimax structure is kept, not smoothed away;
- Φ2 is evaluated on the modelled paths and minimised by Py-BOBYQA (cheap: no OCP solve).

Each iteration costs one OCP round; steps are accepted on the real Φ (ratio test), as in any
composite trust-region method.  The same α = r ⊙ x parametrisation and fixed-weight handling as
the bi-level method keep the two comparable.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import linprog

from reachlab.costs import COST_NAMES
from reachlab.features import signed_chord_distance
from reachlab.ioc.bilevel import RELEASE_SHARE, X_MAX, Evaluation, Search, Tracker, _mean_shares
from reachlab.ioc.metrics import Phi1


def _nearest_direction(points: np.ndarray, polyline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors from each point's nearest polyline point to the point (the segment's
    normal if it is on the polyline), and the distances."""
    import shapely  # GEOS finds the nearest points ~5x faster than a dense numpy search

    lines = shapely.shortest_line(shapely.points(points), shapely.LineString(polyline))
    ends = shapely.get_coordinates(lines).reshape(-1, 2, 2)  # (point, nearest) per line
    vec = points - ends[:, 1]
    norm = np.linalg.norm(vec, axis=1)
    out = vec / np.maximum(norm, 1e-300)[:, None]
    on = np.flatnonzero(norm <= 1e-12)
    if len(on):  # on the polyline: the direction is the normal of the nearest segment
        a, b = polyline[:-1], polyline[1:]
        ab = b - a
        ab2 = np.maximum((ab**2).sum(axis=1), 1e-300)
        ap = points[on, None, :] - a[None]
        s = np.clip((ap * ab[None]).sum(axis=2) / ab2[None], 0.0, 1.0)
        nearest = a[None] + s[..., None] * ab[None]
        j = np.linalg.norm(points[on, None, :] - nearest, axis=2).argmin(axis=1)
        seg = ab[j] / np.sqrt(ab2[j])[:, None]
        out[on] = np.column_stack([-seg[:, 1], seg[:, 0]])
    return out, norm


def _chord_distance_jacobian(path: np.ndarray) -> np.ndarray:
    """∂ d_s(k) / ∂ path, as (K, K, 2) with only the k-th, first and last points non-zero."""
    p0, pn = path[0], path[-1]
    c = pn - p0
    length = float(np.hypot(*c))
    sign = -1.0 if (c[0] < 0 or (c[0] == 0 and c[1] < 0)) else 1.0
    k = len(path)
    jac = np.zeros((k, k, 2))
    if length == 0.0:
        return jac
    r = path - p0
    cross = c[0] * r[:, 1] - c[1] * r[:, 0]
    d_pk = sign * np.array([-c[1], c[0]]) / length
    d_c = sign * (np.column_stack([r[:, 1], -r[:, 0]]) / length - np.outer(cross, c) / length**3)
    idx = np.arange(k)
    jac[idx, idx] += d_pk
    jac[:, -1] += d_c
    jac[:, 0] -= d_c + d_pk  # r and c both start at p0
    return jac


def _linear_terms(
    ev: Evaluation, search: Search, metrics: list[Phi1]
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Per condition: (d, A, v, B) with E_Cart ≈ max|d + A dx|, E_Curv ≈ max|v + B dx|."""
    free = search.free
    scale = search.r[free]
    out = []
    for rec, metric in zip(ev.records, metrics, strict=True):
        jac = rec.jacobian[:, :, free] * scale  # (K, 2, n): d path / d x
        sim, ref = rec.hand, metric.reference
        u, d = _nearest_direction(sim, ref)
        a = np.einsum("ka,kan->kn", u, jac)
        v = signed_chord_distance(sim) - signed_chord_distance(ref)
        cj = _chord_distance_jacobian(sim)  # (K, K, 2)
        b = np.einsum("kja,jan->kn", cj, jac)
        out.append((d, a, v, b))
    return out


def lp_rows(
    terms: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    n: int,
    reach: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The linearised Φ1 as LP rows in (dx, T_c, Z_c): ±(d + A dx) ≤ T_c, ±(v + B dx) ≤ Z_c,
    so that mean_c (T_c + Z_c) ≥ Φ1 of the modelled paths.

    ``reach``: the largest |dx_i| of the LP's box.  Then a sample whose |d + A dx| stays below
    another sample's for every dx in the box (|d_k| + |A_k| reach < |d_j| − |A_j| reach) can
    never be the maximum and its rows are left out: the same LP optimum, with ~10-30x fewer
    rows once the trust region is small."""
    nc = len(terms)
    rows, rhs = [], []
    for c, (d, a, v, b) in enumerate(terms):
        for vals, grad, slot in ((d, a, n + c), (v, b, n + nc + c)):
            if reach is not None and np.isfinite(grad).all() and np.isfinite(vals).all():
                spread = np.abs(grad) @ np.asarray(reach, dtype=float)
                keep = np.abs(vals) + spread >= np.max(np.abs(vals) - spread)
                vals, grad = vals[keep], grad[keep]
            e = np.zeros((len(vals), n + 2 * nc))
            e[:, slot] = -1.0
            for sgn in (1.0, -1.0):  # ±(vals + grad dx) ≤ slack
                m = e.copy()
                m[:, :n] = sgn * grad
                rows.append(m)
                rhs.append(-sgn * vals)
    return np.vstack(rows), np.concatenate(rhs)


def _lp_step(
    ev: Evaluation,
    search: Search,
    metrics: list[Phi1],
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, float, str | None]:
    """Minimise the linearised Φ1 over the box [lo, hi] (an LP in dx, T_c, Z_c); the third
    value is why the LP failed (None when it was solved)."""
    terms = _linear_terms(ev, search, metrics)
    n, nc = len(x), len(terms)
    a_ub, b_ub = lp_rows(terms, n, np.maximum(np.abs(lo - x), np.abs(hi - x)))
    cost = np.concatenate([np.zeros(n), np.full(2 * nc, 1.0 / nc)])
    bounds = [(lo[i] - x[i], hi[i] - x[i]) for i in range(n)] + [(0, None)] * (2 * nc)
    try:
        res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    except ValueError as exc:  # scipy refuses a model with NaN/inf (a degenerate Jacobian)
        return x.copy(), ev.phi, f"the LP step failed ({exc})"
    if res.status != 0:
        return x.copy(), ev.phi, f"the LP step failed (HiGHS status {res.status}: {res.message})"
    return x + res.x[:n], float(res.fun), None


def _dfo_step(
    ev: Evaluation,
    search: Search,
    metrics: list[Phi1],
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, float, str | None]:
    """Minimise the metric on the linearised paths over the box (Py-BOBYQA, no OCP solve);
    the third value is why the model step failed (None when it did not)."""
    import pybobyqa

    alpha0 = search.alpha(x)

    def model(z: np.ndarray) -> float:
        dalpha = search.alpha(z) - alpha0
        return float(
            np.mean(
                [
                    m.errors(rec.hand + rec.jacobian @ dalpha).phi
                    for rec, m in zip(ev.records, metrics, strict=True)
                ]
            )
        )

    width = float(np.min(hi - lo))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        soln = pybobyqa.solve(
            model, x, bounds=(lo, hi), rhobeg=0.45 * width, rhoend=1e-3 * width,
            maxfun=40 * (len(x) + 1), do_logging=False,
        )  # fmt: skip
    # an error exit that still found a better model point is a step like any other (the ratio
    # test on the real Φ decides); one without is a failure, not a stationary point
    if soln.x is None or (soln.flag < 0 and not float(soln.f) < ev.phi):
        return x.copy(), ev.phi, f"the BOBYQA model step failed ({soln.msg})"
    return np.asarray(soln.x, dtype=float), float(soln.f), None


def trust_region(
    tracker: Tracker,
    search: Search,
    metrics: list[Phi1],
    x0: np.ndarray,
    *,
    max_iterations: int = 25,
    radius: float = 0.5,
    min_radius: float = 1e-3,
    ftol: float = 1e-4,
) -> tuple[np.ndarray, str]:
    """Composite trust-region search from x0; returns (best x, status).

    Status: "converged", "max_evaluations", "failed" (an inner solve failed at x0: no model to
    step on) or "step_failed: <why>" (the LP / BOBYQA sub-problem failed: never "converged").
    """
    n = len(search.free)
    x = np.clip(np.asarray(x0, dtype=float), 0.0, X_MAX)
    ev = tracker(search.alpha(x), sensitivity=n > 0)
    if n == 0:
        return x, "converged"
    if ev.failed:
        return x, "failed"
    step_fn = _lp_step if tracker.metric == "phi1" else _dfo_step
    accepted = [ev.phi]
    for _ in range(max_iterations):
        # five accepted steps that together gained under 0.5 %: the search is creeping along a
        # kink of Φ and further solves buy nothing measurable
        if len(accepted) > 5 and accepted[-6] - accepted[-1] < 5e-3 * abs(accepted[-1]):
            return x, "converged"
        lo = np.maximum(0.0, x - radius)
        hi = np.minimum(X_MAX, x + radius)
        x_new, predicted, error = step_fn(ev, search, metrics, x, lo, hi)
        if error is not None:
            return x, f"step_failed: {error}"
        pred = ev.phi - predicted
        if pred <= ftol * max(abs(ev.phi), 1e-12):
            return x, "converged"
        new = tracker(search.alpha(x_new), sensitivity=True)
        rho = (ev.phi - new.phi) / pred if not new.failed else -np.inf
        step = float(np.max(np.abs(x_new - x)))
        if rho >= 0.1:
            x, ev = x_new, new
            accepted.append(ev.phi)
        if rho < 0.25:
            radius = 0.4 * max(step, 1e-12) if step < radius else 0.4 * radius
        elif rho > 0.75 and step >= 0.8 * radius:
            radius = min(2.0 * radius, X_MAX)
        if radius < min_radius:
            return x, "converged"
    return x, "max_evaluations"


def fast_search_from(
    tracker: Tracker,
    search: Search,
    metrics: list[Phi1],
    x0: np.ndarray,
    *,
    max_iterations: int,
    radius: float,
    min_radius: float,
    auto_fixed: bool,
) -> tuple[Search, np.ndarray, str, list[str]]:
    """The trust-region search, with the same release of a share-less fixed cost as bi-level."""
    notes: list[str] = []
    released: set[int] = set()
    while True:
        x, status = trust_region(
            tracker, search, metrics, x0, max_iterations=max_iterations, radius=radius,
            min_radius=min_radius,
        )  # fmt: skip
        ev = tracker.start_best
        if not auto_fixed or ev is None or status == "failed" or status.startswith("step_failed"):
            return search, x, status, notes
        shares = _mean_shares(ev)
        at_bound = len(search.free) > 0 and np.max(search.x_of(ev.alpha)) >= 0.98 * X_MAX
        candidates = [i for i in search.free if i not in released]
        if (shares[search.fixed] >= RELEASE_SHARE and not at_bound) or not candidates:
            return search, search.x_of(ev.alpha), status, notes
        new_fixed = max(candidates, key=lambda i: shares[i])
        notes.append(
            f"fixed cost {COST_NAMES[search.fixed]} had a share of {100 * shares[search.fixed]:.2g}"
            f" %: released (started at 0), {COST_NAMES[new_fixed]} fixed instead"
        )
        released.add(search.fixed)
        alpha = ev.alpha.copy()
        alpha[search.fixed] = 0.0
        search = Search(search.searched, new_fixed, search.r)
        x0 = search.x_of(alpha)

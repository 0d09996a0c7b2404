"""Model comparison: every cost model against a subject's recorded movements (paper Figs. 7-10).

For each condition (starting posture) the measured trials are averaged; each model's optimal
movement from the same start posture and duration is predicted; then the paper's measures:
the area between predicted and mean measured paths Δpaths (Fig. 8), the task parameters RP, MV,
sIPC and joint coupling r² with the cumulative squared error d and the correlation r across
conditions (Fig. 9), the cost of reaching each point of the bar (Fig. 7), and mean ± sd joint
angles and speed profiles for Fig. 10.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from reachlab.arm import Subject
from reachlab.costs import COST_NAMES, MODELS
from reachlab.errors import ParameterError
from reachlab.features import (
    area_between_paths,
    joint_coupling_r2,
    movement_vector_deg,
    resample_uniform,
    sipc,
    tangential_speed,
)
from reachlab.ioc.conditions import Condition
from reachlab.ioc.measured import Measurement, predict
from reachlab.ioc.metrics import N_SAMPLES
from reachlab.modes import Target
from reachlab.ocp import OcpSolution, get_solver

PARAMETERS = ("rp", "mv_deg", "sipc", "joint_coupling_r2")
# A condition's recorded trials: the IOC's class (the compare module's former name kept).
MeasuredCondition = Condition


def measured_condition(name: str, trials: Sequence[Mapping[str, Any]]) -> Condition:
    """Build a condition from stored trial analyses (``TrialAnalysis.to_dict()`` objects)."""
    if not trials:
        raise ParameterError(f"condition {name!r} has no trials")
    paths, thetas, speeds, t0s, durations = [], [], [], [], []
    for trial in trials:
        traj = trial.get("trajectory", trial)
        t = np.asarray(traj["t"], dtype=float)
        hand = np.asarray(traj["hand"], dtype=float)
        theta = np.asarray(traj["theta"], dtype=float)
        speed = np.asarray(traj["speed"], dtype=float)
        if len(t) != N_SAMPLES:
            (_, hand), (_, theta), (t, speed) = (
                resample_uniform(t, hand, N_SAMPLES),
                resample_uniform(t, theta, N_SAMPLES),
                resample_uniform(t, speed, N_SAMPLES),
            )
        paths.append(hand)
        thetas.append(theta)
        speeds.append(speed)
        t0s.append(theta[0])
        durations.append(float(t[-1] - t[0]))
    paths_arr = np.array(paths)
    return Condition(
        name=name,
        theta0=np.mean(t0s, axis=0),
        duration=float(np.mean(durations)),
        paths=paths_arr,
        theta=np.array(thetas),
        speed=np.array(speeds),
        end_point=(float(paths_arr[:, -1, 0].mean()), float(paths_arr[:, -1, 1].mean())),
        measurement=_measurement(trials),
    )


def _measurement(trials: Sequence[Mapping[str, Any]]) -> Measurement | None:
    """How stored analyses were processed (their rate, filter, onset rule) and the marker noise
    they found (none in an analysis stored before it was), or None for trajectories that say
    nothing of it (compared as planned movements)."""
    keys = ("rate", "cutoff_hz", "threshold")
    if not all(all(t.get(k) is not None for k in keys) for t in trials):
        return None
    return Measurement.of_settings(
        (t["rate"], t["cutoff_hz"], t["threshold"], t.get("onset_rule", "paper"),
         t.get("marker_noise_m") or {})
        for t in trials
    )  # fmt: skip


def parameter_stats(
    condition: Condition, arm_length: float
) -> tuple[dict[str, float | None], dict[str, float | None]]:
    """Mean and standard deviation across trials (ddof 0, as the path sd) of RP, MV, sIPC and
    r², each computed per trial (Fig. 9's bars and their ±1 sd)."""
    thetas = [None] * len(condition.paths) if condition.theta is None else list(condition.theta)
    per_trial = [
        _parameters(p, arm_length, th) for p, th in zip(condition.paths, thetas, strict=True)
    ]
    mean: dict[str, float | None] = {}
    sd: dict[str, float | None] = {}
    for name in PARAMETERS:
        values = [v[name] for v in per_trial if v[name] is not None]
        mean[name] = float(np.mean(values)) if values else None
        sd[name] = float(np.std(values)) if values else None
    return mean, sd


def _parameters(path: np.ndarray, arm_length: float, theta: np.ndarray | None) -> dict:
    return {
        "rp": float(path[-1, 1] / arm_length),
        "mv_deg": movement_vector_deg(path),
        "sipc": sipc(path),
        "joint_coupling_r2": None if theta is None else joint_coupling_r2(theta),
    }


def _time_normalised(solution: OcpSolution) -> dict[str, np.ndarray]:
    t = np.asarray(solution.t, dtype=float)
    speed = tangential_speed(t, solution.hand)
    tn, hand = resample_uniform(t, solution.hand, N_SAMPLES)
    _, theta = resample_uniform(t, solution.theta, N_SAMPLES)
    _, speed_n = resample_uniform(t, speed, N_SAMPLES)
    return {"t": tn, "hand": hand, "theta": theta, "speed": speed_n}


def d_and_r(predicted: Sequence[float | None], measured: Sequence[float | None]) -> dict:
    """The paper's d = Σ (p_sim − p_meas)² over conditions and r, their correlation; ``n`` is
    the number of conditions they are over (a None on either side is left out)."""
    pairs = [
        (p, m)
        for p, m in zip(predicted, measured, strict=True)
        if p is not None and m is not None and math.isfinite(p) and math.isfinite(m)
    ]
    if not pairs:
        return {"d": None, "r": None, "n": 0}
    p, m = np.array(pairs).T
    d = float(((p - m) ** 2).sum())
    r = None
    if len(pairs) >= 3 and p.std() > 0 and m.std() > 0:
        r = float(np.corrcoef(p, m)[0, 1])
    return {"d": d, "r": r, "n": len(pairs)}


def bar_costs(
    weights: np.ndarray,
    subject: Subject,
    condition: Condition,
    *,
    step: float = 0.03,
    nodes: int | None = None,
    near_optimal: float = 0.10,
    max_wall_time: float | None = None,
) -> dict[str, Any]:
    """Fig. 7: the optimal cost of a point-to-point movement to each point of the bar.

    The reachable part of the bar is sampled every ``step`` metres; points whose cost is within
    ``near_optimal`` (10 %) of the minimum form the near-optimal region.
    """
    solver = get_solver(target="point", nodes=nodes, max_wall_time=max_wall_time)
    reach = subject.bar_reach * 0.98  # the very edge needs a straight elbow: stay inside
    ys = np.arange(-reach, reach + 1e-9, step)
    costs: list[float | None] = []
    warm: OcpSolution | None = None
    for y in ys:
        sol = solver.solve(
            weights,
            subject,
            condition.theta0,
            condition.duration,
            end_point=(subject.bar_x, float(y)),
            warm_start=warm,
        )
        if sol.converged:
            warm = sol
            costs.append(float(sol.cost))
        else:
            costs.append(None)
    finite = [c for c in costs if c is not None]
    c_min = min(finite) if finite else None
    return {
        "y": ys.tolist(),
        "cost": costs,
        "minimum_y": None if c_min is None else float(ys[costs.index(c_min)]),
        "near_optimal": [
            c is not None and c_min is not None and c <= (1 + near_optimal) * c_min for c in costs
        ],
    }


def compare_models(
    subject: Subject,
    conditions: Sequence[Condition],
    *,
    models: Sequence[str] | None = None,
    target: str = "bar",
    nodes: int | None = None,
    bar_cost_models: Sequence[str] = (),
    bar_step: float = 0.03,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    max_wall_time: float | None = None,
) -> dict[str, Any]:
    """Predict every model's movement for every condition and compare with the measured ones.

    A prediction whose solve did not converge is kept in ``predicted`` (with its status) but
    left out of Fig. 9's d and r and of Δpaths; ``not_converged`` lists those conditions per
    model and each d/r entry says over how many conditions (``n``) and which it left out.
    ``max_wall_time``: the wall-clock cap of each IPOPT run (s).

    ``target`` "bar" reaches the bar x = 0.85 L with a free height (the paper's task); "point"
    gives each model the condition's mean measured end point (Text S2 §3).
    Returns a JSON-able dict (see the module docstring for what it holds).
    """
    models = list(MODELS) if models is None else list(models)
    unknown = [m for m in models + list(bar_cost_models) if m not in MODELS]
    if unknown:
        raise ParameterError(f"unknown model(s) {unknown}; expected some of {list(MODELS)}")
    target = Target.of(target)
    if not conditions:
        raise ParameterError("no conditions to compare with")
    solver = get_solver(target=target, nodes=nodes, max_wall_time=max_wall_time)
    arm_length = subject.L
    total = len(models) * len(conditions) + len(bar_cost_models) * len(conditions)
    done = 0

    def report(message: str) -> None:
        if progress is not None:
            progress({"fraction": done / total, "message": message})

    measured: dict[str, Any] = {}
    for cond in conditions:
        meas_params, meas_sd = parameter_stats(cond, arm_length)
        entry: dict[str, Any] = {
            "n_trials": len(cond.paths),
            "theta0_deg": np.degrees(cond.theta0).tolist(),
            "duration": cond.duration,
            "mean_path": cond.mean_path.tolist(),
            "paths": np.asarray(cond.paths).tolist(),
            "parameters": meas_params,
            "parameters_sd": meas_sd,
            "t": np.linspace(0.0, 1.0, len(cond.mean_path)).tolist(),
            # how the recordings were processed: the predictions are measured the same way
            "measurement": None if cond.measurement is None else cond.measurement.to_dict(),
        }
        if cond.theta is not None:
            entry["theta_mean"] = cond.theta.mean(axis=0).tolist()
            entry["theta_sd"] = cond.theta.std(axis=0).tolist()
        if cond.speed is not None:
            entry["speed_mean"] = cond.speed.mean(axis=0).tolist()
            entry["speed_sd"] = cond.speed.std(axis=0).tolist()
        measured[cond.name] = entry

    predicted: dict[str, dict[str, Any]] = {}
    delta_paths: dict[str, dict[str, float | None]] = {}
    cancelled = False
    for model in models:
        predicted[model], delta_paths[model] = {}, {}
        for cond in conditions:
            if should_stop is not None and should_stop():
                cancelled = True
                break
            report(f"{model} from {cond.name}")
            # measured as the recordings are (reachlab.ioc.measured), when they say how
            sol, _, matched = predict(
                solver, MODELS[model], subject, cond, point_target=target is Target.POINT
            )
            done += 1
            if matched is None:
                hand, normalised = sol.hand, _time_normalised(sol)
            else:
                m = matched.measured
                hand, normalised = m.path, {"hand": m.path, "theta": m.theta, "speed": m.speed}
            params = _parameters(hand, arm_length, normalised["theta"])
            predicted[model][cond.name] = {
                "converged": bool(sol.converged),
                "status": sol.status,
                "hand": normalised["hand"].tolist(),
                "theta": normalised["theta"].tolist(),
                "speed": normalised["speed"].tolist(),
                "parameters": params,
                "cost": float(sol.cost),
                "contributions": dict(zip(COST_NAMES, sol.contributions.tolist(), strict=True)),
            }
            delta_paths[model][cond.name] = (
                area_between_paths(hand, cond.mean_path) if sol.converged else None
            )
        if cancelled:
            break

    not_converged = {
        model: [c for c, entry in by_cond.items() if not entry["converged"]]
        for model, by_cond in predicted.items()
    }
    parameters: dict[str, dict[str, Any]] = {}
    for name in PARAMETERS:
        parameters[name] = {}
        meas_values = [measured[c.name]["parameters"][name] for c in conditions]
        for model in predicted:
            pred_values = [
                predicted[model][c.name]["parameters"][name] if c.name in predicted[model] else None
                for c in conditions
            ]
            used = [  # a prediction that did not converge is no prediction of the model
                v if c.name in predicted[model] and predicted[model][c.name]["converged"] else None
                for v, c in zip(pred_values, conditions, strict=True)
            ]
            parameters[name][model] = {
                "measured": meas_values,
                "predicted": pred_values,
                "excluded": list(not_converged[model]),
                **d_and_r(used, meas_values),
            }

    bar: dict[str, dict[str, Any]] = {}
    for model in bar_cost_models if not cancelled else ():
        bar[model] = {}
        for cond in conditions:
            if should_stop is not None and should_stop():
                cancelled = True
                break
            report(f"cost along the bar: {model} from {cond.name}")
            bar[model][cond.name] = bar_costs(
                MODELS[model], subject, cond, step=bar_step, nodes=nodes,
                max_wall_time=max_wall_time,
            )  # fmt: skip
            done += 1

    mean_area = {
        model: (float(np.mean(v)) if (v := [a for a in areas.values() if a is not None]) else None)
        for model, areas in delta_paths.items()
    }
    if progress is not None and not cancelled:
        progress({"fraction": 1.0, "message": "done"})
    return {
        "status": "cancelled" if cancelled else "completed",
        "target": target,
        "subject": {
            "mass": subject.mass,
            "height": subject.height,
            "L": arm_length,
            "bar_x": subject.bar_x,
            "bar_reach": subject.bar_reach,
        },
        "models": list(predicted),
        "conditions": [c.name for c in conditions],
        "measured": measured,
        "predicted": predicted,
        "delta_paths": delta_paths,
        "delta_paths_mean_cm2": {m: None if a is None else a * 1e4 for m, a in mean_area.items()},
        # per model, the conditions whose prediction did not converge (out of d, r and Δpaths)
        "not_converged": not_converged,
        "n_not_converged": sum(len(v) for v in not_converged.values()),
        "parameters": parameters,
        "bar_costs": bar,
    }

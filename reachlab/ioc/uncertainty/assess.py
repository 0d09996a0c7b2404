"""The bootstrap, the profile and the cross-validation as the CLI, the study and a service's
aggregate part run them, with the reported intervals' rule: confidence intervals (the
bootstrap's) and identifiability ranges (the profile's) each under its own name, never merged.
The forward model measures every prediction as the recordings are measured
(``reachlab.ioc.measured``), so no processing bias is added to the intervals."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from reachlab.arm import Subject
from reachlab.ioc.conditions import Condition
from reachlab.ioc.excess import EXCESS_RULE, ExcessNoise
from reachlab.ioc.result import IocResult
from reachlab.ioc.uncertainty.anchors import ANCHOR_RULE, not_identifiable, vertex_anchors
from reachlab.ioc.uncertainty.bias import bias_check
from reachlab.ioc.uncertainty.bootstrap import FLOOR_RULE
from reachlab.ioc.uncertainty.bootstrap import bootstrap as _bootstrap
from reachlab.ioc.uncertainty.crossval import cross_validate as _cross_validate
from reachlab.ioc.uncertainty.crossval import cross_validation_summary
from reachlab.ioc.uncertainty.profile import profile as _profile

INTERVAL_RULE = (
    "low/high = the bootstrap's expanded percentile interval at the stated level (Hesterberg "
    "2015: percentiles at percentile_level, widened for the few trials per condition; a "
    "confidence interval of the sampling spread of the trials; the forward model measures "
    "predictions as the "
    "recordings are, so no processing bias is added); the mixes the data cannot reject are "
    "the identifiability ranges, reported apart and never merged into it"
)


def reported_intervals(uncertainty: dict[str, Any]) -> dict[str, Any]:
    """The ``"uncertainty"`` report with its rule stated: the intervals are the bootstrap's
    percentile intervals at ``level`` (``INTERVAL_RULE``), nothing merged into them."""
    if "contributions" not in uncertainty:
        return uncertainty
    out = dict(uncertainty)
    out["interval_rule"] = INTERVAL_RULE
    out["interval_kind"] = "confidence"
    return out


# ---------------------------------------------------------------------------------------------
# all three, as the CLI and the study run them

DEFAULT_PROFILE_BOOTSTRAP = 20  # resamples run for the Φ floor when a profile is asked alone
# (the parameters of ``assess`` are named as the job parameters and shadow the functions:
# they are imported as _bootstrap, _profile, _cross_validate)


def after_bootstrap(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    uncertainty: dict[str, Any],
    *,
    profile: bool = False,
    vertices: bool = True,
    processes: int = 1,
    nodes: int | None = None,
    energy: str = "smooth",
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """What follows an aggregated bootstrap (``assess`` and a service's aggregate part run the
    same): with ``profile`` the identifiability profile (each mix judged with its own noise
    term; with ``vertices`` the pure searched costs and their edges as anchors,
    ``vertex_anchors``), and the reported intervals: ``{"uncertainty": ...,
    "identifiability": ...}``."""
    out: dict[str, Any] = {"uncertainty": dict(uncertainty)}
    unc = out["uncertainty"]
    if profile:
        floor = unc.get("phi_floor")
        if floor is None:
            out["identifiability"] = {"status": "failed", "reason": "no bootstrap resample"}
        else:
            # each mix's own noise term (reachlab.ioc.excess); at α* it is ``floor``
            noise = ExcessNoise.from_uncertainty(unc, result.phi_lowest)
            anchors: list[dict[str, Any]] = []
            if vertices:
                if progress is not None:
                    progress({"fraction": 0.0, "message": "the pure costs and their edges"})
                anchors = vertex_anchors(
                    subject, conditions, result, processes=processes, nodes=nodes,
                    energy=energy, noise=noise, should_stop=should_stop,
                )["points"]  # fmt: skip
            ident = _profile(
                subject, conditions, result, 0.0 if noise else floor,
                processes=processes, nodes=nodes, energy=energy, anchors=anchors, noise=noise,
                progress=progress, should_stop=should_stop,
            )  # fmt: skip
            ident["phi_floor_noise"] = float(floor)  # at α*
            ident["noise_per_mix"] = noise is not None
            ident["phi_floor_rule"] = (EXCESS_RULE if noise else FLOOR_RULE) + (
                ANCHOR_RULE if vertices else ""
            )
            ident["not_identifiable"] = not_identifiable(ident)
            out["identifiability"] = ident
    if "contributions" in unc:
        out["uncertainty"] = reported_intervals(unc)
    return out


def assess(
    subject: Subject,
    conditions: Sequence[Condition],
    result: IocResult,
    *,
    bootstrap: int = 0,
    level: float = 0.9,
    profile: bool = False,
    cross_validate: bool = False,
    bias: int = 0,
    seed: int = 0,
    processes: int = 1,
    ioc_options: dict[str, Any] | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """``{"uncertainty", "identifiability", "cross_validation", "bias"}`` as asked (a profile
    without a bootstrap runs ``DEFAULT_PROFILE_BOOTSTRAP`` resamples for its floor): confidence
    intervals and identifiability ranges, each under its own name (``reported_intervals``);
    with ``bias`` that many simulations at the fit estimate its bias, and the bootstrap's
    intervals are given again corrected for it (``reachlab.ioc.uncertainty.bias``)."""
    opts = dict(ioc_options or {})
    nodes, energy = opts.get("nodes"), opts.get("energy", "smooth")
    out: dict[str, Any] = {}
    if profile and not bootstrap:
        bootstrap = DEFAULT_PROFILE_BOOTSTRAP
    if bootstrap:
        out["uncertainty"] = _bootstrap(
            subject, conditions, result, int(bootstrap), level=level, seed=seed,
            processes=processes, nodes=nodes, energy=energy, progress=progress,
            should_stop=should_stop,
        )  # fmt: skip
        out.update(
            after_bootstrap(
                subject, conditions, result, out["uncertainty"], profile=profile,
                processes=processes, nodes=nodes, energy=energy, progress=progress,
                should_stop=should_stop,
            )
        )  # fmt: skip
    if cross_validate:
        cv = _cross_validate(
            subject, conditions, costs=list(result.searched), metric=result.metric,
            target=str(result.extra.get("target", "bar")), nodes=nodes, energy=energy,
            max_evaluations=opts.get("max_evaluations"), processes=processes,
            progress=progress, should_stop=should_stop,
        )  # fmt: skip
        out["cross_validation"] = cv
        out["cross_validation_summary"] = cross_validation_summary(cv)
    if bias:
        out["bias"] = bias_check(
            subject, conditions, result, int(bias), level=level, seed=seed,
            processes=processes, ioc_options=opts, uncertainty=out.get("uncertainty"),
            progress=progress, should_stop=should_stop,
        )  # fmt: skip
    return out

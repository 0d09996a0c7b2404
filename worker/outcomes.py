"""Whether a stored part's science converged, folded into its job's ``outcome``.

A job that ran to the end is ``succeeded``; its ``outcome`` says whether what it computed
converged: "not_converged" as soon as one part's result did not (an IOC stopped at its
evaluation cap or by a failed search step, a simulation or comparison whose solve did not
converge, a study subject with either), with the reasons in ``outcome_detail``.  A job whose
IOC had no inner solve converge at all is ``failed`` instead (``worker.runners.ioc``).
"""

from __future__ import annotations

from typing import Any

from backend.dispatch import ASSESSING
from backend.models import Job

MAX_DETAIL = 4000


def _ioc_reason(ioc: dict[str, Any]) -> str | None:
    status = ioc.get("status", "converged")
    if status == "converged":
        return None
    return f"IOC {status}: {ioc.get('status_detail') or 'no detail'}"


def _compare_reason(compare: dict[str, Any]) -> str | None:
    missing = {m: c for m, c in (compare.get("not_converged") or {}).items() if c}
    if not missing:
        return None
    listed = "; ".join(f"{m} from {', '.join(c)}" for m, c in missing.items())
    return f"predictions that did not converge (left out of d, r and Δpaths): {listed}"


def part_reasons(kind: str, payload: dict[str, Any]) -> list[str]:
    """Why this part's result is not a converged one (empty: it is)."""
    if kind == "simulate":
        ok = payload.get("converged", True)
        return [] if ok else [f"the OCP did not converge ({payload.get('status')})"]
    if kind == "ioc":
        return [r for r in [_ioc_reason(payload)] if r]
    if kind == "compare":
        return [r for r in [_compare_reason(payload)] if r]
    if kind == "design":
        failed = payload.get("failed_solves") or []
        listed = "; ".join(f"{f['rival']} from {f['condition']}" for f in failed[:20])
        return [f"OCPs that did not converge (candidates left out): {listed}"] if failed else []
    if kind == "study" and "ioc" in payload:  # a subject part (the aggregate adds nothing)
        reasons = [_ioc_reason(payload["ioc"]), _compare_reason(payload.get("compare") or {})]
        truth = payload.get("generating") or {}
        if truth and not truth.get("converged", True):
            conds = ", ".join(truth.get("not_converged") or [])
            reasons.append(f"the generating mix's solve did not converge in {conds}")
        return [r for r in reasons if r]
    return []


def assessment_reasons(payload: dict[str, Any]) -> list[str]:
    """Why an assessment of a fit is not whole: resamples that failed, a profile that stopped.
    (A resample or a fold alone adds nothing: the assessment counts them.)"""
    reasons = []
    unc = payload.get("uncertainty") or {}
    if (unc and unc.get("status") != "complete") or unc.get("failed"):
        reasons.append(
            f"bootstrap {unc.get('status')}: {unc.get('used', 0)} of {unc.get('bootstrap')} "
            f"resamples usable ({unc.get('failed', 0)} failed)"
        )
    ident = payload.get("identifiability") or {}
    if ident and ident.get("status") != "complete":
        reasons.append(f"identifiability profile {ident.get('status')}")
    return reasons


def record_outcome(job: Job, part: str, payload: dict[str, Any]) -> None:
    """Fold one stored part into the job's outcome (the caller commits)."""
    if any(a in part for a in ASSESSING):
        reasons = assessment_reasons(payload) if part.endswith("/assessment") else []
    else:
        reasons = part_reasons(job.kind, payload)
    if not reasons:
        job.outcome = job.outcome or "converged"
        return
    line = (f"{part}: " if job.parts_total > 1 else "") + "; ".join(reasons)
    detail = f"{job.outcome_detail}\n{line}" if job.outcome_detail else line
    job.outcome, job.outcome_detail = "not_converged", detail[:MAX_DETAIL]

"""Tidy (long) tables of job results: one observation per row, one variable per column.

``/jobs/{id}/result.csv`` is one wide row per part (861 columns for a compare job); analysis
software (pandas, R, SPSS) wants the long shape instead:

- ``features``: one row per model x condition x feature (compare jobs, a study's subjects):
  the measured mean ± sd across trials and the model's predicted value;
- ``contributions``: one row per cost x condition (ioc, a study's subjects: the fitted mix;
  simulate: the model's own mix, one row per model x condition x cost).

Pure functions of the stored payloads (no database): ``backend.routes.exports`` serves them as
CSV or Parquet, and the column lists below are the ones documented in backend/README.md.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

from backend.dispatch import ASSESSING
from reachlab.compare import PARAMETERS
from reachlab.costs import COST_NAMES
from reachlab.tables import csv_records

# Column name -> Arrow type name (for Parquet; CSV writes the same columns in this order).
KEY_COLUMNS = {"job_id": "int64", "kind": "string", "part": "string", "subject_id": "int64"}
FEATURE_COLUMNS = {
    **KEY_COLUMNS,
    "model": "string",
    "condition": "string",
    "feature": "string",
    "measured": "float64",
    "measured_sd": "float64",
    "n_trials": "int64",
    "predicted": "float64",
    "converged": "bool_",
    "solver_status": "string",
}
CONTRIBUTION_COLUMNS = {
    **KEY_COLUMNS,
    "model": "string",
    "condition": "string",
    "cost": "string",
    "contribution": "float64",
    "weight": "float64",
    "weight_normalised": "float64",
    "true_contribution": "float64",
    "phi": "float64",
    "status": "string",
}
TABLES = {"features": FEATURE_COLUMNS, "contributions": CONTRIBUTION_COLUMNS}
# Which parts of which kind feed each table (a study's aggregate has no rows of its own).
SOURCES = {
    "features": {"compare", "study"},
    "contributions": {"ioc", "study", "simulate"},
}
DELTA_PATH = "delta_path"  # the area between predicted and mean measured paths (m²)


def _subject_id(part: str, job_subject: int | None) -> int | None:
    # A study's parts are "subject/<id>"; every other kind names its subject on the job.
    if part.startswith("subject/"):
        return int(part.split("/", 1)[1])
    return job_subject


def feature_rows(comparison: Mapping[str, Any], key: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """compare_models(...) output -> model x condition x feature rows (Δpath: no measured)."""
    measured = comparison.get("measured", {})
    predicted = comparison.get("predicted", {})
    delta = comparison.get("delta_paths", {})
    for model in comparison.get("models", []):
        for cond in comparison.get("conditions", []):
            meas = measured.get(cond, {})
            pred = predicted.get(model, {}).get(cond)
            common = {
                **key,
                "model": model,
                "condition": cond,
                "n_trials": meas.get("n_trials"),
                "converged": None if pred is None else pred.get("converged"),
                "solver_status": None if pred is None else pred.get("status"),
            }
            for feature in PARAMETERS:
                yield {
                    **common,
                    "feature": feature,
                    "measured": meas.get("parameters", {}).get(feature),
                    "measured_sd": meas.get("parameters_sd", {}).get(feature),
                    "predicted": None if pred is None else pred["parameters"].get(feature),
                }
            yield {
                **common,
                "feature": DELTA_PATH,
                "measured": None,
                "measured_sd": None,
                "predicted": delta.get(model, {}).get(cond),
            }


def contribution_rows(
    ioc: Mapping[str, Any], key: dict[str, Any], true: Mapping[str, Any] | None = None
) -> Iterator[dict[str, Any]]:
    """IocResult.to_dict() -> cost x condition rows of the fitted mix (``true``: a study
    subject's generating mix, its contributions beside the fitted ones)."""
    weights = ioc.get("weights") or {}
    normalised = ioc.get("weights_normalised") or {}
    true_contrib = (true or {}).get("contributions", {})
    for cond, values in (ioc.get("contributions") or {}).items():
        for cost in COST_NAMES:
            if cost not in values:
                continue
            yield {
                **key,
                "model": "ioc",
                "condition": cond,
                "cost": cost,
                "contribution": values[cost],
                "weight": weights.get(cost),
                "weight_normalised": normalised.get(cost),
                "true_contribution": true_contrib.get(cond, {}).get(cost) if true else None,
                "phi": (ioc.get("phi_conditions") or {}).get(cond),
                "status": ioc.get("status"),
            }


def simulation_rows(solution: Mapping[str, Any], key: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """OcpSolution.to_dict() -> one row per cost of the model's mix in its posture."""
    weights = solution.get("weights") or {}
    total = sum(w for w in weights.values() if w is not None) or None
    for cost in COST_NAMES:
        w = weights.get(cost)
        yield {
            **key,
            "model": solution.get("model"),
            "condition": solution.get("posture"),
            "cost": cost,
            "contribution": (solution.get("contributions") or {}).get(cost),
            "weight": w,
            "weight_normalised": None if w is None or total is None else w / total,
            "true_contribution": None,
            "phi": None,
            "status": solution.get("status"),
        }


def rows(
    table: str, kind: str, job_id: int, job_subject: int | None, results: Iterable[Any]
) -> list[dict[str, Any]]:
    """The rows of ``table`` from a job's result rows (objects with .part and .payload)."""
    out: list[dict[str, Any]] = []
    for result in results:
        if result.part == "aggregate" or any(a in result.part for a in ASSESSING):
            continue  # a resample, fold or assessment adds no row: the fit's rows are the mix
        payload = result.payload
        key = {
            "job_id": job_id,
            "kind": kind,
            "part": result.part,
            "subject_id": _subject_id(result.part, job_subject),
        }
        if table == "features":
            comparison = payload.get("compare") if kind == "study" else payload
            if comparison:
                out.extend(feature_rows(comparison, key))
        elif kind == "simulate":
            out.extend(simulation_rows(payload, key))
        else:
            ioc = payload.get("ioc") if kind == "study" else payload
            if ioc:
                out.extend(contribution_rows(ioc, key, payload.get("generating")))
    return out


def to_csv(table: str, records: list[dict[str, Any]]) -> str:
    # Subject names and condition labels are the users': never a formula in a spreadsheet.
    return csv_records(list(TABLES[table]), records)


PROVENANCE_KEY = b"reachlab.provenance"  # the Parquet file's key-value metadata


def provenance_of(payloads: Iterable[tuple[str, Mapping[str, Any]]]) -> dict[str, Any]:
    """{part: its provenance block} of the parts that carry one (reachlab.provenance)."""
    return {part: p["provenance"] for part, p in payloads if isinstance(p.get("provenance"), dict)}


def to_parquet(
    table: str, records: list[dict[str, Any]], provenance: Mapping[str, Any] | None = None
) -> bytes:
    """The table with typed columns; ``provenance`` ({part: block}) in the file's metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = TABLES[table]
    schema = pa.schema([(name, getattr(pa, kind)()) for name, kind in columns.items()])
    if provenance:
        schema = schema.with_metadata({PROVENANCE_KEY: json.dumps(provenance).encode()})
    arrays = {name: [r.get(name) for r in records] for name in columns}
    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pydict(arrays, schema=schema), buf)
    return buf.getvalue()

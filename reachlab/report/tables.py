"""The study's tables as CSV texts, and the report folder."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from reachlab.costs import COST_NAMES
from reachlab.tables import csv_text as to_csv  # subject names are the users': no formulas


def csv_tables(result: Mapping[str, Any]) -> dict[str, str]:
    """The study's tables as CSV texts: table2, table3, contributions, delta_paths."""
    t2_rows = []
    for key, entry in result["table2"].items():
        for cond, stats in entry["by_condition"].items():
            anova = entry.get("anova") or {}
            t2_rows.append(
                [key, cond, stats["mean"], stats["sd"], stats["n"], anova.get("f"), anova.get("p")]
            )
    contrib_rows = [[s, *[c[n] for n in COST_NAMES]] for s, c in result["contributions"].items()]
    return {
        "table2": to_csv(
            ["feature", "condition", "mean", "sd", "n", "anova_F", "anova_p"], t2_rows
        ),
        "table3": to_csv(
            ["subject", "error_cm"], [[s, e] for s, e in result["table3_error_cm"].items()]
        ),
        "contributions": to_csv(["subject", *COST_NAMES], contrib_rows),
        "delta_paths": to_csv(
            ["model", "mean_cm2", "sd_cm2", "n"],
            [[m, v["mean"], v["sd"], v["n"]] for m, v in result["delta_paths_cm2"].items()],
        ),
    }


def write_report(result: Mapping[str, Any], out_dir: str | Path) -> list[Path]:
    """report.html, study_result.json and the CSV tables in ``out_dir``."""
    from reachlab.report.html import html_report

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "report.html", out / "study_result.json"]
    paths[0].write_text(html_report(result))
    paths[1].write_text(json.dumps(result, indent=1))
    for name, text in csv_tables(result).items():
        (out / f"{name}.csv").write_text(text)
        paths.append(out / f"{name}.csv")
    return paths

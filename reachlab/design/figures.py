"""The design's figures as Plotly JSON (the dashboard and ``reachlab design --figures`` draw them
as they are).  No plotting library is imported: the figures are plain dictionaries."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from reachlab.arm import Subject


def figures(
    report: Mapping[str, Any],
    subject: Subject,
    paths: Mapping[tuple[str, str], np.ndarray],
    rivals: Sequence[str],
) -> dict[str, Any]:
    """``workspace``: the candidate starts' fingertips coloured by the predicted interval width
    if the whole budget were recorded there (the recommended and compared starts marked, the
    bar drawn); ``paths``: the rivals' predicted paths from the best and the worst candidate."""
    ranked = [r for r in report["ranking"] if r["converged"]]
    bar = {
        "x": [subject.bar_x] * 2,
        "y": [-subject.bar_reach, subject.bar_reach],
        "mode": "lines",
        "name": "bar",
        "line": {"color": "black", "width": 3},
    }
    width_pp = [100 * r["predicted_rms_width_if_all_here"] for r in ranked]
    traces: list[dict[str, Any]] = [
        bar,
        {
            "x": [r["start_fingertip_m"][0] for r in ranked],
            "y": [r["start_fingertip_m"][1] for r in ranked],
            "text": [f"{r['name']} (rank {r['rank']})" for r in ranked],
            "mode": "markers",
            "name": "candidate starts",
            "marker": {
                "size": 12,
                "color": width_pp,
                "colorscale": "Viridis",
                "reversescale": True,
                "showscale": True,
                "colorbar": {"title": {"text": "RMS interval<br>width (pp)"}},
            },
        },
    ]
    for key, symbol in (("recommended", "circle-open"), ("compared", "x-thin-open")):
        d = report.get(key)
        if d:
            traces.append(
                {
                    "x": [c["start_fingertip_m"][0] for c in d["conditions"]],
                    "y": [c["start_fingertip_m"][1] for c in d["conditions"]],
                    "text": [f"{c['name']}: {c['trials']} trials" for c in d["conditions"]],
                    "mode": "markers",
                    "name": key,
                    "marker": {
                        "size": 20,
                        "symbol": symbol,
                        "line": {"width": 2},
                        "color": "crimson" if key == "recommended" else "grey",
                    },
                }
            )
    layout = {
        "title": {"text": "Candidate starts by information"},
        "xaxis": {"title": {"text": "x (m)"}},
        "yaxis": {"title": {"text": "y (m)"}, "scaleanchor": "x"},
    }
    out: dict[str, Any] = {"workspace": {"data": traces, "layout": layout}}
    if ranked:
        best, worst = ranked[0]["name"], ranked[-1]["name"]
        lines: list[dict[str, Any]] = [bar]
        for cond, dash in ((best, "solid"), (worst, "dot")):
            for rival in rivals:
                p = paths.get((rival, cond))
                if p is None:
                    continue
                lines.append(
                    {
                        "x": p[::4, 0].round(5).tolist(),
                        "y": p[::4, 1].round(5).tolist(),
                        "mode": "lines",
                        "name": f"{rival} from {cond}",
                        "line": {"dash": dash},
                    }
                )
        out["paths"] = {
            "data": lines,
            "layout": {
                "title": {"text": f"Rivals' predicted paths: best ({best}) and worst ({worst})"},
                "xaxis": {"title": {"text": "x (m)"}},
                "yaxis": {"title": {"text": "y (m)"}, "scaleanchor": "x"},
            },
        }
    return out

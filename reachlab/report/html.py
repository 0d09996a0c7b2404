"""The study report as one self-contained HTML page (Jinja2 template ``study.html.j2``)."""

from __future__ import annotations

import base64
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any

from reachlab.costs import COST_NAMES, MODELS

HERE = Path(__file__).resolve().parent
# the figures' size: the width of an A4 page inside its margins (180 mm at 96 px per inch)
FIGURE_WIDTH, FIGURE_HEIGHT = 680, 380
FONT = 'system-ui, -apple-system, "Segoe UI", Roboto, sans-serif'
# the dashboard's colours (frontend/views/results.js MODEL_COLORS): a cost, and the model made
# of it alone, have one colour
COLORS = {
    "hand_jerk": "#1f77b4",
    "angle_jerk": "#17becf",
    "angle_acceleration": "#2ca02c",
    "torque_change": "#9467bd",
    "torque": "#8c564b",
    "geodesic": "#bcbd22",
    "energy": "#ff7f0e",
    "effort": "#7f7f7f",
    "hybrid": "#d62728",
}
ACCENT = "#1f5fa8"
TABLE2_LABELS = {
    "md": "MD (s)",
    "pv": "PV (m/s)",
    "mean_velocity": "mean velocity (m/s)",
    "tpv": "TPV",
    "vpeak_vmean": "Vpeak/Vmean",
    "cd": "CD (m)",
    "rp": "RP (/L)",
    "mv_deg": "MV (°)",
    "sipc": "sIPC",
}


def cost_label(name: str) -> str:
    """C1 … C8 as the paper numbers them: "C4 torque change"."""
    return f"C{COST_NAMES.index(name) + 1} {name.replace('_', ' ')}"


def model_label(name: str) -> str:
    """A single-cost model as its cost, a mix as its weights: "hybrid 0.1 C3 + C7"."""
    if name in COST_NAMES:
        return cost_label(name)
    weights = MODELS.get(name)
    if weights is None:
        return name
    terms = [
        ("" if w == 1 else f"{w:g} ") + f"C{i + 1}" for i, w in enumerate(weights.tolist()) if w
    ]
    return f"{name} {' + '.join(terms)}"


def model_order(models: list[str]) -> list[str]:
    order = [*COST_NAMES, *(m for m in MODELS if m not in COST_NAMES)]
    return sorted(models, key=lambda m: order.index(m) if m in order else len(order))


def _layout(title: str, xtitle: str, ytitle: str, **extra: Any) -> dict[str, Any]:
    return {
        "title": {"text": title, "x": 0, "xanchor": "left", "font": {"size": 14}},
        "width": FIGURE_WIDTH,
        "height": FIGURE_HEIGHT,
        "font": {"family": FONT, "size": 11, "color": "#1d2329"},
        "margin": {"l": 60, "r": 16, "t": 40, "b": 50},
        "paper_bgcolor": "#fff",
        "plot_bgcolor": "#fff",
        "xaxis": {"title": {"text": xtitle}, "automargin": True, "linecolor": "#dde2e7"},
        "yaxis": {"title": {"text": ytitle}, "automargin": True, "gridcolor": "#eceff2"},
        "legend": {"orientation": "h", "traceorder": "normal", "y": -0.3, "yanchor": "top"},
        "hoverlabel": {"namelength": -1},
        **extra,
    }


def _figures(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    contrib = result["contributions"]
    subjects = list(contrib)
    figures = [
        {
            "data": [
                {
                    "type": "bar",
                    "name": cost_label(n),
                    "x": subjects,
                    "y": [100 * contrib[s][n] for s in subjects],
                    "marker": {"color": COLORS[n]},
                }
                for n in COST_NAMES
            ],
            "layout": _layout(
                "Cost contributions per subject (Fig. 6B)",
                "subject",
                "contribution (%)",
                barmode="stack",
                height=FIGURE_HEIGHT + 40,
            ),
        }
    ]
    dp = result["delta_paths_cm2"]
    models = model_order(list(dp))
    figures.append(
        {
            "data": [
                {
                    "type": "bar",
                    "x": [model_label(m) for m in models],
                    "y": [dp[m]["mean"] for m in models],
                    # the bar below stops at 0: an area is never negative
                    "error_y": {
                        "type": "data",
                        "array": [dp[m]["sd"] or 0 for m in models],
                        "arrayminus": [min(dp[m]["sd"] or 0, dp[m]["mean"] or 0) for m in models],
                    },
                    "marker": {"color": [COLORS.get(m, ACCENT) for m in models]},
                    "name": "Δpaths",
                }
            ],
            "layout": _layout(
                "Area between predicted and measured paths (Fig. 8)",
                "model",
                "Δpaths (cm², mean ± sd over subjects)",
                showlegend=False,
            ),
        }
    )
    t3 = result["table3_error_cm"]
    figures.append(
        {
            "data": [
                {
                    "type": "bar",
                    "x": list(t3),
                    "y": list(t3.values()),
                    "marker": {"color": ACCENT},
                    "name": "error",
                }
            ],
            "layout": _layout(
                "IOC error per subject (Table 3)", "subject", "error (cm)", showlegend=False
            ),
        }
    )
    return figures


def _num(v: Any, digits: int = 3) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


NO_ANOVA = "ANOVA not computed: too few subjects per posture"


def _anova_text(a: Mapping[str, Any] | None) -> str:
    if not a:
        return "–"
    p = a["p"]
    star = " *" if p < a.get("alpha", 0.05) else ""
    return f"F({a['df_between']}, {a['df_within']}) = {a['f']:.2f}, p = {p:.3g}{star}"


def _table2(result: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    conditions = list(result.get("conditions") or [])
    if not conditions:
        conditions = sorted({c for e in result["table2"].values() for c in e["by_condition"]})
    rows = []
    for key, entry in result["table2"].items():
        cells = [TABLE2_LABELS.get(key, key)]
        for c in conditions:
            st = entry["by_condition"].get(c) or {}
            # the no-break space keeps "± sd" whole: a narrow cell breaks after the mean only
            pm = f"{st.get('mean') or 0:.3f} ±\u00a0{st.get('sd') or 0:.3f}"
            cells.append("–" if st.get("mean") is None else pm)
        anova = entry.get("anova")
        pairs = (anova or {}).get("different_pairs") or []
        cells += [_anova_text(anova), ", ".join("–".join(p) for p in pairs) or "–"]
        rows.append(cells)
    header = ["feature", *[f"{c} (mean ± sd)" for c in conditions]]
    if not any(e.get("anova") for e in result["table2"].values()):
        # said once in the title, not in every row
        return header, [r[:-2] for r in rows]
    return [*header, "one-way ANOVA of posture", "Scheffé p < 0.05"], rows


def _classes(header: list[str], wrapped: int = 0, num: str = "num") -> list[str]:
    """Each column's cell class: the first one text, numbers (``num``) after it, the last
    ``wrapped`` ones text that wraps in its cell (the table stays as wide as the page)."""
    n = len(header)
    return ["", *[num] * (n - 1 - wrapped), *["wrap"] * wrapped]


def _recovery(rec: Mapping[str, Any]) -> list[str]:
    """Sentences per kind of generating mix, each counted over its own subjects."""
    per = [v for v in (rec.get("per_subject") or {}).values() if v.get("truth_converged", True)]
    out = []
    for group in ("typical", "atypical"):
        of = [v for v in per if bool(v.get("atypical")) == (group == "atypical")]
        if not of:
            continue
        missed = [v for v in of if not v["recovered_within_5pp"]]
        text = (
            f"{group.capitalize()} mixes: {len(of) - len(missed)} of {len(of)} subjects within 5 "
            "percentage points."
        )
        if missed and all("fits_as_well_as_truth" in v for v in missed):
            as_well = sum(bool(v["fits_as_well_as_truth"]) for v in missed)
            text += (
                f" Of the {len(missed)} missed, {as_well} {'has' if as_well == 1 else 'have'} a "
                "fitted mix whose movements match the recordings at least as well as the "
                "generating mix's (a lower or equal Φ): there the recordings cannot tell the "
                "mixes apart."
            )
        out.append(text)
    if not per and "typical_total" in rec:  # an aggregate without its per-subject entries
        out.append(
            f"Typical mixes: {rec['typical_recovered']} of {rec['typical_total']} subjects "
            "within 5 percentage points."
        )
    median = rec.get("median_max_abs_difference_pp")
    out.append(f"Median largest difference: {'–' if median is None else f'{median:.1f}'} pp.")
    if rec.get("truth_not_converged"):
        out.append(
            f"{rec['truth_not_converged']} subject(s) left out: the generating mix's own solve "
            "did not converge in some condition."
        )
    return out


OUTCOME_LABELS = {
    "recovered": "recovered (within 5 pp)",
    "missed_not_identifiable": "missed but not identifiable (the generating mix lies inside "
    "every identifiability range)",
    "missed": "missed",
    "missed_unassessed": "missed, identifiability not assessed (no profile)",
    "truth_not_converged": "left out: the generating mix's own solve did not converge",
}


def recovery_outcome(entry: Mapping[str, Any]) -> str:
    """One subject's row of the recovery table (a key of ``OUTCOME_LABELS``)."""
    if not entry.get("truth_converged", True):
        return "truth_not_converged"
    outcome = entry.get("outcome") or (
        "recovered" if entry.get("recovered_within_5pp") else "missed"
    )
    if outcome == "missed" and not entry.get("identifiability_assessed"):
        return "missed_unassessed"
    return outcome


def recovery_outcome_rows(recovery: Mapping[str, Any]) -> list[tuple[str, int, str]]:
    """(label, count, subjects) per outcome of the recovery section, the empty ones left out."""
    groups: dict[str, list[str]] = {k: [] for k in OUTCOME_LABELS}
    for name, entry in (recovery.get("per_subject") or {}).items():
        groups[recovery_outcome(entry)].append(name)
    return [(OUTCOME_LABELS[k], len(v), ", ".join(v)) for k, v in groups.items() if v]


def provenance_rows(prov: Mapping[str, Any] | None) -> list[tuple[str, str]]:
    """The provenance block (``reachlab.provenance``) as a few lines a reader can check; the
    whole block is in the result's JSON."""
    if not prov:
        return []
    sw = prov.get("software") or {}
    commit = sw.get("commit")
    version = f"reachlab {sw.get('reachlab')}"
    if commit:
        version += f", commit {commit[:12]}{' (modified)' if sw.get('dirty') else ''}"
    solver = prov.get("solver") or {}
    ipopt = solver.get("ipopt") or {}
    files = prov.get("inputs") or []
    rows = [
        ("software", version),
        ("libraries", f"Python {sw.get('python')} · NumPy {sw.get('numpy')} · SciPy "
                      f"{sw.get('scipy')} · CasADi {sw.get('casadi')} · IPOPT {sw.get('ipopt')}"),
        ("solver", f"IPOPT tol {ipopt.get('tol')}, max_iter {ipopt.get('max_iter')}, "
                   f"{ipopt.get('mu_strategy')} barrier; at most "
                   f"{solver.get('max_wall_time_s')} s per solve"),
        ("inputs", f"{len(files)} file(s), each with its sha256 in the result's JSON"),
        ("seeds", ", ".join(f"{k} {v}" for k, v in (prov.get("seeds") or {}).items()) or "–"),
        ("created", str(prov.get("created"))),
    ]  # fmt: skip
    if prov.get("job"):
        rows.insert(0, ("job", f"{prov['job'].get('kind')} job {prov['job'].get('id')}"))
    return rows


@cache
def _icon() -> str:
    svg = (HERE / "favicon.svg").read_bytes()
    return "data:image/svg+xml;base64," + base64.b64encode(svg).decode()


def _bundle(plotlyjs: str | None) -> str:
    from plotly.offline import get_plotlyjs

    js = get_plotlyjs() if plotlyjs is None else plotlyjs
    if "</script" in js.lower():  # it is inlined in a <script> element: it must not end it
        raise ValueError("the plotly.js bundle contains '</script': it cannot be inlined")
    return js


def html_report(
    result: Mapping[str, Any],
    title: str = "reachlab study",
    nonce: str | None = None,
    plotlyjs: str | None = None,
) -> str:
    """One self-contained HTML page: the study's figures (Plotly, inlined) and tables.

    Every value (subject names come from users) goes through Jinja2's autoescape; the figures'
    JSON sits in non-executable ``application/json`` scripts, escaped for that context.
    ``nonce`` marks the page's two scripts for a Content-Security-Policy that allows no other.
    ``plotlyjs``: the plotly.js bundle to inline (None: the plotly package's full one, 4.6 MB);
    the figures are bar charts, so a partial bundle with bars does (the service's: 1.2 MB).
    """
    from jinja2 import Environment, FileSystemLoader
    from jinja2.utils import htmlsafe_json_dumps
    from markupsafe import Markup
    from plotly.io.json import to_json_plotly

    contrib = result["contributions"]
    dp = result["delta_paths_cm2"]
    t2_header, t2_rows = _table2(result)
    with_anova = t2_header[-1].startswith("Scheffé")
    t2_title = "Movement features per posture (Table 2)" + ("" if with_anova else f" ({NO_ANOVA})")
    tables = [
        (t2_title, t2_header, t2_rows),
        (
            "IOC error per subject (Table 3)",
            ["subject", "error (cm)"],
            [[s, _num(e, 2)] for s, e in result["table3_error_cm"].items()],
        ),
        (
            "Cost contributions per subject (%, Fig. 6B)",
            ["subject", *(cost_label(n) for n in COST_NAMES)],
            [[s, *(_num(100 * c[n], 1) for n in COST_NAMES)] for s, c in contrib.items()],
        ),
        (
            "Δpaths per model (cm², Fig. 8)",
            ["model", "mean", "sd", "subjects"],
            [
                [model_label(m), _num(dp[m]["mean"], 2), _num(dp[m]["sd"], 2), str(dp[m]["n"])]
                for m in model_order(list(dp))
            ],
        ),
    ]
    not_converged = [
        (s, v["status"], v.get("detail") or "")
        for s, v in (result.get("ioc_not_converged") or {}).items()
    ]
    recovery, outcomes, coverage = [], None, []
    if "recovery" in result:
        rec = result["recovery"]
        recovery = _recovery(rec)
        if rec.get("identifiability_assessed"):
            o = rec["outcomes"]
            outcomes = (
                f"With the identifiability profile ({rec['identifiability_assessed']} subjects): "
                f"{o['recovered']} recovered, {o['missed_not_identifiable']} missed but not "
                "identifiable (the generating mix lies inside every identifiability range: the "
                f"data cannot tell it from the fit), {o['missed']} missed."
            )
        coverage = [
            (cost_label(n), f"{c['covered']}/{c['subjects']}", f"{c['median_width_pp']:.1f}")
            for n, c in (rec.get("coverage") or {}).items()
        ]
    env = Environment(loader=FileSystemLoader(HERE), autoescape=True)
    return env.get_template("study.html.j2").render(
        title=title,
        n_subjects=len(result.get("subjects") or contrib),
        conditions=", ".join(result.get("conditions") or []),
        icon=_icon(),
        # Trusted: plotly's own bundle (it contains no "</script"), and the attribute text.
        plotlyjs=Markup(_bundle(plotlyjs)),
        nonce_attr=Markup(f' nonce="{nonce}"') if nonce else "",
        figures=[htmlsafe_json_dumps(f, dumps=to_json_plotly) for f in _figures(result)],
        figure_width=FIGURE_WIDTH,
        tables=[
            (*tables[0], _classes(t2_header, 2 if with_anova else 0, num="num pm")),
            *((*t, _classes(t[1])) for t in tables[1:]),
        ],
        not_converged=not_converged,
        recovery=recovery,
        outcomes=outcomes,
        outcome_rows=recovery_outcome_rows(result.get("recovery") or {}),
        coverage=coverage,
        provenance=provenance_rows(result.get("provenance")),
    )

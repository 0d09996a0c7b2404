"""The dashboard's and the study report's layout, read from the page in headless chromium: no
table wider than its card, one number of decimals per column, figure labels whole and inside
their figure, the costs in the paper's C1…C8 order, path panels of one size with axis titles,
recovery counts per kind of mix, the report styled like the dashboard and printing on A4 as
vector figures, no 404.  Plotly is loaded only by the views with figures, from the versioned,
immutable address.

Content: subjects through the API; an IOC job and a study job inserted as rows whose payloads
are the library's own objects (``IocResult.to_dict`` over five real OCP solves, and
``reachlab.aggregate.aggregate`` of three subjects built from those solves' features), so no solve
of the IOC search runs here.  Screenshots go to the test's tmp dir."""

from __future__ import annotations

import re
from datetime import UTC, datetime

import pytest
from sqlalchemy import create_engine
from sqlalchemy.orm import Session

from backend.models import Job, Result
from reachlab.aggregate import TABLE2_FEATURES, aggregate
from reachlab.compare import PARAMETERS
from reachlab.costs import COST_NAMES, MODELS
from reachlab.ioc.result import IocResult
from reachlab.ocp import simulate

pytestmark = [pytest.mark.browser, pytest.mark.service]

POSTURES = ("P1", "P2", "P3", "P4", "P5")
LONG_NOTES = "recorded twice because the first session's markers fell off; " * 4
LONG_ATTRIBUTES = {"group": "control", "site": "lab B, second floor", "protocol": "x" * 120}


def goto(pg, hash_: str) -> None:
    pg.goto(f"/{hash_}")
    pg.wait_for_function("h => document.getElementById('main').dataset.rendered === h", arg=hash_)


def drawn(pg, selector: str) -> None:
    pg.wait_for_selector(f"{selector}.js-plotly-plot .main-svg")


@pytest.fixture(scope="module")
def solves() -> dict:
    return {p: simulate("hybrid", p, nodes=15) for p in POSTURES}


def _ioc_payload(solves: dict) -> dict:
    weights = MODELS["hybrid"]
    return IocResult(
        cost_names=COST_NAMES,
        weights=weights,
        phi=0.01,
        status="converged",
        method="fast",
        metric="phi1",
        n_solves=5,
        wall_time_s=1.0,
        outer_iterations=1,
        contributions={p: s.contributions for p, s in solves.items()},
        fitted={p: {"hand": s.hand.tolist(), "rp": s.features.rp} for p, s in solves.items()},
        e_cart=dict.fromkeys(solves, 0.01),
        e_curv=dict.fromkeys(solves, 0.005),
    ).to_dict()


def _study_subject(solves: dict, k: int, truth_shift: float, atypical: bool, phi_true: float):
    """A subject whose features are the solves' plus a subject offset, whose fitted mix is the
    solves' contributions and whose generating mix moves ``truth_shift`` of energy's share."""
    features = {
        p: {key: float(s.features.to_dict().get(key) or 0.0) + 0.01 * k * (i + 1)
            for key in TABLE2_FEATURES}
        for i, (p, s) in enumerate(solves.items())
    }  # fmt: skip
    fit = {
        p: dict(zip(COST_NAMES, s.contributions.tolist(), strict=True)) for p, s in solves.items()
    }
    energy = COST_NAMES.index("energy")
    truth = {
        p: {n: v + (truth_shift if n == "angle_jerk" else 0) - (truth_shift if i == energy else 0)
            for i, (n, v) in enumerate(c.items())}
        for p, c in fit.items()
    }  # fmt: skip
    models = list(MODELS)
    return {
        "features": features,
        "ioc": {"table3_error": 0.01 * (k + 1), "phi": 0.01, "contributions": fit},
        "compare": {
            "models": models,
            "delta_paths_mean_cm2": {m: 1.0 + i + k for i, m in enumerate(models)},
            "parameters": {
                p: {m: {"d": 0.1 * (i + 1), "r": 0.5} for i, m in enumerate(models)}
                for p in PARAMETERS
            },
        },
        "generating": {"contributions": truth, "phi": phi_true, "atypical": atypical},
    }


def _insert(
    url: str, kind: str, subject_id: int | None, items: list[tuple[str, dict]], **fields
) -> int:
    """A finished job with these result parts (``fields``: other columns, e.g. its outcome)."""
    now = datetime.now(UTC)
    engine = create_engine(url)
    with Session(engine) as session:
        job = Job(kind=kind, subject_id=subject_id, status="succeeded",
                  progress={"fraction": 1.0}, attempts=1, parts_total=len(items),
                  parts_done=len(items), started_at=now, finished_at=now,
                  **{"params": {}, **fields})  # fmt: skip
        session.add(job)
        session.flush()
        for part, payload in items:
            session.add(Result(job_id=job.id, part=part, kind=kind, payload=payload))
        session.commit()
        job_id = job.id
    engine.dispose()
    return job_id


def _inside(box: dict, frame: dict) -> bool:
    return (
        box["x"] >= frame["x"] - 0.5
        and box["y"] >= frame["y"] - 0.5
        and box["x"] + box["width"] <= frame["x"] + frame["width"] + 0.5
        and box["y"] + box["height"] <= frame["y"] + frame["height"] + 0.5
    )


def test_layout_polish_and_the_report(page, service, solves, tmp_path):
    pg, console = page
    api = service.client()
    failed: list[str] = []
    pg.on("response", lambda r: failed.append(f"{r.status} {r.url}") if r.status >= 400 else None)
    conv = api.get("/conventions").json()
    assert conv["costs"] == list(COST_NAMES) and conv["bar_fraction"] == 0.85
    labels = [f"C{i + 1} " for i in range(8)]

    long = {"notes": LONG_NOTES, "attributes": LONG_ATTRIBUTES}
    heavy = api.post(
        "/subjects", json={"name": "polish-long", "mass": 70.8, "height": 1.77, **long}
    )
    whole = api.post("/subjects", json={"name": "polish-whole", "mass": 71, "height": 1.8})
    assert heavy.status_code == 201 and whole.status_code == 201, heavy.text + whole.text
    ioc_id = _insert(
        service.env["REACHLAB_DATABASE_URL"], "ioc", whole.json()["id"],
        [("ioc", _ioc_payload(solves))],
    )  # fmt: skip
    per_subject = {
        "S1": _study_subject(solves, 0, 0.01, False, 0.02),  # recovered
        "S2": _study_subject(solves, 1, 0.2, False, 0.02),  # missed, fits as well as the truth
        "S3": _study_subject(solves, 2, 0.2, True, 0.001),  # atypical, missed, fits worse
    }
    agg = aggregate(per_subject)
    study_id = _insert(service.env["REACHLAB_DATABASE_URL"], "study", None, [("aggregate", agg)])

    # --- subjects: the table fits its card, every row's links on the screen; masses alike
    goto(pg, "#/subjects")
    pg.wait_for_selector("table.data tbody tr >> text=polish-long")
    assert pg.evaluate("window.Plotly") is None  # a list view does not load the bundle
    dashboard_look = pg.evaluate(
        "() => { const s = getComputedStyle(document.documentElement);"
        " return [s.fontFamily, s.backgroundColor, s.color]; }"
    )
    assert pg.locator("script[src*='plotly']").count() == 0
    wrap = pg.evaluate(
        "() => { const w = document.querySelector('#main .table-wrap');"
        " return [w.scrollWidth, w.clientWidth, innerWidth]; }"
    )
    assert wrap[0] <= wrap[1] + 1 and wrap[1] <= wrap[2], wrap
    for link in pg.locator("table.data tbody tr a", has_text="jobs").all():
        box = link.bounding_box()
        assert box is not None and box["x"] + box["width"] <= wrap[2], box
    masses = pg.eval_on_selector_all(
        "table.data tbody tr", "rows => rows.map(r => r.children[2].textContent)"
    )
    assert all(re.fullmatch(r"\d+\.\d", m) for m in masses), masses
    texts = pg.locator("table.data tbody tr", has_text="polish-").all_inner_texts()
    assert any("70.8" in t for t in texts) and any("71.0" in t for t in texts), texts
    pg.screenshot(path=str(tmp_path / "subjects.png"), full_page=True)

    # --- an IOC job: Plotly from its versioned address, kept by the browser
    with pg.expect_response(re.compile(r"/static/vendor/plotly-(basic-)?[\d.]+\.min\.js$")) as got:
        goto(pg, f"#/jobs/{ioc_id}")
    assert "immutable" in got.value.headers["cache-control"]
    pg.wait_for_selector("#job-result[data-ready='1']")
    for sel in ("#fig-weights", "#fig-contributions", "#fig-fit"):
        drawn(pg, sel)
    # the weights' cost labels: the API's C1…C8, whole, inside the figure
    ticks = pg.locator("#fig-weights .xtick text")
    names = ticks.all_text_contents()
    assert [n[:3] for n in names] == labels, names
    assert names[3] == "C4 torque change" and names[4] == "C5 torque"
    frame = pg.locator("#fig-weights .main-svg").first.bounding_box()
    boxes = [t.bounding_box() for t in ticks.all()]
    assert all(_inside(b, frame) for b in boxes), boxes
    # the stacked contributions: legend in C1…C8 order, hover names whole
    legend = pg.locator("#fig-contributions .legendtext").all_text_contents()
    assert [n[:3] for n in legend] == labels, legend
    pg.evaluate(
        "() => Plotly.Fx.hover(document.getElementById('fig-contributions'),"
        " [{curveNumber: 3, pointNumber: 0}])"
    )
    assert "C4 torque change" in pg.locator("#fig-contributions .hovertext").first.text_content()
    # Fig. 5C: five panels of one size, each with its axis title
    panels = pg.evaluate(
        """() => { const L = document.getElementById('fig-fit')._fullLayout;
        return [1, 2, 3, 4, 5].map((i) => {
          const n = i === 1 ? '' : String(i);
          return [L['xaxis' + n]._length, L['yaxis' + n]._length];
        }); }"""
    )
    assert max(w for w, _ in panels) - min(w for w, _ in panels) <= 1, panels
    assert max(h for _, h in panels) - min(h for _, h in panels) <= 1, panels
    assert min(w for w, _ in panels) > 60 and min(h for _, h in panels) > 60, panels
    xtitles = pg.locator("#fig-fit text[class$='title']").all_text_contents()
    assert xtitles.count("x (m)") == 5 and "y (m)" in xtitles, xtitles
    pg.screenshot(path=str(tmp_path / "ioc.png"), full_page=True)

    # --- the study: Fig. 8 in C1…C8 order, Table 2 inside its card, recovery per kind of mix
    goto(pg, f"#/jobs/{study_id}")
    pg.wait_for_selector("#job-result[data-ready='1']")
    for sel in ("#fig6b-contributions", "#fig8-study"):
        drawn(pg, sel)
    bars = pg.locator("#fig8-study .xtick text").all_text_contents()
    assert [b[:3] for b in bars[:8]] == labels and bars[8].startswith("hybrid"), bars
    legend = pg.locator("#fig6b-contributions .legendtext").all_text_contents()
    assert [n[:3] for n in legend] == labels, legend
    t2 = pg.evaluate(
        "() => { const w = document.querySelector('#table2 .table-wrap');"
        " return [w.scrollWidth, w.clientWidth]; }"
    )
    assert t2[0] <= t2[1] + 1, t2
    # the longest list of Scheffé pairs, whole in its cell (rows in the result's feature order)
    row, pairs = max(
        enumerate((e["anova"] or {}).get("different_pairs", []) for e in agg["table2"].values()),
        key=lambda x: len(x[1]),
    )
    scheffe = pg.locator("#table2 tbody tr").nth(row).locator("td").last
    assert len(pairs) >= 2 and scheffe.inner_text() == ", ".join("–".join(p) for p in pairs)
    cell = scheffe.bounding_box()
    card = pg.locator("#table2").bounding_box()
    assert cell is not None and card is not None and _inside(cell, card), (cell, card)
    rec = agg["recovery"]["per_subject"]
    for group, atypical in (("typical", False), ("atypical", True)):
        of = [v for v in rec.values() if v["atypical"] == atypical]
        missed = [v for v in of if not v["recovered_within_5pp"]]
        as_well = sum(bool(v["fits_as_well_as_truth"]) for v in missed)
        text = pg.inner_text(f"#recovery-{group}")
        assert f"{len(of) - len(missed)} of {len(of)} subjects" in text, text
        assert f"Of the {len(missed)} missed, {as_well} " in text, text
    assert "cannot tell the two mixes apart" in pg.inner_text("#study-recovery")
    pg.screenshot(path=str(tmp_path / "study.png"), full_page=True)

    # --- the report: the dashboard's look, titled axes, the ANOVA filled, A4 vector print
    pg.goto(f"/jobs/{study_id}/report.html")
    pg.wait_for_function("() => document.querySelectorAll('.js-plotly-plot .main-svg').length")
    pg.wait_for_function("() => document.querySelectorAll('.js-plotly-plot').length === 3")
    style = pg.evaluate(
        "() => { const s = getComputedStyle(document.documentElement);"
        " return [s.fontFamily, s.backgroundColor, s.color]; }"
    )
    assert style == dashboard_look and "system-ui" in style[0], (style, dashboard_look)
    xaxis = pg.eval_on_selector_all(
        ".js-plotly-plot", "gs => gs.map(g => g.querySelector('.xtitle')?.textContent)"
    )
    assert xaxis == ["subject", "model", "subject"], xaxis
    anova = pg.evaluate(  # the first table is Table 2: its next to last column
        "() => [...document.querySelector('table.data').tBodies[0].rows]"
        ".map(r => r.cells[r.cells.length - 2].textContent)"
    )
    assert len(anova) == len(agg["table2"]) and all(a.startswith("F(4, 10) = ") for a in anova)
    assert pg.locator("link[rel=icon]").count() == 1
    pg.screenshot(path=str(tmp_path / "report.png"), full_page=True)
    pdf = pg.pdf(prefer_css_page_size=True)
    (tmp_path / "report.pdf").write_bytes(pdf)
    boxes = {tuple(round(float(v)) for v in m.groups())
             for m in re.finditer(rb"/MediaBox \[0 0 ([\d.]+) ([\d.]+)\]", pdf)}  # fmt: skip
    assert boxes == {(595, 842)}, boxes  # A4 in points, every page
    assert b"/Subtype /Image" not in pdf  # the figures are paths and text, not pictures

    assert failed == [], failed  # no 404 (the icon included)
    assert console.unexpected() == [], console.errors

"""The dashboard in a real browser against a real service: create a subject, upload a UE-ADL
reach with its static trial through the page, launch a short model comparison from the page,
follow it to 100 % and check the Fig. 7/8/9/10 views draw one trace per model and condition, with
no console error.  Screenshots of every view go to test-artifacts/screenshots/; with
REACHLAB_DOCS_SHOTS=1 those of the documentation's dashboard tour (``DOCS_SHOTS``) are also
written, at the viewport's size, to docs/img/dashboard/ (the site's Getting started page)."""

from __future__ import annotations

import csv
import json
import os
import time
from pathlib import Path

import pytest

from tests.processes import wait_for

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "screenshots"
DOCS_IMG = Path(__file__).resolve().parents[2] / "docs" / "img" / "dashboard"
# the views the documentation's tour shows (docs/getting-started.md)
DOCS_SHOTS = {
    "01-subjects", "02-trials", "03-trial", "03b-launch-study", "04-jobs",
    "05-compare-fig7-paths", "08-compare-fig9", "12-ioc-result", "13-study", "11-ioc-running",
}  # fmt: skip

pytestmark = [pytest.mark.browser, pytest.mark.service, pytest.mark.slow]

MODELS = ["angle_acceleration", "hand_jerk"]
MODEL_ORDER = [
    "hand_jerk", "angle_jerk", "angle_acceleration", "torque_change", "torque", "geodesic",
    "energy", "effort", "hybrid",
]  # fmt: skip  # two cheap smooth costs keep the job short
NODES = 20
BAR_COST_MODELS = ["angle_acceleration"]
PARAMS = {
    "simulate": "SimulateParams",
    "ioc": "IocParams",
    "compare": "CompareParams",
    "study": "StudyParams",
}
IOC_COSTS = [  # every cost but C8 effort
    "hand_jerk", "angle_jerk", "angle_acceleration", "torque_change", "torque", "geodesic",
    "energy",
]  # fmt: skip


def shot(pg, name: str) -> None:
    pg.wait_for_timeout(300)  # let Plotly finish its transitions
    pg.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=True)
    if name in DOCS_SHOTS and os.environ.get("REACHLAB_DOCS_SHOTS") == "1":
        DOCS_IMG.mkdir(parents=True, exist_ok=True)
        pg.screenshot(path=str(DOCS_IMG / f"{name}.png"))  # the viewport: a page's top


def traces(pg, selector: str) -> int:
    pg.wait_for_selector(f"{selector}.js-plotly-plot")
    return pg.evaluate(f"document.querySelector('{selector}').data.length")


def goto(pg, hash_: str) -> None:
    pg.goto(f"/{hash_}")
    pg.wait_for_function("h => document.getElementById('main').dataset.rendered === h", arg=hash_)


def adl001(shared_data) -> dict[str, str]:
    with open(shared_data / "ue_adl" / "subjects.csv", newline="") as f:
        return next(r for r in csv.DictReader(f) if r["participant"] == "ADL001")


def test_dashboard_end_to_end(page, service, shared_data, tmp_path):
    pg, console = page
    api = service.client()
    info = adl001(shared_data)
    adl = shared_data / "ue_adl" / "ADL001"

    # --- subjects: create one through the form, with its attributes as JSON
    goto(pg, "#/subjects")
    pg.fill("#subject-form [name=name]", "ADL001")
    pg.fill("#subject-form [name=mass]", info["mass_kg"])
    pg.fill("#subject-form [name=height]", info["height_m"])
    before = api.get("/subjects").json()["total"]
    for bad, said in (("{sex: F", "not valid JSON"), ('["F", 23]', "must be a JSON object")):
        pg.fill("#subject-attributes", bad)  # refused before anything is sent
        pg.click("#subject-form button[type=submit]")
        assert said in pg.inner_text("#subject-msg")
    assert api.get("/subjects").json()["total"] == before
    attributes = {"sex": info["sex"], "age_years": float(info["age_years"]), "group": "control"}
    pg.fill("#subject-attributes", json.dumps(attributes))
    pg.click("#subject-form button[type=submit]")
    pg.wait_for_selector(".notice >> text=Created subject ADL001")
    subjects = api.get("/subjects").json()["items"]
    (subject,) = [s for s in subjects if s["name"] == "ADL001"]
    assert subject["mass"] == pytest.approx(float(info["mass_kg"]))
    assert subject["attributes"] == attributes
    assert pg.locator("table.data tbody tr").count() == len(subjects)
    row = pg.locator("table.data tbody tr", has_text="ADL001").first.inner_text()
    assert "group: control" in row and f"sex: {info['sex']}" in row, row
    shot(pg, "01-subjects")

    # --- trials: a bad file dropped on the drop zone gives the API's problem detail
    goto(pg, f"#/trials?subject_id={subject['id']}")
    console.allowed.append("status of 4")  # chromium logs the provoked 4xx answer
    pg.evaluate(
        """() => {
        const dt = new DataTransfer();
        dt.items.add(new File(["Trajectories\\n100\\nnot,a,vicon,file\\n"], "broken.csv"));
        const dz = document.getElementById('dropzone');
        dz.dispatchEvent(new DragEvent('drop', {dataTransfer: dt, bubbles: true}));
    }"""
    )
    # no task said: refused before anything is sent (a job would otherwise guess a bar)
    pg.click("#upload-button")
    assert "Say the task" in pg.inner_text("#upload-msg")
    pg.select_option("#upload-task", "point")  # UE-ADL: the fingertip touches a target
    pg.click("#upload-button")
    err = pg.wait_for_selector(".upload-error")
    text = err.inner_text()
    assert "broken.csv" in text and "✗" in text, text
    assert api.get("/trials", params={"subject_id": subject["id"]}).json()["total"] == 0

    # a marker map that is not JSON is refused before anything is sent
    pg.click("#upload summary")
    pg.fill("#upload-marker-map", "{shoulder: RSHO")
    pg.click("#upload-button")
    assert "Marker map is not valid JSON" in pg.inner_text("#upload-msg")
    shot(pg, "02a-upload-errors")

    # --- the real reach with its static trial, labelled with a condition
    pg.reload()
    pg.wait_for_selector("#upload-files", state="attached")
    # two reaches at once, one static trial for both
    pg.set_input_files("#upload-files", [str(adl / "ADL001FR1.csv"), str(adl / "ADL001FR2.csv")])
    pg.set_input_files("#upload-static", str(adl / "ADL001_static.csv"))
    pg.fill("#upload-condition", "FR")
    pg.select_option("#upload-task", "point")
    pg.click("#upload-button")
    pg.wait_for_selector("#upload-msg >> text=2 of 2 file(s) uploaded", timeout=60_000)
    links = pg.locator(".uploaded-link").all_inner_texts()
    assert len(links) == 2
    trial_id = int(links[0].split()[-1])
    stored = api.get(f"/trials/{trial_id}").json()
    assert stored["condition"] == "FR" and stored["static_filename"] == "ADL001_static.csv"
    pg.wait_for_selector(f"table.data a[href='#/trials/{trial_id}']")
    assert api.get("/trials", params={"subject_id": subject["id"]}).json()["total"] == 2
    shot(pg, "02-trials")

    # --- the trial view: stick figure, path, speed, angles, parameter table
    goto(pg, f"#/trials/{trial_id}")
    assert traces(pg, "#fig-stick") >= 3
    assert traces(pg, "#fig-speed") >= 1
    assert traces(pg, "#fig-angles") == 2
    trajectory = stored["analysis"]["trajectory"]
    n = len(trajectory["t"])
    pg.fill("#time-slider", str(n // 2))
    pg.dispatch_event("#time-slider", "input")
    arm = pg.evaluate("document.querySelector('#fig-stick').data[2]")
    hand = trajectory["hand"][n // 2]
    assert arm["x"][2] == pytest.approx(hand[0]) and arm["y"][2] == pytest.approx(hand[1])
    pg.click("#play")  # the animation moves the slider on from the middle
    pg.wait_for_function(
        "k => Number(document.getElementById('time-slider').value) !== k", arg=n // 2
    )
    pg.click("#play")  # pause
    md = stored["features"]["md"]
    assert pg.locator("td.num", has_text=f"{md:.3f}").count() >= 1
    shot(pg, "03-trial")

    # --- the launch forms are the API's contract: every parameter of each kind once, the enums
    # as the choices and the defaults preselected
    schema = api.get("/openapi.json").json()["components"]["schemas"]
    for kind, name in PARAMS.items():
        goto(pg, f"#/jobs?launch={kind}")
        pg.wait_for_selector(f"#form-{kind}")
        props = schema[name]["properties"]
        shown = pg.eval_on_selector_all(
            f"#form-{kind} [data-param]", "els => els.map(e => e.dataset.param)"
        )
        # (the one-line inputs first, then the fieldsets of ticks)
        assert sorted(shown) == sorted(props) and len(set(shown)) == len(shown), kind
        for param, prop in props.items():
            if "enum" in prop:  # a select, the default chosen (a null one: the empty option)
                sel = f"#form-{kind} [data-param={param}] select"
                options = pg.eval_on_selector_all(f"{sel} option", "os => os.map(o => o.value)")
                empty = [""] if prop.get("default") is None else []
                assert options == empty + prop["enum"], (kind, param, options)
                assert pg.input_value(sel) == (prop.get("default") or "")
            items = next((s["items"] for s in [prop, *prop.get("anyOf", [])] if "items" in s), {})
            if "enum" in items:  # ticks, the default ticked
                boxes = f"#form-{kind} [data-param={param}] input"
                values = pg.eval_on_selector_all(boxes, "bs => bs.map(b => b.value)")
                ticked = pg.eval_on_selector_all(
                    boxes, "bs => bs.filter(b => b.checked).map(b => b.value)"
                )
                assert values == items["enum"] and ticked == (prop.get("default") or [])
    shot(pg, "03b-launch-study")  # the last one shown

    # --- launch a short comparison from the jobs page
    goto(pg, "#/jobs?launch=compare")
    pg.select_option("#compare-subject", str(subject["id"]))
    for box in pg.query_selector_all("#form-compare input[name=models]"):
        box.set_checked(box.get_attribute("value") in MODELS)
    pg.fill("#compare-nodes", str(NODES))
    # UE-ADL reaches end on a table target: the point-to-point variant (Text S2 §3)
    pg.select_option("#form-compare [data-param=target] select", "point")
    # Fig. 7's cost along the bar for one model, the bar sampled every 6 cm
    for box in pg.query_selector_all("#form-compare input[name=bar_cost_models]"):
        box.set_checked(box.get_attribute("value") in BAR_COST_MODELS)
    pg.fill("#compare-bar-step", "0.06")
    pg.click("#launch-button")
    pg.wait_for_selector("#launched-link")
    href = pg.get_attribute("#launched-link", "href")
    job_id = int(href.rsplit("/", 1)[-1])
    pg.wait_for_selector(f"#jobs-table a[href='#/jobs/{job_id}']")
    shot(pg, "04-jobs")

    # --- follow it to 100 %
    goto(pg, f"#/jobs/{job_id}")
    fractions = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        f = float(pg.get_attribute("#job-progress", "data-fraction") or 0)
        fractions.append(f)
        if pg.locator("#job-result[data-ready='1']").count():
            break
        status = api.get(f"/jobs/{job_id}").json()["status"]
        assert status in ("queued", "running", "succeeded"), api.get(f"/jobs/{job_id}").json()
        pg.wait_for_timeout(500)
    job = api.get(f"/jobs/{job_id}").json()
    assert job["status"] == "succeeded", job
    assert pg.inner_text("#job-progress .pct").strip() == "100 %"
    assert fractions == sorted(fractions)  # the bar never goes back

    result = api.get(f"/jobs/{job_id}/result").json()
    payload = next(i["payload"] for i in result["items"] if "predicted" in i["payload"])
    models, conds = payload["models"], payload["conditions"]
    assert sorted(models) == sorted(MODELS) and conds == ["FR"]
    m, c = len(models), len(conds)

    # Fig. 7 paths: per model panel, measured + predicted per condition (no bar: point target)
    assert payload["target"] == "point"
    goto(pg, f"#/jobs/{job_id}?view=paths")
    assert traces(pg, "#fig7-paths") == m * 2 * c
    # the predicted hand path drawn is the API's, sample for sample
    drawn = pg.evaluate("document.querySelector('#fig7-paths').data[1].x")
    first = payload["predicted"][sorted(models, key=MODEL_ORDER.index)[0]][conds[0]]["hand"]
    assert drawn == pytest.approx([p[0] for p in first])
    shot(pg, "05-compare-fig7-paths")
    # Fig. 7 cost along the bar: a line and its near-optimal points per model and condition
    goto(pg, f"#/jobs/{job_id}?view=bar")
    bar = payload["bar_costs"]
    assert sorted(bar) == BAR_COST_MODELS
    assert traces(pg, "#fig7-bar") == 2 * len(bar) * c
    costs = bar[BAR_COST_MODELS[0]][conds[0]]
    near = pg.evaluate("document.querySelector('#fig7-bar').data[1].y")
    # the near-optimal points drawn are those within 10 % of the minimum cost
    c_min = min(v for v in costs["cost"] if v is not None)
    assert near == pytest.approx(
        [
            y
            for y, v in zip(costs["y"], costs["cost"], strict=True)
            if v is not None and v <= 1.1 * c_min
        ]
    )
    shot(pg, "06-compare-fig7-bar")
    # Fig. 8: one bar series per condition and the mean
    goto(pg, f"#/jobs/{job_id}?view=dpaths")
    assert traces(pg, "#fig8-dpaths") == c + 1
    shot(pg, "07-compare-fig8")
    # the figure's data as CSV and the figure as SVG, from its card's buttons
    card = pg.locator("section.figure", has=pg.locator("#fig8-dpaths"))
    with pg.expect_download() as dl:
        card.locator("button", has_text="CSV").click()
    rows = list(csv.reader(dl.value.path().read_text().splitlines()))
    assert rows[0][0] == "model" and len(rows) == 1 + m
    by_model = {r[0]: r for r in rows[1:]}
    for model in models:
        area = payload["delta_paths"][model][conds[0]]
        assert float(by_model[model][1]) == pytest.approx(area * 1e4)  # m² -> cm²
    with pg.expect_download() as dl:
        card.locator("button", has_text="SVG").click()
    assert dl.value.suggested_filename.endswith(".svg")
    assert dl.value.path().read_text().lstrip().startswith("<svg")
    # Fig. 9: four panels, measured and every model
    goto(pg, f"#/jobs/{job_id}?view=params")
    assert traces(pg, "#fig9-params") == 4 * (m + 1)
    # panel order RP, MV, sIPC, r²; each opens with the measured values
    fig9 = pg.evaluate("document.querySelector('#fig9-params').data")
    measured = [t for t in fig9 if t["name"] == "measured"]
    for trace, key in zip(measured, ["rp", "mv_deg", "sipc", "joint_coupling_r2"], strict=True):
        assert trace["y"] == pytest.approx(
            [payload["measured"][k]["parameters"][key] for k in conds]
        )
        # ±1 sd bars: the spread over the condition's trials, as the result states it
        sd = [payload["measured"][k]["parameters_sd"][key] or 0.0 for k in conds]
        assert trace["error_y"]["array"] == pytest.approx(sd)
    assert any(t["error_y"]["array"][0] > 0 for t in measured)  # two different trials
    shot(pg, "08-compare-fig9")
    # Fig. 10: θ1, θ2, speed per condition, each a ±1 sd band (3 traces) and the model
    goto(pg, f"#/jobs/{job_id}?view=profiles&model={MODELS[0]}")
    assert traces(pg, "#fig10-profiles") == 3 * 4 * c
    shot(pg, "09-compare-fig10")

    # --- delete one of the two trials from the table (after the confirm dialog)
    goto(pg, f"#/trials?subject_id={subject['id']}")
    pg.once("dialog", lambda d: d.accept())
    pg.locator("table.data tbody tr", has_text="ADL001FR2.csv").locator("button").click()
    pg.wait_for_function(
        "() => !document.querySelector('table.data')?.textContent.includes('ADL001FR2.csv')"
    )
    left = api.get("/trials", params={"subject_id": subject["id"]}).json()["items"]
    assert [t["filename"] for t in left] == ["ADL001FR1.csv"]

    # --- across subjects (no study yet: assembled, or the notice)
    goto(pg, "#/study")
    pg.wait_for_selector("#study-body")
    shot(pg, "10-study")

    assert console.unexpected() == [], console.errors


def subject_with_trials(api, shared_data) -> dict:
    """ADL001 with two labelled reaches: the one the first test made, or a new one via the API."""
    for s in api.get("/subjects").json()["items"]:
        if (
            s["name"] == "ADL001"
            and api.get("/trials", params={"subject_id": s["id"]}).json()["total"]
        ):
            return s
    info = adl001(shared_data)
    s = api.post(
        "/subjects",
        json={"name": "ADL001", "mass": float(info["mass_kg"]), "height": float(info["height_m"])},
    ).json()
    adl = shared_data / "ue_adl" / "ADL001"
    for name in ("ADL001FR1.csv", "ADL001FR2.csv"):
        with open(adl / name, "rb") as f, open(adl / "ADL001_static.csv", "rb") as st:
            r = api.post(
                "/trials",
                data={"subject_id": s["id"], "condition": "FR"},
                files={"file": (name, f), "static": ("ADL001_static.csv", st)},
            )
        assert r.status_code == 201, r.text
    return s


def launch(
    pg, kind: str, subject_id: int, fields: dict[str, str], costs: list[str] | None = None
) -> int:
    goto(pg, f"#/jobs?launch={kind}")
    pg.select_option(f"#{kind}-subject", str(subject_id))
    if costs is not None:  # tick only these costs of the search
        for box in pg.query_selector_all(f"#form-{kind} [data-param=costs] input"):
            box.set_checked(box.get_attribute("value") in costs)
    for name, value in fields.items():
        sel = f"#form-{kind} [data-param={name}] select, #form-{kind} [data-param={name}] input"
        if pg.locator(f"#form-{kind} [data-param={name}] select").count():
            pg.select_option(sel, value)
        else:
            pg.fill(sel, value)
    pg.click("#launch-button")
    pg.wait_for_selector("#launched-link")
    return int(pg.get_attribute("#launched-link", "href").rsplit("/", 1)[-1])


def test_ioc_from_the_page(page, service, shared_data):
    pg, console = page
    api = service.client()
    subject = subject_with_trials(api, shared_data)
    trials = api.get("/trials", params={"subject_id": subject["id"]}).json()["items"]
    conditions = sorted({t["condition"] for t in trials if t["condition"]})

    # a simulation from the form: one model from P1 and from P2 to the bar (checked below,
    # the jobs share the two worker processes)
    goto(pg, "#/jobs?launch=simulate")
    pg.select_option("#simulate-subject", str(subject["id"]))
    for name, wanted in (("models", MODELS[:1]), ("conditions", ["P1", "P2"])):
        for box in pg.query_selector_all(f"#form-simulate [data-param={name}] input"):
            box.set_checked(box.get_attribute("value") in wanted)
    pg.fill("#form-simulate [data-param=nodes] input", str(NODES))
    pg.click("#launch-button")
    pg.wait_for_selector("#launched-link")
    sim_id = int(pg.get_attribute("#launched-link", "href").rsplit("/", 1)[-1])

    # a small study (fast IOC + two models, this subject only) runs meanwhile on the other
    # worker process; the subject is given a known generating mix, so the study checks its
    # recovery
    patched = api.patch(
        f"/subjects/{subject['id']}",
        json={
            "attributes": {
                "generating_mix": {"weights": {"angle_acceleration": 0.1, "energy": 1.0}}
            }
        },
    )
    assert patched.status_code == 200, patched.text
    goto(pg, "#/jobs?launch=study")
    pg.check(f"#form-study [data-param=subject_ids] input[value='{subject['id']}']")
    pg.select_option("#form-study [data-param=ioc_method] select", "fast")
    pg.select_option("#form-study [data-param=target] select", "point")
    pg.fill("#form-study [data-param=max_evaluations] input", "6")
    for box in pg.query_selector_all("#form-study [data-param=models] input"):
        box.set_checked(box.get_attribute("value") in MODELS)
    pg.click("#launch-button")
    pg.wait_for_selector("#launched-link")
    study_id = int(pg.get_attribute("#launched-link", "href").rsplit("/", 1)[-1])

    # a short one to completion: Fig. 5A/5B/5C and Φ per outer iteration
    # seven costs beside the fixed one: the costs left out carry no weight
    job_id = launch(
        pg, "ioc", subject["id"], {"method": "bilevel", "max_evaluations": "20"}, costs=IOC_COSTS
    )
    goto(pg, f"#/jobs/{job_id}")
    pg.wait_for_selector("#job-result[data-ready='1']", timeout=120_000)
    job = api.get(f"/jobs/{job_id}").json()
    assert job["status"] == "succeeded", job
    result = next(i["payload"] for i in api.get(f"/jobs/{job_id}/result").json()["items"])
    n_fit = len(result["fitted"])
    assert sorted(result["fitted"]) == conditions
    assert traces(pg, "#fig-weights") == 1
    assert traces(pg, "#fig-contributions") == 8  # one stacked series per cost
    # every measured trial of each condition, plus the fitted path
    n_measured = sum(1 for t in trials if t["condition"] in result["fitted"])
    assert traces(pg, "#fig-fit") == n_measured + n_fit
    phi_plot = pg.evaluate("document.querySelector('#fig-phi').data[0].y")
    assert phi_plot == pytest.approx([h["phi"] for h in result["history"]])
    weights = pg.evaluate("document.querySelector('#fig-weights').data[0].y")
    assert sum(weights) == pytest.approx(1.0)
    # the costs left out of the search carry no weight, in the API and on the chart
    for name, w in zip(MODEL_ORDER[:8], weights, strict=True):
        assert w == pytest.approx(result["weights_normalised"][name])
        if name not in IOC_COSTS:
            assert w == 0
    shot(pg, "12-ioc-result")

    # the study's across-subjects view: Fig. 6B, Table 3, Table 2, Figs. 8-9 over subjects
    wait_for(
        lambda: api.get(f"/jobs/{study_id}").json()["status"] not in ("queued", "running"),
        120,
        "the study job to finish",
        every=1,
    )
    assert api.get(f"/jobs/{study_id}").json()["status"] == "succeeded"
    agg = next(
        i["payload"]
        for i in api.get(f"/jobs/{study_id}/result").json()["items"]
        if "table2" in i["payload"]
    )
    goto(pg, f"#/study?job={study_id}")
    assert traces(pg, "#fig6b-contributions") == 8
    drawn = pg.evaluate("document.querySelector('#table3-errors').data[0].y")
    assert drawn == pytest.approx([agg["table3_error_cm"][s] for s in agg["subjects"]])
    assert pg.locator("#table2 tbody tr").count() == len(agg["table2"])
    assert traces(pg, "#fig8-study") == 1
    # recovery of the generating mix: one row, Φ of the fit and of the true mix as the result's
    rec = agg["recovery"]["per_subject"][subject["name"]]
    row = pg.locator("#study-recovery tbody tr")
    assert row.count() == 1
    cells = row.first.locator("td").all_inner_texts()
    assert float(cells[3]) == pytest.approx(rec["phi_fitted"], rel=1e-3, abs=1e-6)
    assert float(cells[4]) == pytest.approx(rec["phi_true"], rel=1e-3, abs=1e-6)
    assert "cannot tell the two mixes apart" in pg.inner_text("#study-recovery")
    # the server's report, linked from the view
    with pg.expect_download() as dl:
        pg.click("#study-report a[href$='table3.csv']")
    table3 = list(csv.DictReader(dl.value.path().read_text().splitlines()))
    assert [float(r["error_cm"]) for r in table3] == pytest.approx(drawn)
    shot(pg, "13-study")
    goto(pg, f"#/jobs/{study_id}?subject={subject['name']}&part=compare&view=params")
    assert traces(pg, "#fig9-params") == 4 * (len(MODELS) + 1)

    goto(pg, f"#/jobs/{sim_id}")
    pg.wait_for_selector("#job-result[data-ready='1']", timeout=90_000)
    sims = api.get(f"/jobs/{sim_id}/result").json()["items"]
    assert sorted(i["condition"] for i in sims) == ["P1", "P2"]
    assert traces(pg, "#fig-sim-paths") == 2 + 1  # two movements and the bar
    assert traces(pg, "#fig-sim-contrib") == 8
    end = pg.evaluate("document.querySelector('#fig-sim-paths').data[0].x.at(-1)")
    bar_x = pg.evaluate("document.querySelector('#fig-sim-paths').data[2].x[0]")
    assert end == pytest.approx(bar_x, abs=1e-3)  # the movement ends on the bar it draws
    shot(pg, "10a-simulate")

    # last, a full bi-level IOC: its page shows the outer iteration and Φ while it runs;
    # cancel it (the worker stops it at its next check; teardown ends the worker anyway)
    job_id = launch(pg, "ioc", subject["id"], {"method": "bilevel"})
    goto(pg, f"#/jobs/{job_id}")
    pg.wait_for_function(
        "() => /outer iteration [1-9]\\d*.*Φ = /.test("
        "document.getElementById('job-progress-text')?.textContent || '')",
        timeout=90_000,
    )
    assert pg.locator(".badge.s-running").count() == 1
    shot(pg, "11-ioc-running")
    pg.click("#cancel-job")
    pg.wait_for_selector(".badge.s-cancelled")
    assert api.get(f"/jobs/{job_id}").json()["status"] == "cancelled"

    assert console.unexpected() == [], console.errors

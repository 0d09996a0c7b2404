"""How sure are we, on the dashboard: an ioc job launched from the form with a bootstrap and the
cross-validation; its page draws the interval bars from the API's numbers (read back from
Plotly's data) and the cross-validation table (read from the DOM)."""

from __future__ import annotations

import pytest

from tests.browser.test_dashboard import goto, shot
from tests.processes import wait_for
from tests.tiny_subject import tiny_study, upload_tiny

pytestmark = [pytest.mark.browser, pytest.mark.service, pytest.mark.slow]

COSTS = ["angle_acceleration", "energy"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return tiny_study(tmp_path_factory.mktemp("tiny-study"))


def test_interval_bars_and_cross_validation_table(page, service, tiny) -> None:
    pg, console = page
    api = service.client()
    subject = {"id": upload_tiny(api, tiny, "tiny-assess")}

    # --- the form: the new parameters are inputs of the ioc form, sent with their types
    goto(pg, "#/jobs?launch=ioc")
    pg.select_option("#ioc-subject", str(subject["id"]))
    for box in pg.query_selector_all("#form-ioc [data-param=costs] input"):
        box.set_checked(box.get_attribute("value") in COSTS)
    pg.select_option("#form-ioc [data-param=method] select", "fast")
    pg.fill("#form-ioc [data-param=nodes] input", "10")
    pg.fill("#form-ioc [data-param=bootstrap] input", "3")
    pg.fill("#form-ioc [data-param=seed] input", "5")
    pg.fill("#form-ioc [data-param=bias] input", "2")
    assert not pg.is_checked("#ioc-profile") and not pg.is_checked("#ioc-cross-validate")
    pg.check("#ioc-cross-validate")
    pg.check("#ioc-profile")
    pg.click("#launch-button")
    pg.wait_for_selector("#launched-link")
    job_id = int(pg.get_attribute("#launched-link", "href").rsplit("/", 1)[-1])
    job = api.get(f"/jobs/{job_id}").json()
    assert job["params"]["bootstrap"] == 3 and job["params"]["cross_validate"] is True
    assert job["params"]["profile"] is True and job["params"]["bias"] == 2
    assert job["parts_total"] == 8  # the fit, 3 resamples, the folds, 2 simulations, the assessment

    def finished() -> bool:
        return api.get(f"/jobs/{job_id}").json()["status"] not in ("queued", "running")

    wait_for(finished, 240, f"job {job_id}", every=0.5)
    assert api.get(f"/jobs/{job_id}").json()["status"] == "succeeded"
    items = api.get(f"/jobs/{job_id}/result").json()["items"]
    out = next(i["payload"] for i in items if i["part"] == "ioc/assessment")
    unc = out["uncertainty"]["contributions"]

    # --- the interval bars: median marker, error bars to the API's low / high (in %)
    goto(pg, f"#/jobs/{job_id}")
    pg.wait_for_selector("#fig-contribution-intervals.js-plotly-plot")
    drawn, ranges = (
        pg.evaluate(
            """(name) => {
          const gd = document.getElementById('fig-contribution-intervals');
          const t = gd.data.find((d) => d.name.startsWith(name));
          return { y: t.y, plus: t.error_y.array, minus: t.error_y.arrayminus,
                   ticks: gd.layout.xaxis.ticktext };
        }""",
            name,
        )
        for name in ("bootstrap", "identifiability")
    )
    corrected = pg.evaluate(
        """() => {
      const t = document.getElementById('fig-contribution-intervals').data
        .find((d) => d.name.startsWith('corrected'));
      return t && { y: t.y, plus: t.error_y.array, minus: t.error_y.arrayminus };
    }"""
    )
    costs = [c for c in out["weights"]]  # the API's cost order, the chart's too
    assert len(drawn["ticks"]) == len(costs)
    for i, cost in enumerate(costs):
        iv = unc[cost]
        assert drawn["y"][i] == pytest.approx(100 * iv["median"], abs=1e-9)
        assert drawn["y"][i] + drawn["plus"][i] == pytest.approx(100 * iv["high"], abs=1e-9)
        assert drawn["y"][i] - drawn["minus"][i] == pytest.approx(100 * iv["low"], abs=1e-9)
    assert unc["energy"]["high"] > unc["energy"]["low"]  # a real interval is drawn
    # beside them, the same interval corrected for the fit's bias, as the API's bias check has it
    bias = out["bias"]
    assert bias["used"] == 2 and corrected is not None
    for i, cost in enumerate(costs):
        iv = bias["intervals"][cost]
        assert corrected["y"][i] == pytest.approx(100 * iv["estimate"], abs=1e-9)
        assert corrected["y"][i] + corrected["plus"][i] == pytest.approx(100 * iv["high"], abs=1e-9)
        assert corrected["y"][i] - corrected["minus"][i] == pytest.approx(100 * iv["low"], abs=1e-9)
    # beside them, the identifiability ranges: min-max over the mixes within the Φ floor
    ident = out["identifiability"]
    for i, cost in enumerate(costs):
        assert ranges["y"][i] + ranges["plus"][i] == pytest.approx(100 * ident[cost]["max"])
        assert ranges["y"][i] - ranges["minus"][i] == pytest.approx(100 * ident[cost]["min"])
    assert pg.locator("#identifiability table tr:has(td)").count() == len(COSTS)
    # the caption names the two things apart and says what the floor is, as the API reports it
    caption = pg.evaluate(
        "document.getElementById('fig-contribution-intervals').closest('figure, section, div')"
        ".parentElement.querySelector('.caption').textContent"
    )
    assert "90 % confidence interval" in caption
    assert "identifiability range, not a confidence interval" in caption
    assert "processing" not in caption  # predictions are measured as recordings: no such gap
    assert "estimated from 2 of 2 recordings simulated at the fit" in caption
    # refits stopped at their cap are said, as the API counts them (none when all converged)
    unfinished = out["uncertainty"]["not_converged"]
    assert (f"{unfinished} refits did not converge" in caption) == (unfinished > 0)
    noise = float(caption.split("noise ")[1].split()[0])
    assert noise == pytest.approx(1000 * ident["phi_floor_noise"], abs=5e-3)  # mm, 2 decimals
    if ident.get("noise_per_mix") and ident["phi_threshold_max"] > ident["phi_threshold"]:
        # mixes far from the optimum carry their own, larger noise term: the caption says so
        largest = float(caption.split("accepted mix ")[1].split()[0])
        expected = 1000 * (ident["phi_threshold_max"] - ident["phi_optimum"])
        assert largest == pytest.approx(expected, abs=5e-3)

    # --- the cross-validation table: one row per left-out posture, the API's Φ1
    cv = out["cross_validation"]
    rows = pg.eval_on_selector_all(
        "#cross-validation table tbody tr, #cross-validation table tr:has(td)",
        "trs => trs.map(tr => [...tr.querySelectorAll('td')].map(td => td.textContent))",
    )
    rows = [r for r in rows if r]
    assert sorted(r[0] for r in rows) == sorted(cv)
    for r in rows:
        assert float(r[1]) == pytest.approx(cv[r[0]]["phi"], abs=6e-5)  # shown to 4 decimals
    traces = pg.evaluate("document.getElementById('fig-cross-validation').data.length")
    assert traces == 1 + len(cv[rows[0][0]]["single_cost_phi"])
    shot(pg, "20-ioc-assessment")
    assert not console.unexpected(), console.errors


def test_study_intervals_and_a_subjects_assessment(page) -> None:
    # the study view's pieces on a constructed aggregate and result: no job needed
    pg, console = page
    goto(pg, "#/jobs")
    drawn = pg.evaluate(
        """async () => {
          const m = await import('/static/views/assessment.js');
          // the costs' names and order come from GET /conventions, asked once per page
          await (await import('/static/conventions.js')).conventions();
          const div = document.createElement('div');
          document.getElementById('main').append(div);
          const iv = (lo, med, hi) => ({ low: lo, median: med, high: hi });
          const zero = iv(0, 0, 0);
          const costs = ['hand_jerk', 'angle_jerk', 'angle_acceleration', 'torque_change',
                         'torque', 'geodesic', 'energy', 'effort'];
          const row = (e) => Object.fromEntries(costs.map((c) => [c, c === 'energy' ? e : zero]));
          m.drawStudyIntervals(div, { contribution_intervals: {
            A: row(iv(0.5, 0.6, 0.7)), B: row(iv(0.2, 0.25, 0.4)) } });
          const gd = div.querySelector('.plot');
          await gd.drawn;  // figures are drawn in turn, after Plotly has loaded
          const t = gd.data;
          const merged = m.withAssessments({ items: [
            { part: 'subject/3', payload: { ioc: { weights: {} }, compare: {} } },
            { part: 'subject/3/assessment', payload: { uncertainty: { level: 0.9 } } },
            { part: 'subject/3/bootstrap/0', payload: { index: 0 } },
          ] });
          return { id: gd.id, n: t.length, name: t[0].name, x: t[0].x, y: t[0].y,
                   plus: t[0].error_y.array, minus: t[0].error_y.arrayminus,
                   merged: merged.items[0].payload.ioc.uncertainty };
        }"""
    )
    # only costs with a share are drawn; each subject's median and interval in %
    assert drawn["id"] == "fig6b-intervals" and drawn["n"] == 1 and drawn["name"] == "C7 energy"
    assert drawn["x"] == ["A", "B"]
    lows = [y - m for y, m in zip(drawn["y"], drawn["minus"], strict=True)]
    highs = [y + p for y, p in zip(drawn["y"], drawn["plus"], strict=True)]
    assert drawn["y"] == pytest.approx([60, 25]) and lows == pytest.approx([50, 20])
    assert highs == pytest.approx([70, 40])
    assert drawn["merged"] == {"level": 0.9}  # a subject's assessment goes with its IOC
    assert not console.unexpected(), console.errors

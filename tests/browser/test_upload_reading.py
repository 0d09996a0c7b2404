"""The upload form's reading fields in a real browser: the vertical axis and the arm reach the
API (stored on the trial), the trial view says which axis and arm were used, and a file the
subject already has is refused with the API's 409 until "store again" is ticked."""

from __future__ import annotations

import csv

import pytest

from tests.browser.test_dashboard import goto, shot

pytestmark = [pytest.mark.browser, pytest.mark.service, pytest.mark.slow]


def _options(pg, selector: str) -> list[str]:
    return pg.eval_on_selector_all(f"{selector} option", "os => os.map(o => o.value)")


def test_upload_form_sends_up_and_arm(page, service, shared_data):
    pg, console = page
    api = service.client()
    with open(shared_data / "ue_adl" / "subjects.csv", newline="") as f:
        info = next(r for r in csv.DictReader(f) if r["participant"] == "ADL001")
    subject = api.post(
        "/subjects",
        json={"name": "ADL001-reading", "mass": float(info["mass_kg"]),
              "height": float(info["height_m"])},
    ).json()  # fmt: skip
    adl = shared_data / "ue_adl" / "ADL001"
    trial_file, static = adl / "ADL001FR3.csv", adl / "ADL001_static.csv"

    goto(pg, f"#/trials?subject_id={subject['id']}")
    pg.wait_for_selector("#upload-files", state="attached")
    assert _options(pg, "#upload-up") == ["", "x", "y", "z", "-x", "-y", "-z"]
    assert _options(pg, "#upload-arm") == ["", "left", "right"]
    pg.set_input_files("#upload-files", str(trial_file))
    pg.set_input_files("#upload-static", str(static))
    pg.select_option("#upload-up", "z")
    pg.select_option("#upload-task", "point")
    pg.click("#upload-button")
    pg.wait_for_selector("#upload-msg >> text=1 of 1 file(s) uploaded", timeout=60_000)
    trial_id = int(pg.locator(".uploaded-link").inner_text().split()[-1])
    stored = api.get(f"/trials/{trial_id}").json()
    assert (stored["up"], stored["arm"], stored["task"]) == ("z", None, "point")
    shot(pg, "20-upload-reading")

    # the same file again: the API's 409 names the trial it already is; ticked, it is stored
    console.allowed.append("status of 409")
    pg.set_input_files("#upload-files", str(trial_file))
    pg.click("#upload-button")
    err = pg.wait_for_selector(".upload-error").inner_text()
    assert f"trial {trial_id}" in err and "✗" in err, err
    assert api.get("/trials", params={"subject_id": subject["id"]}).json()["total"] == 1
    pg.check("#upload-allow-duplicate")
    pg.select_option("#upload-up", "")
    pg.click("#upload-button")
    pg.wait_for_selector("#upload-msg >> text=1 of 1 file(s) uploaded", timeout=60_000)
    trials = api.get("/trials", params={"subject_id": subject["id"]}).json()["items"]
    assert [t["up"] for t in trials] == ["z", None]

    # the trial view: the axis and the arm the analysis used (or, before the library says,
    # what was asked for)
    goto(pg, f"#/trials/{trial_id}")
    vertical = pg.inner_text("#trial-vertical")
    used = stored["analysis"].get("vertical") or {}
    assert vertical.startswith(used.get("axis", "z")) and "chosen at upload" in vertical, vertical
    arm = pg.inner_text("#trial-arm")
    side = (stored["analysis"].get("arm") or {}).get("side")
    assert arm.startswith(side) if side else arm == "auto (default)", arm
    default = trials[1]["id"]
    goto(pg, f"#/trials/{default}")
    shown = pg.inner_text("#trial-vertical")
    axis = (api.get(f"/trials/{default}").json()["analysis"].get("vertical") or {}).get("axis")
    assert shown.startswith(axis) if axis else shown == "the format's (default)", shown
    assert "chosen at upload" not in shown
    shot(pg, "21-trial-reading")
    assert console.unexpected() == [], console.errors

"""What a page may run: hostile subject names, notes, attributes and filenames shown by every
dashboard view and by a real study's HTML report run nothing (no script, no dialog, no
Content-Security-Policy violation, the figures still drawn); and the dashboard with API keys:
the key typed in once goes to an HttpOnly cookie no script can read, and the page's reads,
writes and links work with it."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.browser.conftest import Service, run_service
from tests.processes import create_key, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.service, pytest.mark.slow]


def payload(tag: str) -> str:
    """Markup that, if it ever ran, would leave its tag in window.__pwned and open a dialog."""
    js = f"(window.__pwned=window.__pwned||[]).push('{tag}');alert('{tag}')"
    return f'<img src=x onerror="{js}"></script><script>{js}</script>'


HOSTILE_NAME = "P<b>1</b>" + payload("name")
HOSTILE_NOTES = '"><svg onload="alert(1)">' + payload("notes")
HOSTILE_ATTRIBUTES = {"group": payload("attr-value"), "x<svg onload=alert(2)>": "k"}
HOSTILE_FILENAME = "<img src=x onerror=alert(3)>FR1.csv"  # no quote: httpx would escape it

# Runs before any page script (through the browser, not the page: no CSP applies to it).
WATCH = """
window.__csp = [];
document.addEventListener("securitypolicyviolation", (e) =>
  window.__csp.push(`${e.violatedDirective} ${e.blockedURI} ${e.sample}`));
"""


@pytest.fixture
def watched(page) -> Iterator[tuple[object, list[str]]]:
    pg, _console = page
    dialogs: list[str] = []

    def on_dialog(d) -> None:
        dialogs.append(d.message)
        d.dismiss()

    pg.on("dialog", on_dialog)
    # This page parses 4.8 MB of Plotly while a study runs: minutes on a loaded 2-core machine.
    pg.set_default_timeout(90_000)
    pg.add_init_script(WATCH)
    yield pg, dialogs


def nothing_ran(pg, dialogs: list[str], where: str) -> None:
    pg.wait_for_timeout(300)  # an onerror fires once the image load fails
    assert pg.evaluate("window.__pwned") is None, where
    assert dialogs == [], where
    assert pg.evaluate("window.__csp") == [], where


def goto(pg, hash_: str) -> None:
    pg.goto(f"/{hash_}")
    pg.wait_for_function("h => document.getElementById('main').dataset.rendered === h", arg=hash_)


def hostile_subject(api, shared_data: Path) -> tuple[dict, dict]:
    subject = api.post(
        "/subjects",
        json={
            "name": HOSTILE_NAME,
            "mass": 70.0,
            "height": 1.75,
            "notes": HOSTILE_NOTES,
            "attributes": HOSTILE_ATTRIBUTES,
        },
    )
    assert subject.status_code == 201, subject.text
    adl = shared_data / "ue_adl" / "ADL001"
    trial = api.post(
        "/trials",
        data={"subject_id": subject.json()["id"], "condition": "FR"},
        files={
            "file": (HOSTILE_FILENAME, (adl / "ADL001FR1.csv").read_bytes()),
            "static": ("ADL001_static.csv", (adl / "ADL001_static.csv").read_bytes()),
        },
    )
    assert trial.status_code == 201, trial.text
    return subject.json(), trial.json()


def test_hostile_values_run_nothing_on_the_dashboard_or_the_report(
    watched, service: Service, shared_data
) -> None:
    pg, dialogs = watched
    api = service.client()
    subject, trial = hostile_subject(api, shared_data)
    assert subject["name"] == HOSTILE_NAME and trial["filename"] == HOSTILE_FILENAME
    study = api.post(
        "/jobs",
        json={
            "kind": "study",
            "params": {
                "subject_ids": [subject["id"]],
                "ioc_method": "fast",
                "target": "point",
                "models": ["angle_acceleration"],
                "max_evaluations": 3,
            },
        },
    )
    assert study.status_code == 202, study.text
    study_id = study.json()["id"]

    for hash_ in ("#/subjects", f"#/trials?subject_id={subject['id']}", f"#/trials/{trial['id']}"):
        goto(pg, hash_)
        nothing_ran(pg, dialogs, hash_)
    main = pg.inner_text("#main")
    assert "onerror=" in main  # shown, as text
    goto(pg, "#/subjects")
    assert HOSTILE_NAME in pg.inner_text("#main")
    assert "<script>" in pg.inner_text("#main")  # the notes and the attribute, as text

    wait_for(
        lambda: api.get(f"/jobs/{study_id}").json()["status"] not in ("queued", "running"),
        240,
        "the study job to finish",
        every=1,
    )
    assert api.get(f"/jobs/{study_id}").json()["status"] == "succeeded"
    for hash_ in ("#/jobs", f"#/jobs/{study_id}", f"#/study?job={study_id}"):
        goto(pg, hash_)
        if "study" in hash_:
            pg.wait_for_selector("#study-body .js-plotly-plot")
        nothing_ran(pg, dialogs, hash_)

    # The report: its own policy (a nonce, a sandbox), escaped tables, the figures still drawn.
    response = pg.goto(f"/jobs/{study_id}/report.html")
    assert response is not None and response.status == 200
    policy = response.headers["content-security-policy"]
    assert (
        policy.startswith("sandbox allow-scripts")
        and "'unsafe-inline'" not in policy.split("script-src", 1)[1].split(";", 1)[0]
    )
    pg.wait_for_function("() => document.querySelectorAll('.js-plotly-plot').length === 3")
    nothing_ran(pg, dialogs, "report.html")
    assert pg.evaluate("document.querySelectorAll('img').length") == 0
    # shown as text wherever the report names the subject: Table 3, the contributions and,
    # when its capped IOC did not converge, the list of such runs
    text = pg.inner_text("body")
    capped = "IOC runs that did not converge" in text
    assert text.count(HOSTILE_NAME) == 2 + capped
    # The sandbox: the report runs without the dashboard's origin (no storage, no cookies).
    assert pg.evaluate("self.origin") == "null"


@pytest.fixture(scope="module")
def keyed_service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service]:
    """A second API (no worker) whose database has API keys."""
    with run_service(tmp_path_factory.mktemp("keyed"), worker=False) as svc:
        yield svc


def test_dashboard_sends_the_key_it_was_given(browser, keyed_service: Service, shared_data):
    url = keyed_service.env["REACHLAB_DATABASE_URL"]
    writer = create_key(url, "write", "lab")
    secret = writer["secret"]
    api = keyed_service.client()
    auth = {"Authorization": f"Bearer {secret}"}
    assert api.get("/subjects").status_code == 401
    adl = shared_data / "ue_adl" / "ADL001"
    subject = api.post(
        "/subjects", json={"name": "Keyed Participant", "mass": 70, "height": 1.7}, headers=auth
    ).json()
    raw = (adl / "ADL001FR1.csv").read_bytes()
    trial = api.post(
        "/trials",
        data={"subject_id": subject["id"], "condition": "FR"},
        files={
            "file": ("ADL001FR1.csv", raw),
            "static": ("s.csv", (adl / "ADL001_static.csv").read_bytes()),
        },
        headers=auth,
    ).json()

    ctx = browser.new_context(viewport={"width": 1400, "height": 900}, base_url=keyed_service.url)
    try:
        pg = ctx.new_page()
        pg.set_default_timeout(90_000)
        goto(pg, "#/subjects")
        assert "API key" in pg.inner_text("#main")  # the 401, with what to do about it
        # the button asks GET /session beside the view's requests: its answer may come later
        pg.wait_for_function(
            "() => document.getElementById('token-button').textContent === 'API key needed'"
        )

        pg.once("dialog", lambda d: d.accept(secret))
        pg.click("#token-button")
        pg.wait_for_function(
            "() => document.getElementById('token-button').textContent === 'API key: lab (write)'"
        )
        pg.wait_for_function(
            "() => document.getElementById('main').innerText.includes('Keyed Participant')"
        )
        # The key is nowhere a script could read it.
        assert secret not in pg.evaluate("JSON.stringify(localStorage) + document.cookie")
        # A write from the page's form (cookie + the client header).
        pg.fill("#subject-form input[name=name]", "Made From The Page")
        pg.fill("#subject-form input[name=mass]", "70")  # required, never pre-filled
        pg.fill("#subject-form input[name=height]", "1.76")
        pg.click("#subject-form button[type=submit]")
        pg.wait_for_selector("#subject-msg .notice")
        names = [s["name"] for s in api.get("/subjects", headers=auth).json()["items"]]
        assert "Made From The Page" in names
        # A plain link (the raw file) carries the cookie too.
        got = ctx.request.get(f"/trials/{trial['id']}/file")
        assert got.status == 200 and got.body() == raw
        assert api.get(f"/trials/{trial['id']}/file").status_code == 401
        # Forgetting the key (an empty answer) closes the session.
        pg.once("dialog", lambda d: d.accept(""))
        pg.click("#token-button")
        pg.wait_for_function(
            "() => document.getElementById('token-button').textContent === 'API key needed'"
        )
        assert ctx.request.get(f"/trials/{trial['id']}/file").status == 401
    finally:
        ctx.close()

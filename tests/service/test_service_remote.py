"""`reachlab remote` against a running service (uvicorn + a Celery worker on PostgreSQL/Redis),
as a researcher runs it: a subprocess with REACHLAB_URL / REACHLAB_API_KEY in its environment.
The tidy tables it fetches are checked against the wide JSON result and the costs' algebra."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.service.conftest import Server, poll_job, ue_adl_files, ue_adl_subject

pytestmark = [pytest.mark.service, pytest.mark.slow]
ROOT = Path(__file__).resolve().parents[2]


def remote(url: str, *args: str, key: str | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("REACHLAB_")}
    env.update({"REACHLAB_URL": url, "PYTHONPATH": str(ROOT)})
    if key is not None:
        env["REACHLAB_API_KEY"] = key
    return subprocess.run(
        [sys.executable, "-m", "reachlab", "remote", *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=400,
    )  # fmt: skip


def trial_folder(shared: Path, name: str, dest: Path) -> tuple[Path, dict]:
    files = ue_adl_files(shared, name, n=2)
    dest.mkdir(parents=True)
    for path in [*files["trials"], files["static"]]:
        shutil.copy(path, dest / path.name)
    return dest, ue_adl_subject(shared, name)


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def num(value: str) -> float | None:
    return None if value == "" else float(value)


def test_upload_run_fetch_round_trip(server, running_worker, shared_data, tmp_path) -> None:
    import pyarrow.parquet as pq

    from reachlab.compare import PARAMETERS
    from reachlab.costs import COST_NAMES

    folder, info = trial_folder(shared_data, "ADL001", tmp_path / "ADL001")
    name = f"remote-{tmp_path.name}"
    up = remote(
        server.url, "upload", str(folder), "--subject", name, "--mass", str(info["mass"]),
        "--height", str(info["height"]), "--condition", "FR",
    )  # fmt: skip
    assert up.returncode == 0, up.stderr
    uploaded = json.loads(up.stdout)
    assert len(uploaded["trial_ids"]) == 2  # the static file went along, not as a trial
    with server.client() as client:
        for tid in uploaded["trial_ids"]:
            trial = client.get(f"/trials/{tid}").json()
            assert trial["subject_id"] == uploaded["subject_id"] and trial["condition"] == "FR"
    # The same name again: the subject is found, not created twice.
    again = remote(server.url, "upload", str(folder), "--subject", name)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["subject_id"] == uploaded["subject_id"]
    # ... and its files, already there, are not stored twice (the service's 409 names them)
    assert json.loads(again.stdout)["trial_ids"] == uploaded["trial_ids"]
    assert again.stderr.count("already there as trial") == 2, again.stderr

    # compare --wait: a progress bar on stderr (one line per change off a terminal), then the
    # finished job on stdout.
    run = remote(
        server.url, "run", "compare", "--subject", name, "--wait",
        "--params", json.dumps({"models": ["angle_jerk", "hybrid"]}),
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    job = json.loads(run.stdout)
    assert job["status"] == "succeeded"
    assert "100%" in run.stderr.splitlines()[-1] and "[" + "#" * 30 + "]" in run.stderr

    out = tmp_path / "compare"
    got = remote(server.url, "fetch", str(job["id"]), "--out", str(out))
    assert got.returncode == 0, got.stderr
    files = {p.name for p in out.iterdir()}
    assert {"job.json", "result.json", "result.csv", "tidy-features.csv"} <= files
    assert "tidy-features.parquet" in files
    assert "tidy-contributions.csv" not in files  # a compare job has none (409, skipped)
    assert not [f for f in files if f.endswith(".part")]
    payload = json.loads((out / "result.json").read_text())["items"][0]["payload"]

    rows = read_csv(out / "tidy-features.csv")
    models, conditions = payload["models"], payload["conditions"]
    assert len(rows) == len(models) * len(conditions) * (len(PARAMETERS) + 1)
    keys = {(r["model"], r["condition"], r["feature"]) for r in rows}
    assert len(keys) == len(rows)  # one row per model x condition x feature
    for r in rows:
        assert int(r["job_id"]) == job["id"] and int(r["subject_id"]) == uploaded["subject_id"]
        meas = payload["measured"][r["condition"]]
        pred = payload["predicted"][r["model"]][r["condition"]]
        if r["feature"] == "delta_path":
            assert num(r["predicted"]) == pytest.approx(
                payload["delta_paths"][r["model"]][r["condition"]]
            )
            assert r["measured"] == ""
        else:
            assert num(r["measured"]) == pytest.approx(meas["parameters"][r["feature"]])
            assert num(r["predicted"]) == pytest.approx(pred["parameters"][r["feature"]])
        assert int(r["n_trials"]) == meas["n_trials"] == 2
    # Parquet: the same table with typed columns.
    table = pq.read_table(out / "tidy-features.parquet")
    assert table.column_names == list(rows[0])
    assert str(table.schema.field("predicted").type) == "double"
    assert table.num_rows == len(rows)
    assert table.column("feature").to_pylist() == [r["feature"] for r in rows]

    # ioc: the contributions table, one row per cost x condition; each condition's
    # contributions are shares of the total cost (sum 1), zero for a cost with weight 0.
    params = {"method": "bilevel", "target": "point", "costs": ["angle_acceleration", "energy"]}
    params["max_evaluations"] = 4
    run = remote(
        server.url, "run", "ioc", "--subject", name, "--wait", "--params", json.dumps(params)
    )
    assert run.returncode == 0, run.stderr
    ioc_job = json.loads(run.stdout)
    out = tmp_path / "ioc"
    assert remote(server.url, "fetch", str(ioc_job["id"]), "--out", str(out)).returncode == 0
    rows = read_csv(out / "tidy-contributions.csv")
    assert not (out / "tidy-features.csv").exists()
    assert {r["cost"] for r in rows} == set(COST_NAMES) and {r["condition"] for r in rows} == {"FR"}
    assert len(rows) == len(COST_NAMES)
    assert math.fsum(num(r["contribution"]) for r in rows) == pytest.approx(1.0, abs=1e-6)
    for r in rows:
        if num(r["weight"]) == 0:
            assert num(r["contribution"]) == pytest.approx(0.0, abs=1e-12)
    searched = {r["cost"] for r in rows if (num(r["weight"]) or 0) > 0}
    assert searched <= set(params["costs"])


def test_remote_errors_name_the_problem(server, tmp_path) -> None:
    missing = remote(server.url, "run", "compare", "--subject", "nobody-by-this-name")
    assert missing.returncode == 2 and "nobody-by-this-name" in missing.stderr
    assert "Traceback" not in missing.stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    up = remote(server.url, "upload", str(empty), "--subject", "x", "--mass", "70")
    assert up.returncode == 2 and str(empty) in up.stderr and "no trial files" in up.stderr
    gone = remote(server.url, "fetch", "999999", "--out", str(tmp_path / "o"))
    assert gone.returncode == 2 and "404" in gone.stderr and "job 999999 not found" in gone.stderr


TOKEN = "s3cret-key-of-at-least-32-characters"


@pytest.fixture(scope="module")
def keyed_server(service_env: dict, logs: Path) -> Iterator[Server]:
    env = {**service_env, "REACHLAB_API_TOKEN": TOKEN}
    srv = Server(env, logs / "keyed-api.log")
    try:
        yield srv.start()
    finally:
        srv.stop()


def test_api_key_from_the_environment(keyed_server, shared_data, tmp_path) -> None:
    folder, info = trial_folder(shared_data, "ADL002", tmp_path / "ADL002")
    args = ["upload", str(folder), "--subject", f"keyed-{tmp_path.name}", "--mass"]
    args += [str(info["mass"]), "--height", str(info["height"])]
    refused = remote(keyed_server.url, *args)
    assert refused.returncode == 2 and "401" in refused.stderr, refused.stderr
    ok = remote(keyed_server.url, *args, key=TOKEN)
    assert ok.returncode == 0, ok.stderr
    assert len(json.loads(ok.stdout)["trial_ids"]) == 2


def test_study_tables_per_subject(server, running_worker, shared_data, tmp_path) -> None:
    """A study's subject parts feed both tables, named by subject; a known generating mix gives
    its true contributions beside the fitted ones (shares of the total cost: sum 1)."""
    folder, info = trial_folder(shared_data, "ADL001", tmp_path / "ADL001")
    name = f"study-{tmp_path.name}"
    up = remote(
        server.url, "upload", str(folder), "--subject", name, "--mass", str(info["mass"]),
        "--height", str(info["height"]), "--condition", "FR",
    )  # fmt: skip
    assert up.returncode == 0, up.stderr
    sid = json.loads(up.stdout)["subject_id"]
    mix = {"weights": {"angle_acceleration": 1.0}, "atypical": False}
    with server.client() as client:
        r = client.patch(f"/subjects/{sid}", json={"attributes": {"generating_mix": mix}})
        assert r.status_code == 200, r.text
    params = {"models": ["angle_jerk"], "max_evaluations": 3}
    run = remote(
        server.url, "run", "study", "--subjects", name, "--wait", "--params", json.dumps(params)
    )
    assert run.returncode == 0, run.stderr
    job = json.loads(run.stdout)
    out = tmp_path / "study"
    assert remote(server.url, "fetch", str(job["id"]), "--out", str(out)).returncode == 0
    assert (out / "report.html").exists() and (out / "report-table3.csv").exists()
    feats = read_csv(out / "tidy-features.csv")
    assert {(r["part"], r["subject_id"], r["model"]) for r in feats} == {
        (f"subject/{sid}", str(sid), "angle_jerk")
    }
    contrib = read_csv(out / "tidy-contributions.csv")
    assert {(r["part"], r["subject_id"], r["condition"]) for r in contrib} == {
        (f"subject/{sid}", str(sid), "FR")
    }
    assert math.fsum(num(r["contribution"]) for r in contrib) == pytest.approx(1.0, abs=1e-6)
    true = {r["cost"]: num(r["true_contribution"]) for r in contrib}
    # The generating mix has one cost: all of the true cost is that cost's.
    assert true["angle_acceleration"] == pytest.approx(1.0)
    assert all(
        v == pytest.approx(0.0, abs=1e-12) for c, v in true.items() if c != "angle_acceleration"
    )


def test_simulate_contributions_table(server, running_worker, tmp_path) -> None:
    """simulate: one row per model x posture x cost; each share is w c / Σ w c of the payload's
    weights and cost values (sum 1 per model and posture)."""
    from reachlab.costs import COST_NAMES

    params = {"models": ["angle_jerk", "hybrid"], "conditions": ["P2"]}
    run = remote(server.url, "run", "simulate", "--wait", "--params", json.dumps(params))
    assert run.returncode == 0, run.stderr
    job = json.loads(run.stdout)
    out = tmp_path / "sim"
    assert remote(server.url, "fetch", str(job["id"]), "--out", str(out)).returncode == 0
    rows = read_csv(out / "tidy-contributions.csv")
    items = json.loads((out / "result.json").read_text())["items"]
    assert len(rows) == len(items) * len(COST_NAMES) == 2 * len(COST_NAMES)
    for item in items:
        sol = item["payload"]
        mine = [r for r in rows if r["part"] == item["part"]]
        assert {(r["model"], r["condition"]) for r in mine} == {(sol["model"], "P2")}
        total = math.fsum(sol["weights"][c] * sol["costs"][c] for c in COST_NAMES)
        for r in mine:
            w, c = sol["weights"][r["cost"]], sol["costs"][r["cost"]]
            assert num(r["contribution"]) == pytest.approx(w * c / total, rel=1e-9, abs=1e-12)
        assert math.fsum(num(r["contribution"]) for r in mine) == pytest.approx(1.0)
        assert math.fsum(num(r["weight_normalised"]) for r in mine) == pytest.approx(1.0)


def test_the_default_ioc_gives_one_answer_through_the_cli_the_service_and_remote(
    server, running_worker, tmp_path
) -> None:
    # the same files, no method given: `reachlab ioc` and an ioc job sent by `reachlab remote`
    # run the same default (fast) on the same measured conditions, to the same contributions
    from tests.tiny_subject import tiny_study

    tiny = tiny_study(tmp_path / "made")
    rec = tiny["record"]
    folder = tmp_path / "files"
    folder.mkdir()
    for path, _ in tiny["files"]:
        shutil.copy(path, folder / path.name)
    files = sorted(str(p) for p in folder.iterdir())
    costs = ["angle_acceleration", "energy"]
    cli = subprocess.run(
        [sys.executable, "-m", "reachlab", "ioc", "--trials", *files, "--mass", str(rec["mass"]),
         "--height", str(rec["height"]), "--anthropometric", "--costs", ",".join(costs),
         "--json"],
        cwd=ROOT, capture_output=True, text=True, timeout=400,
    )  # fmt: skip
    assert cli.returncode == 0, cli.stderr
    by_cli = json.loads(cli.stdout)
    name = f"same-{tmp_path.name}"
    up = remote(
        server.url, "upload", str(folder), "--subject", name, "--mass", str(rec["mass"]),
        "--height", str(rec["height"]),
    )  # fmt: skip
    assert up.returncode == 0, up.stderr
    run = remote(
        server.url, "run", "ioc", "--subject", name, "--wait", "--params",
        json.dumps({"costs": costs}),
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    job = json.loads(run.stdout)
    assert job["params"]["method"] == by_cli["method"] == "fast"
    out = tmp_path / "ioc"
    assert remote(server.url, "fetch", str(job["id"]), "--out", str(out)).returncode == 0
    by_service = json.loads((out / "result.json").read_text())["items"][0]["payload"]
    assert by_service["status"] == by_cli["status"] == "converged"
    for cost in costs:
        assert by_service["mean_contributions"][cost] == pytest.approx(
            by_cli["mean_contributions"][cost], abs=1e-6
        )


def test_a_ue_adl_folder_goes_in_whole_or_not_at_all(server, shared_data, tmp_path) -> None:
    """``remote upload ADL010/``: its subject from subjects.csv (both sides' tape measures),
    the static trial with the left-arm reach, the processed *angles.csv skipped; a folder with a
    file that cannot be read sends nothing and names the file."""
    src = shared_data / "ue_adl_left"
    shutil.copy(src / "subjects.csv", tmp_path / "subjects.csv")
    folder = tmp_path / "ADL010"
    shutil.copytree(src / "ADL010", folder)
    with open(src / "subjects.csv", newline="") as fh:
        row = next(r for r in csv.DictReader(fh) if r["participant"] == "ADL010")

    broken = folder / "ADL010FL2.csv"
    broken.write_text("Trajectories\n100\nnot a marker header\n")
    bad = remote(server.url, "upload", str(folder))
    assert bad.returncode == 2, bad.stderr
    assert "ADL010FL2.csv" in bad.stderr and "nothing was uploaded" in bad.stderr, bad.stderr
    assert "Traceback" not in bad.stderr
    with server.client() as client:
        names = [s["name"] for s in client.get("/subjects", params={"limit": 500}).json()["items"]]
    assert "ADL010" not in names  # not even the subject

    broken.unlink()
    up = remote(server.url, "upload", str(folder))
    assert up.returncode == 0, up.stderr
    out = json.loads(up.stdout)
    assert out["skipped"] == [
        {"file": "ADL010FL1angles.csv", "why": "processed output of the database, not a recording"}
    ]
    (entry,) = out["files"]
    assert entry == {
        "file": "ADL010FL1.csv", "trial_id": out["trial_ids"][0], "status": "uploaded",
        "condition": "FL", "static": "ADL010_static.csv", "task": "point",
    }  # fmt: skip
    assert "ADL010FL1.csv: uploaded -> trial" in up.stderr
    assert "ADL010FL1angles.csv: skipped" in up.stderr
    with server.client() as client:
        subject = client.get(f"/subjects/{out['subject_id']}").json()
        trial = client.get(f"/trials/{entry['trial_id']}").json()
    assert subject["name"] == "ADL010"
    assert subject["mass"] == float(row["mass_kg"]) and subject["height"] == float(row["height_m"])
    assert subject["attributes"]["tape_mm"] == {
        side: {part: float(row[f"{side}_{part}_mm"]) for part in ("upper_arm", "lower_arm")}
        for side in ("left", "right")
    }
    # each side's taped upper arm; the left-arm reach is modelled with the left one
    assert subject["upper_arm_length"] == float(row["right_upper_arm_mm"]) / 1000
    assert subject["left_upper_arm_length"] == float(row["left_upper_arm_mm"]) / 1000
    assert subject["forearm_hand_length"] is None  # the tape's lower arm stops at the wrist
    assert trial["static_filename"] == "ADL010_static.csv"
    assert trial["arm"] == "left" and trial["condition"] == "FL" and trial["task"] == "point"


def test_a_left_arm_reach_uses_the_left_arm_segments(server, running_worker, shared_data) -> None:
    """A compare job on ADL010's left-arm reach: the model arm's L is the left upper arm plus
    forearm+hand, not the right's (the two are given apart here)."""
    src = shared_data / "ue_adl_left" / "ADL010"
    with server.client() as client:
        subject = client.post("/subjects", json={
            "name": "left-segments", "mass": 46.3, "height": 1.65,
            "upper_arm_length": 0.33, "forearm_hand_length": 0.40,
            "left_upper_arm_length": 0.29, "left_forearm_hand_length": 0.36,
        }).json()  # fmt: skip
        files = {
            name: (f.name, f.read_bytes())
            for name, f in (("file", src / "ADL010FL1.csv"), ("static", src / "ADL010_static.csv"))
        }
        data = {"subject_id": str(subject["id"]), "condition": "FL", "task": "point"}
        r = client.post("/trials", data=data, files=files)
        assert r.status_code == 201, r.text
        assert r.json()["analysis"]["arm"]["side"] == "left"
        params = {"models": ["hybrid"], "nodes": 10}
        body = {"kind": "compare", "subject_id": subject["id"], "params": params}
        job = client.post("/jobs", json=body).json()
        done = poll_job(client, job["id"], timeout=300)
        assert done["status"] == "succeeded", done
        (item,) = client.get(f"/jobs/{job['id']}/result").json()["items"]
    assert item["payload"]["subject"]["L"] == pytest.approx(0.29 + 0.36)

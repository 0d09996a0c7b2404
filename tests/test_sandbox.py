"""backend.sandbox: a call that crashes, allocates without bound or hangs costs a ReaderFailure
and a fresh child process, never the caller; a call that works returns its result."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from backend.sandbox import ReaderFailure, ReadersBusy, Sandbox
from tests.processes import wait_for


@pytest.fixture
def box():
    sandbox = Sandbox(1, memory_mb=512, time_limit=2.0).start()
    try:
        yield sandbox
    finally:
        sandbox.close()


def test_results_and_raised_errors_come_back(box: Sandbox) -> None:
    assert box.call("math:sqrt", 6.25) == 2.5
    assert box.call("os:getpid") != os.getpid()  # it ran elsewhere
    with pytest.raises(ReaderFailure, match="math domain error") as info:
        box.call("math:sqrt", -1.0)
    assert info.value.raised == "ValueError"
    assert box.replaced == 0  # an exception is an answer: the child stays


@pytest.mark.parametrize(
    ("target", "args", "message"),
    [
        ("ctypes:string_at", (0,), r"crashed \(SIGSEGV\)"),  # reads address 0
        ("builtins:bytearray", (4 * 1024**3,), "memory limit of 512 MB"),
        ("time:sleep", (30,), "time limit of 2 s"),
    ],
    ids=["segfault", "allocation", "hang"],
)
def test_a_failing_call_replaces_the_child(box: Sandbox, target, args, message) -> None:
    (before,) = box.pids()
    with pytest.raises(ReaderFailure, match=message) as info:
        box.call(target, *args)
    assert info.value.raised is None  # not the function's own error: the file's effect
    (after,) = box.pids()
    assert after != before and box.replaced == 1
    with pytest.raises(ProcessLookupError):
        os.kill(before, 0)  # the old child is gone (reaped), not left running
    assert box.call("math:sqrt", 4.0) == 2.0  # and the next call is served


SPIN = ("re:match", r"(a*)*b", "a" * 64)  # catastrophic backtracking: CPU for ever, no memory


def test_a_spinning_call_ends_at_its_cpu_limit() -> None:
    """The kernel ends the child at its CPU limit (RLIMIT_CPU), however long the wall clock
    (load stretches that, not CPU time)."""
    box = Sandbox(1, memory_mb=512, time_limit=600.0, cpu_seconds=1.0).start()
    try:
        with pytest.raises(ReaderFailure, match="CPU time limit of 1 s") as info:
            box.call(*SPIN)
        assert info.value.raised is None and box.replaced == 1
        assert box.call("math:sqrt", 4.0) == 2.0
        # the limit grows with the input: cpu_seconds + cpu_per_mb per MB of it
        assert Sandbox(1, cpu_seconds=2.0, cpu_per_mb=0.5).cpu_limit(10_000_000) == 7.0
    finally:
        box.close()


PARENT = f"""
from backend.sandbox import Sandbox
box = Sandbox(1, memory_mb=512, time_limit=600.0, cpu_seconds=2.0).start()
print(box.pids()[0], flush=True)
box.call("math:sqrt", 1.0)  # started and ready
print("spinning", flush=True)
box.call(*{SPIN!r})
"""


def test_a_reader_spinning_when_its_parent_is_killed_stops_at_its_limit(tmp_path) -> None:
    """A kill -9 of the API leaves its busy reader to the kernel's CPU limit, not running on
    (its idle readers read EOF and leave)."""
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True, cwd=str(tmp_path),
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
    )  # fmt: skip
    child = None
    try:
        child = int(parent.stdout.readline())
        assert parent.stdout.readline().strip() == "spinning"
        parent.kill()
        parent.wait(timeout=60)

        def gone() -> bool:
            try:
                os.kill(child, 0)
            except ProcessLookupError:
                return True
            # an orphan is reaped by init once dead: a zombie counts as gone
            return Path(f"/proc/{child}/stat").read_text().split(") ")[1][0] == "Z"

        wait_for(gone, 120, "the orphaned reader to stop at its CPU limit")  # 2 s of CPU
    finally:
        parent.kill()
        parent.wait(timeout=60)
        if child is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(child, signal.SIGKILL)


def test_a_full_pool_answers_busy_at_once() -> None:
    """Every child busy: a call waits ``wait`` s, then ReadersBusy, not a queue behind files
    that may take their whole limit."""
    box = Sandbox(1, memory_mb=512, time_limit=600.0, wait=0.2).start()
    box.call("math:sqrt", 1.0)

    def spin() -> None:
        with contextlib.suppress(ReaderFailure):
            box.call(*SPIN)

    busy = threading.Thread(target=spin)
    try:
        busy.start()
        wait_for(lambda: box._idle.qsize() == 0, 60, "the spinning call to take the reader")
        with pytest.raises(ReadersBusy, match="all 1 reader processes are busy"):
            box.call("math:sqrt", 4.0)
        assert busy.is_alive()  # answered while the only reader still spins
    finally:
        box.close()  # kills the spinning child: its call ends
        busy.join(timeout=60)


def _recordings(tmp: Path) -> dict[str, bytes]:
    """One small recording per format, the same synthetic reach."""
    import numpy as np

    from reachlab.io import write_c3d, write_trc
    from tests.mocap.mocap_synth import reach_markers, synthetic_reach

    labels, pos = reach_markers(synthetic_reach())
    t = np.arange(len(pos)) / 100.0
    columns = ",".join(["time", *(f"{m}_{a}" for m in labels for a in "xyz")])
    rows = [",".join(f"{v:.6f}" for v in (t[i], *pos[i].ravel())) for i in range(len(pos))]
    trc_text = write_trc(tmp / "reach.trc", labels, pos, 100.0).read_bytes()
    return {
        "reach.c3d": write_c3d(tmp / "reach.c3d", labels, pos, 100.0).read_bytes(),
        "reach.trc": trc_text,
        "reach.csv": ("# units: m\n" + columns + "\n" + "\n".join(rows) + "\n").encode(),
        # a cut TRC: its error must come back whole (file, line), not as a reader failure
        "cut.trc": b"\n".join(trc_text.split(b"\n")[:12]),
    }


def test_every_format_is_read_in_the_reader_process(tmp_path, monkeypatch) -> None:
    """With a sandbox installed, ``read_markers`` parses every format in a reader process (a
    40 MB CSV costs it, not the API, its memory and time): the same markers, the same
    errors, while this process's own parsers are broken on purpose."""
    import numpy as np

    from backend import sandbox
    from reachlab.errors import InputError
    from reachlab.io import c3d, plain_csv, read_markers, trc

    files = _recordings(tmp_path)
    here: dict[str, object] = {}
    for name, data in files.items():
        try:
            here[name] = read_markers(data, filename=name)
        except InputError as exc:
            here[name] = exc
    assert isinstance(here["cut.trc"], InputError) and here["cut.trc"].line is not None

    def broken(*_: object, **__: object) -> None:
        raise AssertionError("parsed in the API process")

    for module in (c3d, plain_csv, trc):
        monkeypatch.setattr(module, "read", broken)
    box = Sandbox(1, memory_mb=1024, time_limit=600.0, cpu_seconds=5.0).start()
    previous = sandbox.install(box)
    try:
        for name, data in files.items():
            expected = here[name]
            if isinstance(expected, InputError):
                with pytest.raises(InputError) as info:
                    read_markers(data, filename=name)
                assert (info.value.problem, info.value.line) == (expected.problem, expected.line)
                continue
            got = read_markers(data, filename=name)
            assert got.labels == expected.labels and got.fmt == expected.fmt, name
            assert np.array_equal(got.positions, expected.positions, equal_nan=True), name
    finally:
        sandbox.install(previous)
        box.close()

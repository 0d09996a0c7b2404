"""Native readers in child processes that a crash or a runaway allocation cannot take down.

ezc3d (C++) trusts a C3D's parameter section: one changed byte makes it read out of bounds
(SIGSEGV) or allocate ~12 GB.  A ``Sandbox`` keeps a few child Python processes, each with an
address-space limit (``RLIMIT_AS``) and no core dumps, that run one call at a time under a CPU
time limit the child's kernel enforces (``RLIMIT_CPU``, sized by the input: ``cpu_seconds`` plus
``cpu_per_mb`` per MB) and a wall-clock limit the parent enforces.  A child that dies, runs out
of its memory or time is replaced and the call raises ``ReaderFailure``; the caller (the API)
stays up and answers 4xx.  The CPU limit is what bounds a reader spinning in native code: it
holds however loaded the machine is (CPU time does not stretch with the load, wall time does),
and also when the parent is gone (a kill -9 of the API leaves no reader spinning on).

Every child busy: ``call`` waits at most ``wait`` seconds for one, then raises ``ReadersBusy``
(the API answers 503 with Retry-After) instead of queueing behind files that may take their
whole limit.

The children are plain ``python -c`` processes (not multiprocessing's spawn, which would import
the parent's ``__main__``), importing only what ``preload`` names, so one starts in ~0.3 s and a
crash costs little.  A call names its function as ``"module:function"``; arguments and the result
travel pickled over a socket pair.

The API installs one sandbox for its process (``install``, the library's hook
``reachlab.io.isolation``); without one (the CLI, workers reading stored files that already
passed the API) readers run in the calling process.
"""

from __future__ import annotations

import contextlib
import importlib
import math
import os
import queue
import resource
import signal
import socket
import subprocess
import sys
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

# the errors and the hook the library's readers call (install makes a Sandbox theirs)
from reachlab.io.isolation import ReaderFailure, ReadersBusy, current, install, run

__all__ = ["ReaderFailure", "ReadersBusy", "Sandbox", "current", "install", "run"]

_ROOT = str(Path(__file__).resolve().parents[1])  # the folder holding the packages
_CHILD = "import sys; from backend.sandbox import _child_main; _child_main(sys.argv[1:])"
# One thread per numerical library in a child: OpenBLAS would otherwise reserve address space
# (and threads) per core, counted against the child's RLIMIT_AS.
_CHILD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
START_TIMEOUT = 60.0  # s for a child to import its modules (a loaded machine)


@dataclass(eq=False)
class _Child:
    popen: subprocess.Popen
    conn: Connection
    ready: bool = False

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            self.popen.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.popen.wait(timeout=10)
        self.conn.close()


def _describe_exit(code: int | None, memory_mb: int) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        if code == -signal.SIGXCPU:
            return "the reader ran past its CPU time limit"
        return f"the reader crashed ({name})"
    # a C++ std::bad_alloc escaping to std::terminate ends in SIGABRT; other exits land here
    return f"the reader stopped (exit status {code}; its memory limit is {memory_mb} MB)"


class Sandbox:
    """``processes`` children with ``memory_mb`` of address space each (0: no limit), one call
    at a time each, ``time_limit`` seconds of wall clock per call and ``cpu_seconds`` +
    ``cpu_per_mb`` x the call's ``size`` in MB of CPU time (None: no CPU limit); a call waits
    up to ``wait`` seconds for a free child (None: as long as it takes)."""

    def __init__(
        self,
        processes: int = 2,
        *,
        memory_mb: int = 1024,
        time_limit: float = 30.0,
        cpu_seconds: float | None = None,
        cpu_per_mb: float = 0.0,
        wait: float | None = None,
        preload: tuple[str, ...] = (),
    ) -> None:
        if processes < 1:
            raise ValueError("a sandbox needs at least one process")
        self.processes = processes
        self.memory_mb = memory_mb
        self.time_limit = time_limit
        self.cpu_seconds = cpu_seconds
        self.cpu_per_mb = cpu_per_mb
        self.wait = wait
        self.preload = preload
        self.replaced = 0  # children replaced after a crash or a limit (for tests and logs)
        self._idle: queue.Queue[_Child] = queue.Queue()
        self._all: set[_Child] = set()
        self._lock = threading.Lock()
        self._closed = False

    def start(self) -> Sandbox:
        """Start the children and wait until each has imported its modules (seconds on a
        loaded machine): a first crowd of uploads then waits for files, not for imports."""
        children = [self._spawn() for _ in range(self.processes)]
        for child in children:
            self._wait_ready(child)
            self._idle.put(child)
        return self

    def pids(self) -> list[int]:
        with self._lock:
            return [c.popen.pid for c in self._all]

    def _spawn(self) -> _Child:
        parent, child = socket.socketpair()
        env = {**os.environ, **_CHILD_ENV}
        env["PYTHONPATH"] = os.pathsep.join(p for p in (_ROOT, env.get("PYTHONPATH")) if p)
        fd = child.fileno()
        try:
            popen = subprocess.Popen(
                [sys.executable, "-P", "-c", _CHILD, str(fd), str(self.memory_mb), *self.preload],
                pass_fds=(fd,),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,  # native code may print; the socket is the channel
                env=env,
            )
        finally:
            child.close()
        made = _Child(popen, Connection(parent.detach()))
        with self._lock:
            self._all.add(made)
        return made

    def _discard(self, child: _Child) -> None:
        child.kill()
        with self._lock:
            self._all.discard(child)
            if self._closed:
                return
            self.replaced += 1
        self._idle.put(self._spawn())

    def _take(self) -> _Child:
        while True:
            if self._closed:
                raise ReaderFailure("the reader pool is closed")
            try:
                child = self._idle.get(timeout=self.wait)
            except queue.Empty:
                raise ReadersBusy(
                    f"all {self.processes} reader processes are busy; try again shortly"
                ) from None
            if child.popen.poll() is None:
                return child
            self._discard(child)  # died while idle (killed from outside): not this call's fault

    def _wait_ready(self, child: _Child) -> None:
        if child.ready:
            return
        if not child.conn.poll(START_TIMEOUT):
            raise ReaderFailure("a reader process did not start")
        tag = child.conn.recv()
        if tag != "ready":
            raise ReaderFailure(f"a reader process did not start ({tag!r})")
        child.ready = True

    def cpu_limit(self, size: int = 0) -> float | None:
        """The CPU seconds a call on ``size`` bytes may take (None: no limit)."""
        if self.cpu_seconds is None:
            return None
        return self.cpu_seconds + self.cpu_per_mb * size / 1e6

    def call(self, target: str, *args: Any, size: int = 0) -> Any:
        """``module:function(*args)`` in a child; its result, ReaderFailure, or ReadersBusy
        when no child is free within ``wait``.  ``size``: the input's bytes (the CPU limit)."""
        child = self._take()
        cpu = self.cpu_limit(size)
        try:
            self._wait_ready(child)
            child.conn.send((target, args, cpu))
            if not child.conn.poll(self.time_limit):
                raise ReaderFailure(f"the reader ran past its time limit of {self.time_limit:g} s")
            answer = child.conn.recv()
        except ReaderFailure:
            self._discard(child)
            raise
        except (EOFError, OSError):
            code = None
            with contextlib.suppress(subprocess.TimeoutExpired):
                code = child.popen.wait(timeout=5)
            self._discard(child)
            message = _describe_exit(code, self.memory_mb)
            if code == -signal.SIGXCPU:
                message += f" of {cpu:.3g} s"
            raise ReaderFailure(message) from None
        except BaseException:
            self._discard(child)  # interrupted mid-call: the child's state is unknown
            raise
        if answer[0] == "ok":
            self._idle.put(child)
            return answer[1]
        _, type_name, text = answer
        if type_name == "MemoryError" or "bad_alloc" in text:
            self._discard(child)  # native code that ran out of memory midway: start afresh
            raise ReaderFailure(
                f"the reader needs more than its memory limit of {self.memory_mb} MB"
            )
        self._idle.put(child)
        raise ReaderFailure(text, raised=type_name)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            children = list(self._all)
            self._all.clear()
        for child in children:
            child.kill()


def _child_main(argv: list[str]) -> None:
    fd, memory_mb, preload = int(argv[0]), int(argv[1]), argv[2:]
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    if memory_mb > 0:
        limit = memory_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    for module in preload:
        importlib.import_module(module)
    conn = Connection(fd)
    conn.send("ready")
    while True:
        try:
            target, args, cpu = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        try:
            _limit_cpu(cpu)
            try:
                module, name = target.split(":")
                result = getattr(importlib.import_module(module), name)(*args)
            finally:
                _limit_cpu(None)
            conn.send(("ok", result))
        except MemoryError:
            conn.send(("raised", "MemoryError", "out of memory"))
        except Exception as exc:
            conn.send(("raised", type(exc).__name__, str(exc)))


def _limit_cpu(seconds: float | None) -> None:
    """This process may use ``seconds`` more CPU time (None: any), then the kernel ends it
    (SIGXCPU, whose default action is to terminate).  RLIMIT_CPU counts the process's whole
    life in whole seconds: the soft limit is set from what it has used so far."""
    if seconds is None:
        soft = resource.RLIM_INFINITY
    else:
        used = resource.getrusage(resource.RUSAGE_SELF)
        soft = math.ceil(used.ru_utime + used.ru_stime + seconds)
    resource.setrlimit(resource.RLIMIT_CPU, (soft, resource.RLIM_INFINITY))

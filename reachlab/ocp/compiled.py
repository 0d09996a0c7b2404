"""Compiled NLP functions: IPOPT's callbacks as C, compiled once per problem structure.

CasADi evaluates the SX functions IPOPT calls (objective, constraints, their Jacobian and the
Hessian of the Lagrangian) in its virtual machine.  Generated as C and compiled with gcc, the
same functions evaluate 3-5x faster (hand jerk, 20 intervals: 9.4 -> 3.0 ms of function
evaluations per cold solve).  bench/ocp_compare.py, the 45 model x posture pairs cold + warm
with their 17 libraries cached, against 8f1e37d in one run: 4.96 -> 3.70 s CPU (1.34x), 2.65 ->
1.97 ms per iteration (the virtual machine alone: 1.14x).  Compiling is expensive: gcc -O1 CPU
5.6 s for 4 intervals, 30 s for the default 20 (hand jerk), per set of active costs — it pays
for itself after ~3000 solves of one structure (an IOC study, a service), not in a test run.
Hence:

- the library is cached on disk (``REACHLAB_CACHE_DIR``, default ``~/.cache/reachlab``, under
  ``ocp/``), keyed by a hash of the NLP's expressions (its objective and constraints, which fix
  every derivative), the CasADi version and the compiler flags; a change of the transcription
  gives a new key, never a stale library;
- ``REACHLAB_OCP_COMPILE`` chooses: ``cached`` (the default) uses a library already in the
  cache and otherwise the virtual machine; ``1`` also compiles a missing one (e.g.
  ``REACHLAB_OCP_COMPILE=1 python bench/ocp_compare.py`` fills the cache); ``0`` never uses
  compiled code.

One library per NLP, i.e. per structure *and set of active costs*, as the virtual machine's
instances: a single library with all eight costs (the weights being parameters) would serve
every set, but its Hessian pattern is the union of all costs' and MUMPS pays for the fill:
measured hand jerk cold 42.6 ms against 44.1 ms in the VM (evaluations 2.9 vs 9.9 ms), while
the hand-jerk-only library gives 34.8 ms (one run; compiling the all-costs one took 50 s CPU).

The compiled functions are the same expressions: solutions agree with the virtual machine's to
rounding (tests/ocp/test_backends.py).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca

# the oracle and the functions IPOPT's interface creates from it (nlp_grad: the multipliers)
FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad")
CFLAGS = ("-O1", "-fPIC", "-shared")
MODES = ("0", "cached", "1")


def mode() -> str:
    value = os.environ.get("REACHLAB_OCP_COMPILE", "cached").strip().lower()
    return value if value in MODES else "cached"


def cache_dir() -> Path:
    root = os.environ.get("REACHLAB_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "reachlab"
    )
    return Path(root) / "ocp"


def _oracle(nlp: dict) -> ca.Function:
    return ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])


def structure_key(nlp: dict) -> str:
    """Hash of the NLP's expressions, the CasADi version and the compiler flags."""
    h = hashlib.sha256(_oracle(nlp).serialize().encode())
    h.update(f"{ca.__version__}|{' '.join(CFLAGS)}".encode())
    return h.hexdigest()[:24]


def library(build_nlp: Callable[[], dict]) -> Path | None:
    """Path of the compiled library of the NLP ``build_nlp()`` (cached, or compiled when the
    mode is "1"), or None: then the caller uses the virtual machine.  The NLP is only built
    (~0.5 s) when the cache holds libraries or one is to be compiled."""
    if mode() == "0":
        return None
    folder = cache_dir()
    if mode() == "cached" and not (folder.is_dir() and any(folder.glob("ocp_*.so"))):
        return None
    nlp = build_nlp()
    path = folder / f"ocp_{structure_key(nlp)}.so"
    if path.exists():
        return path
    if mode() != "1" or shutil.which("gcc") is None:
        return None
    ref = ca.nlpsol("reference", "ipopt", nlp, {"print_time": False})
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        cg = ca.CodeGenerator("nlp.c")
        cg.add(_oracle(nlp))
        for name in FUNCTIONS:
            cg.add(ref.get_function(name))
        cg.generate(tmp + os.sep)
        out = Path(tmp) / "nlp.so"
        try:
            subprocess.run(["gcc", *CFLAGS, str(Path(tmp) / "nlp.c"), "-o", str(out), "-lm"],
                           check=True, capture_output=True)  # fmt: skip
        except (OSError, subprocess.CalledProcessError):
            return None
        os.replace(out, path)  # atomic: concurrent processes never load a partial file
    return path

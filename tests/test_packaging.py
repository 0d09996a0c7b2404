"""pyproject.toml's ranges and requirements.lock agree: every dependency of the library and its
extras is pinned in the lock, within its range (a dependency added without `scripts/lock.sh`
fails here, not on a fresh machine)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]


def locked() -> dict[str, Version]:
    pins = {}
    for n, line in enumerate((ROOT / "requirements.lock").read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep, f"requirements.lock:{n}: not an exact pin: {line!r}"
        pins[canonicalize_name(name)] = Version(version)
    return pins


def test_every_dependency_is_locked_within_its_range() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = [Requirement(r) for r in project["dependencies"]]
    for extra in project["optional-dependencies"].values():
        declared += [Requirement(r) for r in extra]
    pins = locked()
    problems = []
    for req in declared:
        name = canonicalize_name(req.name)
        if name == "reachlab":  # the dev extra's reachlab[service]
            continue
        if name not in pins:
            problems.append(f"{req} is not in requirements.lock")
        elif not req.specifier.contains(pins[name], prereleases=True):
            problems.append(f"{req}: the lock has {pins[name]}")
        # a range, not a pin: the library must install beside other packages
        assert not any(s.operator == "==" for s in req.specifier), f"{req} is pinned"
    assert not problems, [*problems, "run scripts/lock.sh"]
    assert "pip" in pins  # setup.sh installs the locked pip first

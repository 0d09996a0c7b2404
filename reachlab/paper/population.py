"""The simulated population: participants drawn (seeded) from the paper's reported
anthropometry, start postures and durations (``reachlab/data/paper_population.json``, each value
with its place in the paper or the stated assumption)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from reachlab import arm
from reachlab.costs import MODELS
from reachlab.errors import ParameterError

POSTURES = tuple(arm.POSTURES)
SINGLE_COSTS = tuple(m for m in MODELS if m != "hybrid")


def population_spec() -> dict[str, Any]:
    """The paper's reported population and protocol, each value with where it comes from."""
    text = resources.files("reachlab.data").joinpath("paper_population.json").read_text("utf-8")
    return json.loads(text)


@dataclass(frozen=True)
class Participant:
    """One simulated participant: an arm, and per posture the start angles (rad) and T (s)."""

    index: int
    subject: arm.Subject
    theta0: dict[str, np.ndarray]
    duration: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "mass": self.subject.mass,
            "height": self.subject.height,
            "theta0_deg": {p: np.degrees(v).round(3).tolist() for p, v in self.theta0.items()},
            "duration": {p: round(v, 4) for p, v in self.duration.items()},
        }


def draw_population(
    n: int | None = None, seed: int = 0, *, posture_sd_deg: float | None = None
) -> list[Participant]:
    """``n`` participants (default the paper's 20) drawn with ``seed`` from the data file's
    means and sds (truncated normals); ``posture_sd_deg`` overrides the assumed posture spread."""
    spec = population_spec()
    n = int(spec["subjects"]["n"]["value"]) if n is None else int(n)
    if not 1 <= n <= 1000:
        raise ParameterError(f"the population needs 1-1000 participants, not {n}")
    if int(seed) < 0:
        raise ParameterError(f"the seed must be a whole number >= 0, not {seed}")
    rng = np.random.default_rng(seed)
    cut = float(spec["subjects"]["truncation_sd"]["value"])

    def normal(mean: float, sd: float, size: int | tuple = n) -> np.ndarray:
        return mean + sd * np.clip(rng.standard_normal(size), -cut, cut)

    mass = normal(spec["subjects"]["mass_kg"]["mean"], spec["subjects"]["mass_kg"]["sd"])
    height = normal(spec["subjects"]["height_m"]["mean"], spec["subjects"]["height_m"]["sd"])
    sd = spec["postures"]["sd_deg"]["value"] if posture_sd_deg is None else posture_sd_deg
    nominal = spec["postures"]["nominal_deg"]
    dur = spec["durations_s"]
    offsets = normal(0.0, float(sd), (n, len(POSTURES), 2))
    durations = np.column_stack([normal(dur["mean"][p], dur["sd"][p]) for p in POSTURES])
    people = []
    for i in range(n):
        subject = arm.Subject.from_anthropometry(float(mass[i]), float(height[i]))
        theta0 = {
            p: np.radians(np.asarray(nominal[p], dtype=float) + offsets[i, k])
            for k, p in enumerate(POSTURES)
        }
        # the OCP needs θ2 in [0, π]; the nominal postures are well inside it
        theta0 = {p: np.clip(v, [-math.pi, 0.0], [math.pi, math.pi]) for p, v in theta0.items()}
        duration = {p: float(durations[i, k]) for k, p in enumerate(POSTURES)}
        people.append(Participant(i, subject, theta0, duration))
    return people

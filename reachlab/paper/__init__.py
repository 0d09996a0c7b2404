"""The paper's model comparison on a population like the paper's (Berret et al. 2011, Figs. 9-10).

A seeded population of participants is drawn from what the paper reports about its own
(``population``, from ``reachlab/data/paper_population.json``), every model is solved for every
participant and posture (``simulate``), the paper's statistics are computed as it computes them
(``figures``: per model and posture the mean over participants, then d = Σ (p_sim − p_meas)² and
r across the five postures), and ``claims`` compares each of the paper's claims with what comes
out, with the measured cause of each disagreement.  ``run_paper`` does it all.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from reachlab.paper.claims import NOT_CHECKABLE, claims
from reachlab.paper.figures import figure9, figure10, ranking, summarise
from reachlab.paper.population import draw_population
from reachlab.paper.simulate import simulate_population


def run_paper(
    n: int | None = None,
    seed: int = 0,
    *,
    models: Sequence[str] | None = None,
    nodes: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The whole reproduction: population, every model, Figs. 9-10, ranking and claims table."""
    people = draw_population(n, seed)
    sim = simulate_population(people, models=models, nodes=nodes, progress=progress)
    summary = summarise(sim["features"])
    result: dict[str, Any] = {
        "seed": seed,
        "n_participants": len(people),
        "population": [p.to_dict() for p in people],
        "summary": summary,
        "features": sim["features"],
        "not_converged": sim["not_converged"],
        "seconds": sim["seconds"],
    }
    result["figure9"] = figure9(summary, sim["features"])
    result["ranking"] = ranking(result["figure9"])
    result["figure10"] = figure10(summary)
    result["claims"] = claims(result, people)
    result["not_checkable"] = NOT_CHECKABLE
    return result

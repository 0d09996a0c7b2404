"""Experimental design: which recordings would identify a cost mix, before they are made.

Pure science (NumPy, SciPy, shapely and ``reachlab``'s OCP): no web, queue or database imports.

The question a lab asks is "with N trials, from which start postures (and durations) should we
record so that the IOC can tell these rival mixes apart?".  The answer here comes from the same
first-order model the fast IOC steps on (``reachlab.ioc.fast``): the exact derivative of the
optimal fingertip path with respect to the weights (``reachlab.ocp.path_jacobian``, one sparse
KKT factorisation per condition) and a noise model of the recorded paths.

**The statistical model.**  A trial recorded at condition c is the mix's optimal path h_c(α)
plus noise of standard deviation σ per coordinate; along the path the noise has K_c effective
independent samples (a path low-passed at f_c over T seconds has 2·f_c·T degrees of freedom per
coordinate, Nyquist–Shannon; measured from recordings, the participation ratio of the residuals'
covariance, ``Noise.from_conditions``).  Only the path's *normal* component carries information:
Φ1's E_Cart is the orthogonal distance to the recorded path, and the tangential component (the
timing along the path) is what onset/offset trimming and duration jitter blur most.  Beside the
noise, a *model-error floor* b: what separates the model's best prediction from a condition's
mean path however many trials are averaged (another arm, another transcription, the trimming;
measured from a pilot fit, ``Noise.from_fit``).  The mean of n trials is then off by
σ²/n + b² per sample: trials beyond σ²/b² at one condition add little, and distinct conditions
are what the data need.

**The criterion: A-optimality on the contributions, minimax over the rival hypotheses.**  Per
trial, condition c adds ``F_c = (K_c / n) Σ_k a_kᵀ a_k / σ²`` to the Fisher information of the
free weights (a_k: the path normal at sample k times dh_k/dα; one searched weight is fixed, the
paths being invariant to scaling α).  The IOC reports the mean contribution of each searched
cost over the design's conditions, s(α) = mean_c α_i C_ic / Σ_j α_j C_jc (costs C held at their
values, as ``reachlab.ioc.uncertainty.profile`` does), so by the delta method its covariance is
``G F⁻¹ Gᵀ`` with ``F = Σ_c n_c F_c`` and G = ds/dα.  The design minimises the sum of these
variances (A-optimality: the mean squared interval width, which is what a lab reads), and since
the truth is unknown, the *largest* of it over the rival mixes each taken as the truth.  D-
optimality (log det F) was not chosen: it is invariant to re-parametrisation, but a design that
shrinks the volume of the weights' ellipsoid can still leave one contribution wide, and the
contributions (not the weights, whose units differ by 10⁵) are the reported quantity.

**The check beside it: the rival gap.**  Per pair of rivals and condition, the squared
orthogonal distance between their optimal paths in noise units, ``λ_c = (K_c/n) Σ_k d_k² / σ²``
(the non-centrality of the likelihood-ratio test between the two fixed mixes, Atkinson & Fedorov's
T-criterion): √(n_c λ_c) below ~1 means n_c trials there cannot tell the rivals apart.  It does
not let the rival re-adjust its weights (the information criterion does), so it is reported, and
used for the figures, but does not choose the design.

**The recommended design** picks ``n_conditions`` candidates (starts at least ``SEPARATION_DEG``
apart, so that ``reachlab.ioc.group_by_posture`` keeps them apart) by greedy forward selection
with equal trials and one exchange pass, then spends the budget trial by trial where the
criterion falls most (at least ``min_trials`` each: the bootstrap resamples trials within a
condition).  The predicted interval widths are z · sd at ``level``; a first-order prediction:
``bench/design.py`` compares them with the bootstrap intervals of the IOC on recordings of the
second generator (``tests/othergen``).
"""

from reachlab.design.criterion import (
    Hypothesis,
    choose,
    criterion,
    share_covariance,
    share_gradient,
)
from reachlab.design.figures import figures
from reachlab.design.model import (
    DEFAULT_NOISE_M,
    SEPARATION_DEG,
    Candidate,
    Noise,
    Prediction,
    information,
    paper_candidates,
    predict,
    rival_gap,
    workspace_grid,
)
from reachlab.design.run import design

__all__ = [
    "DEFAULT_NOISE_M",
    "SEPARATION_DEG",
    "Candidate",
    "Hypothesis",
    "Noise",
    "Prediction",
    "choose",
    "criterion",
    "design",
    "figures",
    "information",
    "paper_candidates",
    "predict",
    "rival_gap",
    "share_covariance",
    "share_gradient",
    "workspace_grid",
]

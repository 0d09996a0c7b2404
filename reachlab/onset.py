"""Where a reach starts and stops on its fingertip speed: the zero-phase low-pass, onset and
offset at a fraction of the peak (the paper's rule and the UE-ADL database's), and the notes on
what makes a recording's bounds or speed profile unusual."""

from __future__ import annotations

import itertools
import math
from functools import lru_cache

import numpy as np
from scipy.signal import butter, find_peaks, sosfiltfilt, sosfreqz

FILTER_ORDER = 5

# Onset/offset rules.  "paper": where the analysed fingertip speed (the trajectory low-passed as
# in science.md §7) crosses ``threshold`` x its peak, interpolated between frames.  "ue-adl": what
# the UE-ADL database's processed files (*angles.csv) contain.  Their README says "3 % finger
# velocity" and "4th-order 10 Hz Butterworth"; their Finger Velocity column is instead, on all
# 160 forward reaches of its 16 participants (github.com/MiaH-kin/UE_ADLdatabase), the lab-frame
# 3-D speed of the fingertip marker after a 4th-order zero-phase Butterworth whose cut-off is
# 2.24 Hz, applied to the whole recording (least-squares fit per trial: 2.19-2.28 Hz, residual
# under 0.5 % of the peak), and their rows begin and end at the first and last frame at or above
# 5 % of its peak (median first/last row 5.2 % of the peak, the frames outside 4.1/4.6 %).
# bench/ue_adl_agreement.py measures both.
ONSET_RULES = ("paper", "ue-adl")
UE_ADL_CUTOFF_HZ = 2.24
UE_ADL_ORDER = 4
SUBMOVEMENT_PROMINENCE = 0.1  # a speed peak rising 10 % of the main peak above its dips
UE_ADL_AMBIGUITY_S = 0.25  # returns to the level this close to a bound make it ambiguous
PLATEAU_BAND, PLATEAU_S = 1.25, 0.05  # as does a speed within level/1.25..level*1.25 for 50 ms
NOISY_MARKER_M = 1e-3  # white noise this large puts the filtered speed at rest near 5 % of a peak


def lowpass(x: np.ndarray, rate: float, cutoff_hz: float, order: int = FILTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (filtfilt doubles the order's roll-off)."""
    return sosfiltfilt(_butter(order, cutoff_hz, rate), x, axis=0)


def white_noise_sd(
    x: np.ndarray, rate: float, cutoff_hz: float, order: int = FILTER_ORDER
) -> float:
    """The sd (per coordinate, x's units) of a white noise on ``x`` (frames × coordinates): the
    residual of the analysis' low-pass, whose variance is a known fraction of the noise's (the
    reach itself has next to nothing above the cut-off).  A median absolute deviation pooled over
    the coordinates, so that gap-filled frames and the filter's end effects do not count."""
    x = np.asarray(x, dtype=float)
    edge = min(len(x) // 4, int(np.ceil(3 * rate / cutoff_hz)))
    resid = (x - lowpass(x, rate, cutoff_hz, order))[edge : len(x) - edge]
    if resid.size == 0:
        return 0.0
    mad = float(np.median(np.abs(resid - np.median(resid, axis=0))))
    return 1.4826 * mad / np.sqrt(_residual_share(order, cutoff_hz, rate))


def noise_notes(finger_sd: float, cutoff_hz: float, threshold: float) -> list[str]:
    """The analysis note on a fingertip whose white noise (m) can move the bounds."""
    if finger_sd < NOISY_MARKER_M:
        return []
    return [
        f"white marker noise of {1e3 * finger_sd:.1f} mm on the fingertip (the {cutoff_hz:g} Hz "
        f"low-pass's residual), enough to move the {100 * threshold:g} % onset and offset from "
        "trial to trial; the IOC measures its predictions with the same noise"
    ]


@lru_cache(maxsize=32)
def _residual_share(order: int, cutoff_hz: float, rate: float) -> float:
    """Variance of white noise left by x - filtfilt(x), as a fraction of its own: the mean of
    (1 - |H(f)|^2)^2 over [0, rate/2] (filtfilt's gain is |H|^2)."""
    _, h = sosfreqz(_butter(order, cutoff_hz, rate), worN=4096, fs=rate)
    return float(np.mean((1.0 - np.abs(h) ** 2) ** 2))


@lru_cache(maxsize=32)
def _butter(order: int, cutoff_hz: float, rate: float) -> np.ndarray:
    return butter(order, cutoff_hz, fs=rate, output="sos")


def movement_bounds(
    speed: np.ndarray, rate: float, threshold: float, *, frames: bool = False
) -> tuple[float, float]:
    """Onset and offset (s): where the speed crosses ``threshold`` × peak around the peak.

    The crossing times are interpolated linearly between frames, so the duration is not
    quantised to the frame period; ``frames=True`` returns instead the first and the last frame
    at or above the level (a database that keeps whole frames, e.g. UE-ADL's rows).  A speed
    above the level from the first (or to the last) frame gives the recording's start (end).
    """
    i_peak = int(np.argmax(speed))
    level = threshold * speed[i_peak]
    below = speed < level
    before = np.flatnonzero(below[:i_peak])
    after = np.flatnonzero(below[i_peak:]) + i_peak
    i0 = int(before[-1]) if before.size else None
    i1 = int(after[0]) if after.size else None
    if frames:
        first = i0 + 1 if i0 is not None else 0
        last = i1 - 1 if i1 is not None else len(speed) - 1
        return first / rate, last / rate

    def cross(a: int, b: int) -> float:
        va, vb = speed[a], speed[b]
        return (a + (level - va) / (vb - va)) / rate if vb != va else a / rate

    onset = cross(i0, i0 + 1) if i0 is not None else 0.0
    offset = cross(i1 - 1, i1) if i1 is not None else (len(speed) - 1) / rate
    return onset, offset


def _excursion(
    speed: np.ndarray, bound: int, level: float, step: int
) -> tuple[int, float, float] | None:
    """The nearest frame at or above ``level`` beyond ``bound`` (step -1: before it, +1: after),
    the top of that excursion and the lowest speed between the bound and it."""
    n = len(speed)
    outside = np.arange(bound - 1, -1, -1) if step < 0 else np.arange(bound + 1, n)
    hits = outside[speed[outside] >= level]
    if hits.size == 0:
        return None
    j = int(hits[0])
    k = j
    while 0 <= k + step < n and speed[k + step] >= level:
        k += step
    lo, hi = sorted((j, k))
    between = speed[min(j, bound) : max(j, bound) + 1]
    return j, float(speed[lo : hi + 1].max()), float(between.min())


def bounds_notes(
    speed: np.ndarray,
    rate: float,
    threshold: float,
    onset: float,
    offset: float,
    *,
    ambiguity_window: float | None = None,
) -> list[str]:
    """What makes a reach's bounds or speed profile unusual, for the analysis notes.

    ``speed`` (per frame) is the fingertip speed of the analysis.  Flags a recording that
    starts or ends in motion; a sub-movement before the onset or after the offset (the speed
    back above the level and rising SUBMOVEMENT_PROMINENCE × peak above its dip: a corrective
    movement left out of the analysed one); and more than one speed peak of that prominence
    within the bounds (a pause or a corrective sub-movement: not a single stroke).  With
    ``ambiguity_window`` (s), also any return to the level that close to a bound: a rule taking
    that crossing instead (the UE-ADL rows sometimes do) would move the bound by that much.
    """
    notes: list[str] = []
    n = len(speed)
    peak = float(speed.max())
    level = threshold * peak
    pct = f"{100 * threshold:g} %"
    i0 = min(n - 1, math.ceil(onset * rate - 1e-9))  # first frame inside the movement
    i1 = max(i0, math.floor(offset * rate + 1e-9))  # last frame inside

    def share(x: float) -> str:
        return f"{100 * x / peak:.0f} %"

    if speed[0] >= level and i0 == 0:
        notes.append(
            f"the recording starts in motion ({share(speed[0])} of the peak speed at the first "
            f"frame, above {pct}): the onset is the first frame and the movement's start is "
            "missing"
        )
    if speed[-1] >= level and i1 == n - 1:
        notes.append(
            f"the recording ends in motion ({share(speed[-1])} of the peak speed at the last "
            f"frame, above {pct}): the offset is the last frame and the movement's end is missing"
        )
    for name, bound, step, t_bound in (("onset", i0, -1, onset), ("offset", i1, 1, offset)):
        found = _excursion(speed, bound, level, step)
        where, shift = ("before", "earlier") if step < 0 else ("after", "later")
        if found is not None:
            j, top, dip = found
            gap = abs(j / rate - t_bound)
            if top - dip >= SUBMOVEMENT_PROMINENCE * peak:
                notes.append(
                    f"sub-movement {where} the {name}: {gap:.2f} s {where} it the speed rises "
                    f"again to {share(top)} of the peak (from a dip to {share(dip)}): left out "
                    "of the analysed movement"
                )
                continue
            if ambiguity_window is not None and gap <= ambiguity_window:
                notes.append(
                    f"ambiguous {name}: {gap:.2f} s {where} it the speed is back at the {pct} "
                    f"level (up to {share(top)} of the peak, from a dip to {share(dip)}); a rule "
                    f"taking that crossing would move the {name} {gap:.2f} s {shift}"
                )
                continue
        if ambiguity_window is not None:
            near = (speed >= level / PLATEAU_BAND) & (speed <= level * PLATEAU_BAND)
            a = b = bound
            while a > 0 and near[a - 1]:
                a -= 1
            while b < n - 1 and near[b + 1]:
                b += 1
            if near[bound] and (b - a) / rate >= PLATEAU_S:
                notes.append(
                    f"ambiguous {name}: the speed stays within {100 * (PLATEAU_BAND - 1):.0f} % "
                    f"of the {pct} level for {(b - a) / rate:.2f} s around it (a slow or "
                    f"hesitant {'start' if step < 0 else 'stop'}): its time is uncertain by as "
                    "much"
                )
    inside = speed[i0 : i1 + 1]
    peaks, _ = find_peaks(inside, prominence=SUBMOVEMENT_PROMINENCE * peak)
    if len(peaks) > 1:
        dips = [float(inside[a:b].min()) for a, b in itertools.pairwise(peaks)]
        notes.append(
            f"{len(peaks)} speed peaks within the movement (at "
            + ", ".join(f"{(i0 + k) / rate - onset:.2f}" for k in peaks)
            + " s from the onset; "
            + ", ".join(share(float(inside[k])) for k in peaks)
            + " of the peak, dips to "
            + ", ".join(share(d) for d in dips)
            + "): a pause or a corrective sub-movement, not a single stroke"
        )
    return notes

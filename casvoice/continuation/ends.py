"""Where a branch of orbits on a level section must move its section, and where it ends
physically (issue 19 item 4): shared by the glottis' branch (:mod:`.level_section`) and the
coupled model's (:mod:`.coupled_branch`).

* **The section's margin.** The map on Σ_L = {ΔW1 = L, rising} is smooth only while L lies
  well inside the orbit's range of ΔW1: as the largest ΔW1 on the orbit comes down to L (or
  the smallest rises to it, or to the crossing's re-arm), the orbit touches the section, the
  crossing time's derivative grows without bound (∝ 1/(dΔW1/dt) at the crossing) and so do
  the map's Jacobian and its multipliers; the corrector then fails at every step size.
  Measured on set 2 (docs/continuation.md): its "second fold" and the stop past it are
  this, max ΔW1 = L to 1e-7 m, no mode switch on those orbits. :func:`margin` is the
  distance of L (and the re-arm) from the extremes as a share of the range; a branch moves
  to a new level (the orbit's mid-range) at the first point where it falls below
  :data:`RELEVEL_MARGIN`, before the section degenerates.
* **The Hopf end.** Where the oscillation's amplitude A = max ΔW1 − min ΔW1 goes to zero
  the orbit collapses onto the steady state: a Hopf point, the branch's physical end.
  Near it A² is linear in the parameter, A² ≈ c (μ − μ_H); :class:`HopfWatch` ends the
  branch once A has fallen below :data:`HOPF_AMPLITUDE` of the largest amplitude seen on it
  and the last four points' A² fall, linearly (three slopes within 40 %), to zero ahead:
  μ_H is then the zero of the line through the last two (within three steps of the last).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import LevelLostError
from .arclength import ContinuationError

#: The least distance (as a share of max ΔW1 − min ΔW1 on the orbit) of the section level
#: from the orbit's extremes, and of the re-arm from its minimum, before the branch moves
#: to the orbit's mid-range. Set 2's branch lost its section at a margin of 0 (the level at
#: the maximum) after its margin had fallen through 0.3 over ~10 points.
RELEVEL_MARGIN = 0.2
#: The amplitude, as a share of the largest on the branch, below which a shrinking
#: oscillation whose A² falls linearly to zero is taken to end at a Hopf point. At 10 %
#: set 2's unstable branch past its torus (A² still curving) was ended 4 mm before the
#: orbits did.
HOPF_AMPLITUDE = 0.02
#: The largest relative change of the period between consecutive points of a coupled
#: branch (:func:`period_jump`).
MAX_PERIOD_CHANGE = 0.05


def period_jump(t0: float, t1: float, what: str = "period",
                why: str = "another orbit, not the branch",
                limit: float = MAX_PERIOD_CHANGE) -> str | None:
    """A rejection message if the period ``t1`` (s) differs from ``t0`` by more than
    ``limit`` (relative), else None: a corrector that converged onto another orbit (one that
    crosses the section only every k-th period, say)."""
    if abs(t1 - t0) > limit * t0:
        return f"the {what} jumped from {t0 * 1e3:.4g} to {t1 * 1e3:.4g} ms: {why}"
    return None


def margin(min_dW1: float, max_dW1: float, level: float, rearm: float | None = None) -> float:
    """The section's margin on an orbit whose ΔW1 spans [min_dW1, max_dW1] (m): the least of
    (max − L), (L − min) and, with ``rearm``, (rearm − min), over (max − min). Negative when
    the orbit no longer spans the level."""
    span = max_dW1 - min_dW1
    if not span > 0:
        return -math.inf
    gaps = [max_dW1 - level, level - min_dW1]
    if rearm is not None:
        gaps.append(rearm - min_dW1)
    return float(min(gaps) / span)


@dataclass
class HopfWatch:
    """The amplitude of the orbits along a branch, point by point (:meth:`add`), and whether
    they end at a Hopf point (:meth:`end`). ``history``: (μ, A) of the points so far."""

    parameter: str = "mu"
    history: list = field(default_factory=list)

    def add(self, mu: float, amplitude: float) -> None:
        """Record a point: the parameter μ and the orbit's amplitude max − min ΔW1 (m)."""
        self.history.append((float(mu), float(amplitude)))

    def estimate(self) -> float | None:
        """μ_H, the zero of A² on the line through the last two points; None without two
        points that differ in μ."""
        if len(self.history) < 2:
            return None
        (m1, a1), (m2, a2) = self.history[-2:]
        if m1 == m2 or a1 == a2:
            return None
        return float(m2 - a2**2 * (m2 - m1) / (a2**2 - a1**2))

    def end(self) -> str | None:
        """A message when the branch has reached its Hopf end (module text), else None."""
        if len(self.history) < 4:
            return None
        largest = max(a for _, a in self.history)
        (m0, a0), (m1, a1), (m2, a2), (m3, a3) = self.history[-4:]
        if not (a3 < HOPF_AMPLITUDE * largest and a3 < a2 < a1 < a0):
            return None
        if not ((m1 - m0) * (m2 - m1) > 0 and (m2 - m1) * (m3 - m2) > 0):
            return None  # the parameter turned: not A² ∝ μ − μ_H
        # A² linear in μ: the slopes of the last three intervals agree to 40 %
        k = [(b**2 - a**2) / (n - m) for (m, a), (n, b) in
             zip(self.history[-4:-1], self.history[-3:])]
        if not all(0.7 < k[i + 1] / k[i] < 1.4 for i in range(2)):
            return None
        mu_h = self.estimate()
        step = abs(m3 - m2)
        if mu_h is None or (mu_h - m3) * (m3 - m2) < 0 or abs(mu_h - m3) > 3 * step:
            return None
        return (f"the oscillation's amplitude (max − min ΔW1) fell to {a3 * 1e6:.4g} µm, "
                f"{100 * a3 / largest:.2g} % of its largest on the branch, with A² falling "
                f"linearly to zero at {self.parameter} ≈ {mu_h:.8g}: the orbit collapses onto "
                "the steady state there (a Hopf point), the branch's end")


def orient(null: np.ndarray, forward: np.ndarray, probe) -> np.ndarray:
    """The unit null vector ``null`` of a branch's Jacobian, signed to go on the way the
    branch went: ``probe(d)`` gives the change of section-independent quantities (the
    parameter and the period, scaled) along d; ``forward`` is that change along the last
    tangent on the old section. On a new section the state's coordinates differ, so the
    old tangent cannot orient the new one; the parameter alone cannot at a fold."""
    return null if float(np.dot(probe(null), forward)) >= 0 else -null


def join_segment(whole, segment, points, max_steps: int, ended: dict, hopf) -> bool:
    """Append one section's ``segment`` (a :class:`~.arclength.Branch`; its ``points`` that
    are new) to the ``whole`` branch, which takes the segment's stop, and say whether the
    branch ended there at a Hopf point (``ended["hopf"]``: the whole branch then ends
    ``hopf`` at ``hopf.estimate()``). ``max_steps`` counts over every section, not one's."""
    whole.points += points
    whole.events += segment.events
    whole.stopped, whole.message, whole.error = segment.stopped, segment.message, segment.error
    whole.end_mu = segment.end_mu
    if segment.stopped == "max_steps":
        whole.message = f"max_steps = {max_steps} steps taken"
    if "hopf" in ended:
        whole.stopped, whole.message, whole.error = "hopf", ended["hopf"], None
        whole.end_mu = hopf.estimate()
        return True
    return False


def relevel_point(segment, ended: dict, relevels: int, max_relevels: int):
    """The point where the section moves next, or None when the branch ends: the point that
    came too near the orbit's extremes (``ended["relevel"]``), or the segment's last point
    where its level was lost (a ``ds_min`` stop whose cause is a
    :class:`~casvoice.errors.LevelLostError`), while ``relevels < max_relevels``."""
    if "relevel" in ended:
        return ended["relevel"]
    lost = isinstance(getattr(segment.error, "cause", None), LevelLostError)
    if (segment.stopped == "ds_min" and lost and relevels < max_relevels
            and len(segment.points) >= 2):
        return segment.points[-1]
    return None


def section_stuck(whole, ended: dict, where: str, exc: Exception) -> None:
    """The section could not be moved (``exc``) at ``where`` (the parameter's value, as
    text): where it was due to move (``ended["relevel"]``), the ``whole`` branch stops
    ``ds_min`` saying why; otherwise it keeps the stop of its last segment."""
    if "relevel" in ended:
        whole.stopped, whole.message = "ds_min", (
            f"the section could not move off the orbit's extremes at {where}: {exc}")
        whole.error = ContinuationError(whole.message, cause=exc)

"""Transitions between neighbouring sub-regions through safety zones (paper 4.3).

The paper's procedure, as NOTES.md reads it, for a move from sub-region X to its
neighbour Y through the safety zone Sf of the pair:

* Sf inside X: if the current point already lies in Sf, one step iterating Y; otherwise
  one step iterating Sf, then one step iterating Y (1 or 2 steps);
* Sf inside Y: one step iterating Sf; the point lands in Sf, which is part of Y, and the
  coverage of Y goes on from there (1 step).

NT counts these steps. The paper's safety zone is the cell S_x between the cut lines
through the ends of the shared edge, in whichever region is wider than that edge.

Generalization to neighbours that share only part of an edge (the portal P, with
cross-range [lo, hi]). Write R|P for region R cut to P's cross-range: the part of R
between the two lines through P's ends, perpendicular to P. R|P is a rectangle, it is
free (it is part of R), and X|P and Y|P lie on opposite sides of P with the same
cross-range, so their union U = X|P + Y|P is one rectangle, free, hence convex and
obstacle-free. The rule:

* if X = X|P (X is no wider than the portal): Sf = Y|P, inside Y. The step iterating Sf
  goes from a point of X = X|P to a point of Y|P: both lie in U, so the segment does.
* otherwise: Sf = X|P, inside X, and the landing set is L = Y|P (Y cut to the portal,
  instead of all of Y). The step iterating Sf starts and ends in X, which is convex and
  free; the step iterating L starts in Sf = X|P and ends in Y|P, both in U. When the point
  is already in Sf, the single step iterating L is safe for the same reason.

Every transition segment therefore lies inside one convex obstacle-free rectangle (X or
U), and no transition takes more than two steps. In the paper's case the rule gives
exactly its four safety zones (Tables 2-3), and the cut changes nothing there because the
narrower region of every pair spans its whole portal.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from chaosmission.planning.chaos import DEFAULT_K, iterate
from chaosmission.planning.decomposition import Decomposition, Portal, Rect


@dataclass(frozen=True)
class SafetyZone:
    """A safety zone Sf: a free rectangle inside ``host`` next to the portal of a pair."""

    pair: tuple[int, int]
    host: int
    rect: Rect


@dataclass(frozen=True)
class Transition:
    """How to move from sub-region ``source`` to ``target``.

    ``landing`` is where the last step lands: the safety zone itself when it lies in the
    target, else the target cut to the portal.
    """

    source: int
    target: int
    zone: SafetyZone
    landing: Rect

    @property
    def zone_in_source(self) -> bool:
        """True when the safety zone lies in the region being left (1 or 2 steps)."""
        return self.zone.host == self.source


def cut_to_portal(rect: Rect, portal: Portal) -> Rect:
    """The part of ``rect`` between the lines through the portal's ends."""
    if portal.axis == "u":
        return Rect(rect.u0, max(rect.v0, portal.lo), rect.u1, min(rect.v1, portal.hi))
    return Rect(max(rect.u0, portal.lo), rect.v0, min(rect.u1, portal.hi), rect.v1)


def plan_transition(decomposition: Decomposition, source: int, target: int) -> Transition:
    """The safety zone and landing set for a move between two neighbours."""
    portal = decomposition.portal(source, target)
    src = decomposition.subregions[source].rect
    dst = decomposition.subregions[target].rect
    src_cut, dst_cut = cut_to_portal(src, portal), cut_to_portal(dst, portal)
    pair = (portal.a, portal.b)
    if src_cut == src:
        zone = SafetyZone(pair, target, dst_cut)
        return Transition(source, target, zone, dst_cut)
    return Transition(source, target, SafetyZone(pair, source, src_cut), dst_cut)


Step = Callable[[Rect, tuple[float, float]], tuple[float, float]]


def paper_step(k: float = DEFAULT_K) -> Step:
    """The paper's step into a rectangle: iterate it from the current point."""
    return lambda rect, point: iterate(rect, point, k)


def transition_steps(transition: Transition, point: tuple[float, float],
                     step: Step) -> list[tuple[float, float]]:
    """The 1 or 2 waypoints that carry ``point`` from the source into the target.

    ``step(rect, point)`` picks the next waypoint inside ``rect``; any point of it is safe,
    so the safety argument above holds for every step rule.
    """
    zone = transition.zone.rect
    if not transition.zone_in_source:
        return [step(zone, point)]
    steps = []
    if not zone.contains(point[0], point[1]):
        point = step(zone, point)
        steps.append(point)
    steps.append(step(transition.landing, point))
    return steps

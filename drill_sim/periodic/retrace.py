"""When a periodic branch repeats orbits already found: phase-independent signatures.

A continued periodic branch can run onto orbits it or another branch has already
computed, and every further point then repeats one (the full model's diagram lost a
third of its periodic points that way, issue 12):

1. **period-doubling junction**: a branch of period 2T meets, at that orbit's period
   doubling, the branch of period T run twice. In the 2T problem the junction is a
   pitchfork whose two arms are the same orbit shifted by T (x(t) and x(t + T)): a
   branch that goes through it turns onto the half-period-shifted copy of itself and
   walks back down. Detected by the half-period gap phi_{T/2}(x) - x (scaled, relative
   to the orbit's size, :attr:`~drill_sim.periodic.orbit.OrbitProfile.half_shift`): it
   shrinks like sqrt|p - p_j| towards the junction and flips sign across it (between
   two points of a branch it otherwise turns only a little), while the whole orbit is
   close to itself shifted by half its period
   (:attr:`~drill_sim.periodic.orbit.OrbitProfile.half_distance`; the gap at the start
   alone can be small elsewhere, e.g. at the start of a stick phase of half the period).
2. **back onto itself**: a point repeats one of the same branch further back than the
   last few steps (a closed loop, or the shifted copy after a junction).
3. **onto another branch**: a point repeats one of a branch already found, after the
   branch had left it (a branch may start on one: a grazing restart starts at the end of
   the segment before it).

Orbits are compared by a signature that does not depend on where on the orbit the
shooting point lies (:func:`signature`): the parameter, the log of the period, the
extremes of omega_l and of the lateral radius, and the two largest moduli of the
nontrivial Floquet multipliers, each scaled so that 1 is a large difference; a point
*repeats* a branch when its distance to the curve through that branch's signatures (the
parabolas through each three neighbouring points) is below ``REPEAT_TOL``. The
multipliers keep the two arms of a fold apart (one multiplier lies on either side of +1
there), which the other entries alone may not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: distance (signature units) below which an orbit repeats a branch's orbit
REPEAT_TOL = 2e-3
#: a point repeats its own branch only against points at least this far back along the
#: branch (signature arclength; a fold's two arms are as far apart as they are long)
SELF_GAP = 10 * REPEAT_TOL
#: a sign flip of the half-period gap counts as a junction when the smaller of the two
#: half-period distances (relative to the orbit's size) is below this and the two gaps
#: point opposite ways (cosine below ``JUNCTION_COS``); along a branch the gap vector turns
#: continuously, so it flips only through a near-zero gap
JUNCTION_GAP = 0.25
JUNCTION_COS = -0.5
#: scales of the omega_l extremes (rad/s) and of the lateral radius (m)
OMEGA_SCALE = 1.0
RADIUS_SCALE = 1e-3


def _moduli(multipliers) -> list[float]:
    """The two largest moduli of the nontrivial multipliers (the one closest to +1, the
    flow direction, left out), compressed to m / (1 + m) in [0, 1)."""
    mu = np.asarray(multipliers, complex).ravel()
    mu = mu[np.isfinite(mu)]
    if mu.size:
        mu = np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))
    m = sorted(np.abs(mu), reverse=True)[:2]
    m += [0.0] * (2 - len(m))
    return [v / (1.0 + v) for v in m]


def signature(p: float, period: float, omega_l_max: float, omega_l_min: float,
              r_max: float, r_min: float, multipliers, p_span: float) -> np.ndarray:
    """The phase-independent signature of one orbit (module doc); ``p_span``: the
    length of the continuation's parameter range (its unit in the signature)."""
    T = float(period) if period is not None and period > 0 else math.nan
    return np.array([float(p) / max(p_span, 1e-12), math.log(T),
                     omega_l_max / OMEGA_SCALE, omega_l_min / OMEGA_SCALE,
                     (r_max or 0.0) / RADIUS_SCALE, (r_min or 0.0) / RADIUS_SCALE,
                     *_moduli(multipliers)])


def branch_signatures(branch, p_span: float) -> np.ndarray:
    """Signatures (points x entries) of a :class:`~drill_sim.continuation.results.Branch`."""
    return np.array([signature(pt.p, pt.period, pt.omega_l_max, pt.omega_l_min, pt.r_max,
                               pt.r_min, pt.multipliers, p_span) for pt in branch.points]
                    ).reshape(len(branch.points), -1)


def polyline_distance(s: np.ndarray, Q: np.ndarray) -> tuple[float, int]:
    """Distance of signature ``s`` to the polyline through the rows of ``Q``, and the
    index of the nearest segment's first point (a single point counts as a polyline)."""
    if not len(Q):
        return math.inf, -1
    ok = np.all(np.isfinite(Q), axis=1)
    if not np.all(np.isfinite(s)) or not ok.any():
        return math.inf, -1
    if len(Q) == 1:
        return float(np.linalg.norm(s - Q[0])) if ok[0] else math.inf, 0
    A, B = Q[:-1], Q[1:]
    d = B - A
    L = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", s - A, d) / L, 0.0, 1.0)
    dist = np.linalg.norm(A + t[:, None] * d - s, axis=1)
    dist[~(ok[:-1] & ok[1:])] = math.inf
    # a branch's points lie on a curve, the polyline cuts its bends: near segments are
    # measured again against the parabolas through them and a neighbouring point
    for i in np.flatnonzero(dist < CURVE_WINDOW * REPEAT_TOL):
        for j in (i - 1, i):
            if 0 <= j and j + 2 < len(Q) and np.all(ok[j:j + 3]):
                dist[i] = min(dist[i], float(np.min(np.linalg.norm(
                    _parabola(Q[j:j + 3]) - s, axis=1))))
    k = int(np.argmin(dist))
    return float(dist[k]), k


#: polyline distances (in REPEAT_TOL) within which the curve through the points decides
CURVE_WINDOW = 50
_S = np.linspace(0.0, 1.0, 129)


def _parabola(P: np.ndarray) -> np.ndarray:
    """Points of the parabola through the rows P0, P1, P2 (parametrised by chord length,
    so unevenly spaced points are followed too), from P0 to P2."""
    t1 = float(np.linalg.norm(P[1] - P[0]))
    t2 = t1 + float(np.linalg.norm(P[2] - P[1]))
    if not (t1 > 0 and t2 > t1):
        return P
    t = _S * t2
    L0 = (t - t1) * (t - t2) / (t1 * t2)
    L1 = t * (t - t2) / (t1 * (t1 - t2))
    L2 = t * (t - t1) / (t2 * (t2 - t1))
    return L0[:, None] * P[0] + L1[:, None] * P[1] + L2[:, None] * P[2]


@dataclass
class Known:
    """A branch to compare against: its signatures and a name for the messages."""

    name: str
    signatures: np.ndarray
    #: the branch this one was restarted from (a grazing): a start on it is expected
    predecessor: bool = False


@dataclass
class RetraceCheck:
    """The three checks of the module doc for one segment of a branch being continued.

    ``known``: the branches to compare against (found before, or earlier segments of the
    same continuation); ``p_span``: the range length. Feed each new point with
    :meth:`check` (``None``: go on; else ``(reason, keep)``: end the segment, keeping the
    point if ``keep``) and, if it goes on, :meth:`accept`."""

    known: list[Known]
    p_span: float
    signatures: list = field(default_factory=list)    #: accepted points of this segment
    half: list = field(default_factory=list)          #: their half-period gap vectors
    half_distance: list = field(default_factory=list)  #: and half-period distances
    arclength: list = field(default_factory=list)     #: cumulative, signature units
    on: set = field(default_factory=set)              #: known branches we are on now

    def start(self, sig: np.ndarray) -> str | None:
        """Why a segment starting at ``sig`` should not be continued (it lies on a
        branch found before that is not its predecessor), else None."""
        for k in self.known:
            d, i = polyline_distance(sig, k.signatures)
            if d < REPEAT_TOL:
                if k.predecessor:
                    self.on.add(k.name)
                else:
                    return (f"the start lies on {k.name} (signature distance {d:.2g}, "
                            f"near its point {i}): not continued")
        return None

    def check(self, sig: np.ndarray, half_shift=None, half_distance: float = math.nan,
              depth: int = 0) -> tuple[str, bool] | None:
        """Why the branch should end at this new point (see the class doc):
        ``half_shift``, ``half_distance``: the orbit's half-period gap at its start and its
        distance to itself shifted by half its period
        (:class:`~drill_sim.periodic.orbit.OrbitProfile`); ``depth`` > 0: a doubled
        branch (its own junction, where it was born, is no stop)."""
        if self.half and half_shift is not None and self.half[-1] is not None:
            prev, prev_distance = self.half[-1], self.half_distance[-1]
            a, b = float(np.linalg.norm(prev)), float(np.linalg.norm(half_shift))
            cos = float(np.dot(prev, half_shift)) / max(a * b, 1e-300)
            # close to a half-period orbit all along (not only at t = 0), and flipped
            near = min(prev_distance, half_distance) < JUNCTION_GAP
            if near and cos < JUNCTION_COS:
                return (f"period-doubling junction: the orbit closes after half its period "
                        f"near here (half-period distance {prev_distance:.2g} before, "
                        f"{half_distance:.2g} after, the gap at the start flipped): the "
                        "branch meets the branch of half its period at that branch's "
                        "period doubling and would turn onto its own half-period-shifted "
                        "copy", False)
        if depth == 0 and half_distance < 1e-6:
            return ("period-doubling junction: the orbit closes after half its period "
                    f"(half-period distance {half_distance:.2g}): the branch has run onto "
                    "the branch of half its period", False)
        if self.signatures:
            step = float(np.linalg.norm(sig - self.signatures[-1]))
            total = self.arclength[-1] + step
            far = [i for i, s in enumerate(self.arclength) if total - s >= SELF_GAP]
            if len(far) >= 1:
                upto = far[-1] + 1
                d, i = polyline_distance(sig, np.array(self.signatures[:upto]))
                if d < REPEAT_TOL:
                    return (f"the branch comes back onto itself (signature distance "
                            f"{d:.2g} to its point {i}): every further point would repeat "
                            "one already found", False)
        for k in self.known:
            d, i = polyline_distance(sig, k.signatures)
            if d < REPEAT_TOL:
                if k.name not in self.on:
                    return (f"the branch runs onto {k.name} (signature distance {d:.2g}, "
                            f"near its point {i}): the rest of it is known", True)
            else:
                self.on.discard(k.name)
        return None

    def accept(self, sig: np.ndarray, half_shift, half_distance: float = math.nan) -> None:
        if self.signatures:
            self.arclength.append(self.arclength[-1]
                                  + float(np.linalg.norm(sig - self.signatures[-1])))
        else:
            self.arclength.append(0.0)
        self.signatures.append(sig)
        self.half.append(None if half_shift is None else np.asarray(half_shift, float))
        self.half_distance.append(float(half_distance))
        for k in self.known:
            if polyline_distance(sig, k.signatures)[0] < REPEAT_TOL:
                self.on.add(k.name)


def runs_onto(branches, others, p_span: float) -> bool:
    """Whether any of ``branches`` (in the order a continuation produced them) would
    have been ended or not started by the checks against ``others`` (branches it was not
    given): a start on one of them, or a point where it runs onto one after being off it.
    A continuation given ``others`` too would have computed something else then; one
    that is not affected by them computes the same points."""
    known = [Known(f"other {i}", branch_signatures(b, p_span))
             for i, b in enumerate(others) if b.kind == "periodic" and b.points]
    if not known:
        return False
    for b in branches:
        sigs = branch_signatures(b, p_span)
        if not len(sigs):
            continue
        check = RetraceCheck(known, p_span)
        if check.start(sigs[0]):
            return True
        check.accept(sigs[0], None)
        for sig in sigs[1:]:
            for k in known:
                d, _ = polyline_distance(sig, k.signatures)
                if d < REPEAT_TOL and k.name not in check.on:
                    return True
                if d >= REPEAT_TOL:
                    check.on.discard(k.name)
                else:
                    check.on.add(k.name)
    return False

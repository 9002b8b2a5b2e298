"""Phase 0 search (Sec. IV-B, Algorithm 1): a perimeter sweep, then wind-biased Levy flights.

The caller switches to Phase 1 (plume detected and an estimate available); this module only flies.
"""
from __future__ import annotations

import math

import numpy as np

from ..config import SearchConfig

__all__ = ["SWEEP", "LEVY", "levy_lengths", "levy_cdf", "Phase0Search"]

SWEEP, LEVY = 0, 1


def levy_lengths(rng: np.random.Generator, n: int, mu: float, l_min: float, l_max: float) -> np.ndarray:
    """n leg lengths from the truncated power law p(l) ~ l^-mu on [l_min, l_max] (inverse CDF)."""
    a, b = l_min ** (1.0 - mu), l_max ** (1.0 - mu)
    return (a + rng.random(n) * (b - a)) ** (1.0 / (1.0 - mu))


def levy_cdf(l, mu: float, l_min: float, l_max: float) -> np.ndarray:
    """CDF of the truncated power law of ``levy_lengths``."""
    a, b = l_min ** (1.0 - mu), l_max ** (1.0 - mu)
    x = np.clip(np.asarray(l, dtype=float), l_min, l_max)
    return (a - x ** (1.0 - mu)) / (a - b)


class Phase0Search:
    """Phase 0 velocities for ``nworld`` drones.

    Sweep: fly to the corner of the rectangle [inset, L - inset]^2 (at the search altitude) nearest
    to the start, then counter-clockwise through the other three and back to it. A corner is
    reached within one step (v_max dt); a side that takes longer than its step budget (an obstacle
    in the way) is abandoned for the next corner.

    Levy flights (inside the same rectangle, at the search altitude): each leg has a length drawn
    from the truncated power law of ``levy_lengths`` and a heading upwind (against the horizontal
    wind measured when the leg starts) +- zigzag_deg, the sign alternating leg by leg (crosswind
    casting), plus von Mises(0, heading_kappa) noise; in a calm (|u_h| < calm_wind) headings are
    uniform. A leg is cut where it would leave the rectangle; a heading with less than levy_min of
    room is redrawn (max_redraws times, then the leg heads for the rectangle centre). A leg ends
    when its length is covered (horizontal distance from its start) or its step budget is spent.

    Randomness: world w draws from default_rng([seed, w]) (or [seeds[w], w] after a seeded reset).
    Logging: ``phase`` (SWEEP / LEVY), ``waypoint``, ``legs``, ``leg_heading`` [rad], ``leg_length``
    (as flown, after cutting), ``leg_drawn`` (from the power law), ``leg_covered`` [m], or ``info()``.
    """

    def __init__(self, cfg: SearchConfig = SearchConfig(), nworld: int = 1, domain=(256.0, 128.0, 128.0),
                 flight_band=(4.0, 60.0), seed: int = 0):
        self.cfg = cfg
        self.nworld = n = int(nworld)
        self.lo = np.array([cfg.inset, cfg.inset])
        self.hi = np.array([domain[0] - cfg.inset, domain[1] - cfg.inset], dtype=float)
        if not np.all(self.hi > self.lo):
            raise ValueError(f"inset = {cfg.inset} leaves no search rectangle in domain = {tuple(domain)}; "
                             f"need inset < {min(domain[:2]) / 2}")
        if not flight_band[0] < flight_band[1]:
            raise ValueError(f"flight_band = {tuple(flight_band)} must satisfy flight_band[0] < flight_band[1]")
        self.altitude = float(np.clip(cfg.altitude, flight_band[0], flight_band[1]))
        (x0, y0), (x1, y1) = self.lo, self.hi
        self.corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])     # counter-clockwise
        self.centre = 0.5 * (self.lo + self.hi)
        self._rngs = [np.random.default_rng([int(seed), w]) for w in range(n)]
        self.phase = np.full(n, SWEEP)
        self.waypoints = np.zeros((n, 5, 3))
        self.waypoint = np.zeros(n, dtype=np.int64)
        self.legs = np.zeros(n, dtype=np.int64)
        self.leg_start = np.zeros((n, 3))
        self.leg_heading = np.zeros(n)
        self.leg_length = np.zeros(n)
        self.leg_drawn = np.zeros(n)
        self.leg_covered = np.zeros(n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._budget = np.zeros(n, dtype=np.int64)
        self._zig = np.ones(n)
        self._need_leg = np.zeros(n, dtype=bool)
        self._ready = np.zeros(n, dtype=bool)

    # --- bookkeeping ---
    def _leg_budget(self, length) -> np.ndarray:
        cfg = self.cfg
        return np.ceil(cfg.leg_timeout_factor * np.asarray(length) / (cfg.v_max * cfg.dt)).astype(np.int64) \
            + cfg.leg_timeout_slack

    def reset(self, r0, worlds=None, seeds=None) -> None:
        """Start the search of the given worlds (index array or bool mask; None: all) from r0 (W, 3).
        r0 and seeds (optional ints, (W,)) are full-length; only the rows of ``worlds`` are used.
        Without seeds a world's random stream continues (the next episode differs)."""
        r0 = np.asarray(r0, dtype=float)
        if r0.shape != (self.nworld, 3) or not np.all(np.isfinite(r0)):
            raise ValueError(f"r0 has shape {r0.shape} (or non-finite values), expected finite ({self.nworld}, 3)")
        idx = np.arange(self.nworld) if worlds is None else np.arange(self.nworld)[worlds]
        for w in idx:
            if seeds is not None:
                self._rngs[w] = np.random.default_rng([int(np.asarray(seeds)[w]), int(w)])
            self._zig[w] = self._rngs[w].choice([-1.0, 1.0])
        self.legs[idx] = 0
        self.leg_start[idx] = r0[idx]
        self.leg_covered[idx] = 0.0
        self._steps[idx] = 0
        self._ready[idx] = True
        if self.cfg.perimeter_sweep:
            first = np.argmin(np.linalg.norm(self.corners[None] - r0[idx, None, :2], axis=2), axis=1)
            order = (first[:, None] + np.arange(5)) % 4
            self.waypoints[idx, :, :2] = self.corners[order]
            self.waypoints[idx, :, 2] = self.altitude
            self.phase[idx] = SWEEP
            self.waypoint[idx] = 0
            self._budget[idx] = self._leg_budget(np.linalg.norm(self.waypoints[idx, 0] - r0[idx], axis=1))
            self._need_leg[idx] = False
        else:
            self.phase[idx] = LEVY
            self._need_leg[idx] = True

    def info(self) -> dict:
        """Per-world phase and leg state (copies) for logging."""
        return {k: np.copy(getattr(self, k)) for k in
                ("phase", "waypoint", "legs", "leg_heading", "leg_length", "leg_drawn", "leg_covered")}

    # --- Levy legs ---
    def _room(self, p, heading: float) -> float:
        """Distance from p (2,) along heading to the rectangle's edge (0 if already outside that way)."""
        d = np.array([math.cos(heading), math.sin(heading)])
        t = np.inf
        for k in range(2):
            if d[k] > 1e-12:
                t = min(t, (self.hi[k] - p[k]) / d[k])
            elif d[k] < -1e-12:
                t = min(t, (self.lo[k] - p[k]) / d[k])
        return max(t, 0.0)

    def _draw_leg(self, w: int, r, wind) -> None:
        cfg, rng = self.cfg, self._rngs[w]
        p = r[:2]
        upwind = math.atan2(-wind[1], -wind[0])
        calm = math.hypot(wind[0], wind[1]) < cfg.calm_wind
        for _ in range(cfg.max_redraws):
            if calm:
                heading = rng.uniform(-math.pi, math.pi)
            else:
                heading = upwind + self._zig[w] * math.radians(cfg.zigzag_deg) + rng.vonmises(0.0, cfg.heading_kappa)
            drawn = levy_lengths(rng, 1, cfg.levy_mu, cfg.levy_min, cfg.levy_max)[0]
            room = self._room(p, heading)
            if room >= cfg.levy_min:
                break
        else:
            heading = math.atan2(self.centre[1] - p[1], self.centre[0] - p[0])
            room = self._room(p, heading)
        self.leg_heading[w] = math.atan2(math.sin(heading), math.cos(heading))
        self.leg_drawn[w] = drawn
        self.leg_length[w] = min(drawn, room)
        self.leg_start[w] = r
        self.leg_covered[w] = 0.0
        self._steps[w] = 0
        self._budget[w] = self._leg_budget(self.leg_length[w])
        self._zig[w] = -self._zig[w]
        self.legs[w] += 1
        self._need_leg[w] = False

    # --- one control step ---
    def velocity(self, r, wind) -> np.ndarray:
        """Phase 0 velocity (W, 3), |v| <= v_max, for positions r (W, 3) and measured wind (W, 3)."""
        cfg = self.cfg
        r = np.asarray(r, dtype=float)
        wind = np.asarray(wind, dtype=float)
        for name, a in (("r", r), ("wind", wind)):
            if a.shape != (self.nworld, 3) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} has shape {a.shape} (or non-finite values), "
                                 f"expected finite ({self.nworld}, 3)")
        if not self._ready.all():
            raise RuntimeError(f"reset() worlds {np.flatnonzero(~self._ready).tolist()} before asking for velocities")
        step = cfg.v_max * cfg.dt
        n = np.arange(self.nworld)
        # sweep: advance past reached (or overdue) corners; after the last one, start the Levy flights
        sw = self.phase == SWEEP
        wp = self.waypoints[n, np.minimum(self.waypoint, 4)]
        adv = sw & ((np.linalg.norm(wp - r, axis=1) <= step) | (self._steps >= self._budget))
        self.waypoint[adv] += 1
        self._steps[adv] = 0
        done = adv & (self.waypoint >= 5)
        self.phase[done] = LEVY
        self._need_leg[done] = True
        sw = self.phase == SWEEP
        wp = self.waypoints[n, np.minimum(self.waypoint, 4)]
        self._budget[adv & sw] = self._leg_budget(np.linalg.norm(wp - r, axis=1))[adv & sw]
        target = np.where(sw[:, None], wp, 0.0)
        # Levy: new legs where needed, then fly the current leg
        lv = self.phase == LEVY
        self.leg_covered[lv] = np.linalg.norm(r[lv, :2] - self.leg_start[lv, :2], axis=1)
        new = lv & (self._need_leg | (self.leg_covered >= self.leg_length - 1e-9) | (self._steps >= self._budget))
        for w in np.flatnonzero(new):
            self._draw_leg(int(w), r[w], wind[w])
        ahead = np.clip(self.leg_length - self.leg_covered, 0.0, step)
        heading = np.stack([np.cos(self.leg_heading), np.sin(self.leg_heading)], axis=1)
        levy_target = np.concatenate([r[:, :2] + ahead[:, None] * heading, np.full((self.nworld, 1), self.altitude)], 1)
        target = np.where(lv[:, None], levy_target, target)
        v = (target - r) / cfg.dt
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        v *= np.minimum(1.0, cfg.v_max / np.maximum(speed, 1e-300))
        self._steps += 1
        return v

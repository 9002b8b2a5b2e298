"""Lagrangian Gaussian puffs (paper Sec. II-B): release, transport and the concentration they make.

A continuous leak of rate Q is a train of puffs of mass m_i = Q tau_e, one every tau_e seconds,
exactly on schedule: puff r (r = 0, 1, ...) is released at t = (r + 1) tau_e, with time kept as an
exact fraction, so the emitted mass after T seconds is Q tau_e floor(T / tau_e) with no drift.
Puffs live in a ring buffer of cfg.puff_capacity slots per world; puff r occupies slot r % capacity.
Every array has a leading world axis; everything per step runs in Warp kernels on the device.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import warp as wp

from ..config import ConfigError, PlumeConfig
from ..warp_util import resolve_device
from .grid import sample_vec3

# dt and tau_e are read as the nearest fraction with a denominator up to this bound, so that
# 0.1 s = 1/10 and 1/30 s are exact and release times never drift (ours).
TIME_DENOMINATOR = 1_000_000
# A puff pushed out of an obstacle lands this fraction of the radius outside the surface, so float32
# rounding never leaves it inside (ours).
SURFACE_MARGIN = 1e-4
# Passes of ground reflection + obstacle projection, for puffs pushed from one sphere into another (ours).
PUSH_PASSES = 3
# Puff terms with exponent above this are skipped: exp(-60) ~ 1e-26 is below float32 resolution of
# any sum it could join (ours).
EXP_CUTOFF = 60.0
# Salts that make the puff RNG stream independent of other users of the same episode seed (ours).
PUFF_SEED_SALT = 0x5EED_9F0F


def derive_seeds(seeds, salt: int) -> np.ndarray:
    """Per-world int32 Warp seeds from episode seeds, mixed with a salt (SeedSequence hashing)."""
    seeds = np.asarray(seeds).reshape(-1)
    if seeds.dtype.kind not in "iu":
        raise ConfigError(f"seeds = {seeds.tolist()} must be integers")
    out = [np.random.SeedSequence([int(s) % (1 << 64), salt]).generate_state(1, np.uint32)[0] for s in seeds]
    return np.asarray(out, np.uint32).view(np.int32)


def as_fraction(seconds: float) -> Fraction:
    """A time step as an exact fraction (see TIME_DENOMINATOR)."""
    return Fraction(float(seconds)).limit_denominator(TIME_DENOMINATOR)


@wp.func
def push_out(p: wp.vec3, obstacles: wp.array2d(dtype=wp.vec4), counts: wp.array(dtype=wp.int32),
             world: int) -> wp.vec3:
    """Reflect a point below the ground (z -> -z) and project it out of every obstacle sphere onto
    its surface (horizontally where the radial projection would end below the ground)."""
    q = wp.vec3(p[0], p[1], wp.abs(p[2]))
    for _ in range(PUSH_PASSES):
        for o in range(counts[world]):
            s = obstacles[world, o]
            c = wp.vec3(s[0], s[1], s[2])
            d = q - c
            dist = wp.length(d)
            if dist < s[3]:
                r = s[3] * (1.0 + SURFACE_MARGIN)
                if dist < 1.0e-6:
                    d = wp.vec3(0.0, 0.0, 1.0)
                    dist = 1.0
                radial = c + d * (r / dist)
                if radial[2] >= 0.0:
                    q = radial
                else:
                    dh = wp.vec2(d[0], d[1])
                    lh = wp.length(dh)
                    if lh < 1.0e-6:
                        dh = wp.vec2(1.0, 0.0)
                        lh = 1.0
                    rc = wp.sqrt(wp.max(s[3] * s[3] - d[2] * d[2], 0.0)) * (1.0 + SURFACE_MARGIN)
                    q = wp.vec3(c[0] + dh[0] * rc / lh, c[1] + dh[1] * rc / lh, q[2])
    return q


@wp.kernel
def _step_kernel(pos: wp.array2d(dtype=wp.vec3), age: wp.array2d(dtype=float),
                 active: wp.array2d(dtype=wp.int32), mass: wp.array2d(dtype=float),
                 rid: wp.array2d(dtype=wp.int32),
                 velocity: wp.array4d(dtype=wp.vec3), h: wp.vec3,
                 obstacles: wp.array2d(dtype=wp.vec4), counts: wp.array(dtype=wp.int32),
                 seeds: wp.array(dtype=wp.int32), src_prev: wp.array(dtype=wp.vec3),
                 src_new: wp.array(dtype=wp.vec3), step: int, dt: float, n_prev: int, n_now: int,
                 age_last: float, tau: float, puff_mass: float, jitter: float, ell: wp.vec3,
                 a_b: float, c_b: float):
    """One puff step, Eqs. (k1), (k2), (puff_update), for every (world, slot).

    Releases r in [n_prev, n_now) happen in this step; the newest one mapping to this slot starts at
    the source (lerped to its release time, plus N(0, jitter^2) per axis) and is integrated over
    its own age only. Buoyancy a_b exp(-c_b a) uses the puff's age a, at a + dt/2 in k2 (the
    midpoint of RK2), so its integral a_b / c_b (1 - exp(-c_b a)) is second-order accurate.
    """
    w, s = wp.tid()
    cap = pos.shape[1]
    st = wp.rand_init(seeds[w], step)
    st = wp.rand_init(int(wp.randi(st)), s)
    newest = n_now - 1 - s
    r = -1
    if newest >= 0:
        r = n_now - 1 - (newest % cap)
    x0 = pos[w, s]
    a0 = float(0.0)
    hstep = dt
    if r >= n_prev:
        hstep = age_last + float(n_now - 1 - r) * tau
        frac = 1.0 - hstep / dt
        jx = wp.randn(st)
        jy = wp.randn(st)
        jz = wp.randn(st)
        x0 = wp.lerp(src_prev[w], src_new[w], frac) + jitter * wp.vec3(jx, jy, jz)
        active[w, s] = 1
        mass[w, s] = puff_mass
        rid[w, s] = r
    elif active[w, s] == 0:
        return
    else:
        a0 = age_last + float(n_now - 1 - rid[w, s]) * tau - dt
    k1 = sample_vec3(velocity, w, x0, h) + wp.vec3(0.0, 0.0, a_b * wp.exp(-c_b * a0))
    xm = x0 + (0.5 * hstep) * k1
    k2 = sample_vec3(velocity, w, xm, h) + wp.vec3(0.0, 0.0, a_b * wp.exp(-c_b * (a0 + 0.5 * hstep)))
    ex = wp.randn(st)
    ey = wp.randn(st)
    ez = wp.randn(st)
    eta = wp.vec3(ex, ey, ez)
    x1 = x0 + hstep * k2 + wp.sqrt(hstep) * wp.cw_mul(ell, eta)
    pos[w, s] = push_out(x1, obstacles, counts, w)
    age[w, s] = a0 + hstep


@wp.kernel
def _coef_kernel(age: wp.array2d(dtype=float), active: wp.array2d(dtype=wp.int32),
                 mass: wp.array2d(dtype=float), sigma0_sq: float, kd: wp.vec3,
                 coef: wp.array2d(dtype=wp.vec4)):
    """Per puff: 1 / (2 sigma_alpha^2) per axis and m / ((2 pi)^{3/2} sigma_x sigma_y sigma_z),
    with sigma_alpha^2 = sigma0^2 + 2 K_D,alpha a (Sec. II-B); zero for an empty slot."""
    w, s = wp.tid()
    if active[w, s] == 0:
        coef[w, s] = wp.vec4(0.0)
        return
    a = age[w, s]
    vx = sigma0_sq + 2.0 * kd[0] * a
    vy = sigma0_sq + 2.0 * kd[1] * a
    vz = sigma0_sq + 2.0 * kd[2] * a
    norm = mass[w, s] / (15.749609945722419 * wp.sqrt(vx * vy * vz))  # (2 pi)^{3/2}
    coef[w, s] = wp.vec4(0.5 / vx, 0.5 / vy, 0.5 / vz, norm)


@wp.kernel
def _conc_kernel(points: wp.array2d(dtype=wp.vec3), pos: wp.array2d(dtype=wp.vec3),
                 coef: wp.array2d(dtype=wp.vec4), out: wp.array2d(dtype=float)):
    """Eq. (puff_conc_final) with the ground image G_z, one thread per (world, point)."""
    w, p = wp.tid()
    r = points[w, p]
    total = float(0.0)
    for s in range(pos.shape[1]):
        k = coef[w, s]
        if k[3] > 0.0:
            x = pos[w, s]
            dx = r[0] - x[0]
            dy = r[1] - x[1]
            dz = r[2] - x[2]
            e = dx * dx * k[0] + dy * dy * k[1] + dz * dz * k[2]
            if e < EXP_CUTOFF:
                # (z + z_i)^2 = (z - z_i)^2 + 4 z z_i: the image exponent without overflow
                total += k[3] * (wp.exp(-e) + wp.exp(-(e + 4.0 * r[2] * x[2] * k[2])))
    out[w, p] = total


def concentration(points, puff_pos, puff_sigma, puff_mass, chunk: int = 1 << 22) -> np.ndarray:
    """Float64 reference of Eq. (puff_conc_final): points (P,3), puffs (N,3), sigmas (N,3), masses (N,)
    -> C (P,) [kg/m^3]. Vectorised over chunks of points (chunk bounds the P x N temporaries)."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    xi = np.asarray(puff_pos, np.float64).reshape(-1, 3)
    sig = np.asarray(puff_sigma, np.float64).reshape(-1, 3)
    m = np.asarray(puff_mass, np.float64).reshape(-1)
    norm = m / ((2.0 * np.pi) ** 1.5 * sig.prod(axis=1))
    inv = 0.5 / sig ** 2
    out = np.empty(len(pts))
    step = max(1, chunk // max(len(m), 1))
    for i in range(0, len(pts), step):
        p = pts[i:i + step, None, :]
        d = p - xi[None]
        horiz = d[..., 0] ** 2 * inv[:, 0] + d[..., 1] ** 2 * inv[:, 1]
        gz = np.exp(-d[..., 2] ** 2 * inv[:, 2]) + np.exp(-(p[..., 2] + xi[:, 2]) ** 2 * inv[:, 2])
        out[i:i + step] = (norm * np.exp(-horiz) * gz).sum(axis=1)
    return out


def column_density(xy, puff_pos, puff_sigma, puff_mass, top: float = math.inf) -> np.ndarray:
    """Integral over z in [0, top] of Eq. (puff_conc_final), analytic per puff (image included):
    xy (P,2), puffs as in concentration() -> (P,) [kg/m^2]."""
    pts = np.asarray(xy, np.float64).reshape(-1, 2)
    xi = np.asarray(puff_pos, np.float64).reshape(-1, 3)
    sig = np.asarray(puff_sigma, np.float64).reshape(-1, 3)
    m = np.asarray(puff_mass, np.float64).reshape(-1)
    erf = np.vectorize(math.erf)
    phi = lambda u: 0.5 * (1.0 + erf(u / math.sqrt(2.0)))  # noqa: E731
    z, sz = xi[:, 2], sig[:, 2]
    # Gaussian + image on [0, top]: [Phi((top-z)/s) - Phi(-z/s)] + [Phi((top+z)/s) - Phi(z/s)]
    zfrac = (phi((top - z) / sz) - phi(-z / sz) + phi((top + z) / sz) - phi(z / sz)) if math.isfinite(top) \
        else np.ones_like(z)
    weight = m * zfrac / (2.0 * np.pi * sig[:, 0] * sig[:, 1])
    out = np.empty(len(pts))
    step = max(1, (1 << 22) // max(len(m), 1))
    for i in range(0, len(pts), step):
        d = pts[i:i + step, None, :] - xi[None, :, :2]
        e = 0.5 * (d[..., 0] ** 2 / sig[:, 0] ** 2 + d[..., 1] ** 2 / sig[:, 1] ** 2)
        out[i:i + step] = (weight * np.exp(-e)).sum(axis=1)
    return out


class PointBuffer:
    """Device buffers (nworld, P) for query points and results, reused for each P."""

    def __init__(self, nworld: int, device: str):
        self.nworld = nworld
        self.device = device
        self._arrays = {}

    def get(self, name: str, n: int, dtype) -> wp.array:
        key = (name, n)
        if key not in self._arrays:
            self._arrays[key] = wp.zeros((self.nworld, n), dtype=dtype, device=self.device)
        return self._arrays[key]

    def points(self, points) -> wp.array:
        """Points (numpy (nworld,P,3) or Warp vec3 (nworld,P)) as a device vec3 array (nworld,P)."""
        if isinstance(points, wp.array):
            if points.ndim != 2 or points.shape[0] != self.nworld or points.dtype != wp.vec3:
                raise ConfigError(f"points: Warp array {points.shape} / {points.dtype}, expected vec3 "
                                  f"({self.nworld}, P)")
            return points
        p = np.asarray(points, np.float32)
        if p.ndim != 3 or p.shape[0] != self.nworld or p.shape[2] != 3:
            raise ConfigError(f"points has shape {p.shape}, expected ({self.nworld}, P, 3)")
        buf = self.get("points", p.shape[1], wp.vec3)
        buf.assign(p)
        return buf


class PuffSet:
    """The puffs of nworld independent plumes (Sec. II-B), in Warp arrays of shape (nworld, capacity):
    ``pos`` vec3 [m], ``age`` [s], ``active`` int32, ``mass`` [kg]."""

    def __init__(self, cfg: PlumeConfig, nworld: int = 1, device: str = "cpu"):
        if int(nworld) < 1:
            raise ConfigError(f"nworld = {nworld!r} must be >= 1")
        self.cfg = cfg
        self.nworld = int(nworld)
        self.device = resolve_device(device)
        self.capacity = cfg.puff_capacity
        shape = (self.nworld, self.capacity)
        d = self.device
        self.pos = wp.zeros(shape, dtype=wp.vec3, device=d)
        self.age = wp.zeros(shape, dtype=float, device=d)
        self.active = wp.zeros(shape, dtype=wp.int32, device=d)
        self.mass = wp.zeros(shape, dtype=float, device=d)
        self._rid = wp.zeros(shape, dtype=wp.int32, device=d)
        self._coef = wp.zeros(shape, dtype=wp.vec4, device=d)
        self._seeds = wp.zeros(self.nworld, dtype=wp.int32, device=d)
        self._src_prev = wp.zeros(self.nworld, dtype=wp.vec3, device=d)
        self._src_new = wp.zeros(self.nworld, dtype=wp.vec3, device=d)
        self._src_host = None
        self._buffers = PointBuffer(self.nworld, self.device)
        self._tau = as_fraction(cfg.release_interval)
        self._time = Fraction(0)
        self._steps = 0
        self.released = 0
        self._ell = wp.vec3(*cfg.langevin_intensity) if cfg.langevin else wp.vec3(0.0, 0.0, 0.0)

    # --- state ---
    @property
    def time(self) -> float:
        """Seconds since reset (exact fraction, converted)."""
        return float(self._time)

    def sigma(self, age) -> np.ndarray:
        """Puff standard deviations (..., 3) [m] at ages (...) [s]: sigma^2 = sigma0^2 + 2 K_D age."""
        a = np.asarray(age, np.float64)[..., None]
        return np.sqrt(self.cfg.sigma0 ** 2 + 2.0 * np.asarray(self.cfg.eddy_diffusivity) * a)

    def snapshot(self, world: int = 0) -> dict:
        """The active puffs of one world as float64 numpy: pos (N,3), sigma (N,3), mass (N,), age (N,)."""
        on = self.active.numpy()[world] == 1
        age = self.age.numpy()[world][on].astype(np.float64)
        return {"pos": self.pos.numpy()[world][on].astype(np.float64), "age": age,
                "sigma": self.sigma(age), "mass": self.mass.numpy()[world][on].astype(np.float64)}

    # --- dynamics ---
    def reset(self, seeds, sources) -> None:
        """Empty every world, restart the clock; seeds int (nworld,), sources (nworld,3) [m] or a
        Warp vec3 array (nworld,)."""
        seeds = np.asarray(seeds).reshape(-1)
        if seeds.shape != (self.nworld,):
            raise ConfigError(f"seeds has shape {seeds.shape}, expected ({self.nworld},)")
        self._seeds.assign(derive_seeds(seeds, PUFF_SEED_SALT))
        for a in (self.active, self.age, self.mass, self._rid):
            a.zero_()
        self._src_host = None
        self._set_sources(sources)
        wp.copy(self._src_prev, self._src_new)
        self._time = Fraction(0)
        self._steps = 0
        self.released = 0

    def _set_sources(self, sources) -> None:
        if isinstance(sources, wp.array):
            if sources.shape != (self.nworld,) or sources.dtype != wp.vec3:
                raise ConfigError(f"sources: Warp array of shape {sources.shape} / {sources.dtype}, "
                                  f"expected vec3 ({self.nworld},)")
            wp.copy(self._src_new, sources)
            self._src_host = None
            return
        src = np.asarray(sources, np.float32)
        if src.shape != (self.nworld, 3):
            raise ConfigError(f"sources has shape {src.shape}, expected ({self.nworld}, 3)")
        if self._src_host is None or not np.array_equal(src, self._src_host):
            self._src_new.assign(src)
            self._src_host = src.copy()

    def step(self, dt: float, wind, sources=None) -> None:
        """Advance every world by dt [s] in the wind (any object with WindField's velocity, h,
        obstacles, obstacle_counts); sources (nworld,3) or vec3 Warp array is where the source is at
        the end of the step (None: unchanged); releases in the step come from the line between the
        previous and this position, at their release times."""
        if not dt > 0.0:
            raise ConfigError(f"dt = {dt!r} must be > 0")
        if sources is not None:
            self._set_sources(sources)
        t0 = self._time
        t1 = t0 + as_fraction(dt)
        n_prev = int(t0 / self._tau)
        n_now = int(t1 / self._tau)
        cfg = self.cfg
        wp.launch(_step_kernel, dim=(self.nworld, self.capacity), device=self.device, inputs=[
            self.pos, self.age, self.active, self.mass, self._rid,
            wind.velocity, wind.h, wind.obstacles, wind.obstacle_counts,
            self._seeds, self._src_prev, self._src_new, self._steps, float(dt), n_prev, n_now,
            float(t1 - n_now * self._tau), float(self._tau), cfg.puff_mass, cfg.release_jitter,
            self._ell, cfg.buoyancy, cfg.buoyancy_decay])
        wp.copy(self._src_prev, self._src_new)
        self._time = t1
        self._steps += 1
        self.released = n_now

    # --- observation ---
    def concentration(self, points) -> np.ndarray:
        """C at points (numpy (nworld,P,3) or Warp vec3 (nworld,P)) -> numpy (nworld,P) [kg/m^3],
        Eq. (puff_conc_final)."""
        return self.concentration_on_device(self._buffers.points(points)).numpy().astype(np.float64)

    def concentration_on_device(self, pts: wp.array) -> wp.array:
        """concentration() at the device points pts (vec3 (nworld,P)), left on the device: float32
        (nworld,P), a buffer the next call overwrites."""
        cfg = self.cfg
        wp.launch(_coef_kernel, dim=(self.nworld, self.capacity), device=self.device,
                  inputs=[self.age, self.active, self.mass, cfg.sigma0 ** 2, wp.vec3(*cfg.eddy_diffusivity),
                          self._coef])
        out = self._buffers.get("out", pts.shape[1], float)
        wp.launch(_conc_kernel, dim=pts.shape, device=self.device, inputs=[pts, self.pos, self._coef, out])
        return out

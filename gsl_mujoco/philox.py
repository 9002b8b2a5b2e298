"""Counter-based random numbers for kernels: Philox4x32-10 (Salmon et al., "Parallel random numbers:
as easy as 1, 2, 3", SC 2011; one of cuRAND's generators, and PyTorch's on CUDA).

A draw is a pure function of a 64-bit key and a 128-bit counter, so every world keeps its own stream
(key: from the world's seed; counter: the world's draw count and the element's index) and a world's
numbers never depend on which other worlds draw with it, on any device. Verified against the known
answers of the Random123 distribution (tests/test_philox.py).
"""
from __future__ import annotations

import numpy as np
import torch
import warp as wp

from .config import ConfigError
from .warp_launch import launch
from .warp_util import resolve_device, torch_stream, upload

__all__ = ["philox_words", "world_sequences", "stream_keys", "Streams"]

_M0, _M1 = wp.constant(wp.uint64(0xD2511F53)), wp.constant(wp.uint64(0xCD9E8D57))
_W0, _W1 = wp.constant(wp.uint32(0x9E3779B9)), wp.constant(wp.uint32(0xBB67AE85))
_MASK32 = wp.constant(wp.uint64(0xFFFFFFFF))
_SHIFT = wp.constant(wp.uint64(32))


@wp.func
def philox(c: wp.vec4ui, k0: wp.uint32, k1: wp.uint32) -> wp.vec4ui:
    """Philox4x32-10 of counter c under key (k0, k1): ten rounds, the key bumped by the Weyl
    constants between them."""
    for _ in range(10):
        p0 = _M0 * wp.uint64(c[0])
        p1 = _M1 * wp.uint64(c[2])
        hi0, lo0 = wp.uint32(p0 >> _SHIFT), wp.uint32(p0 & _MASK32)
        hi1, lo1 = wp.uint32(p1 >> _SHIFT), wp.uint32(p1 & _MASK32)
        c = wp.vec4ui(hi1 ^ c[1] ^ k0, lo1, hi0 ^ c[3] ^ k1, lo0)
        k0 = k0 + _W0
        k1 = k1 + _W1
    return c


@wp.func
def unit(hi: wp.uint32, lo: wp.uint32) -> wp.float64:
    """A float64 in [0, 1) from 53 bits of two words."""
    return (wp.float64(hi >> wp.uint32(5)) * wp.float64(67108864.0) + wp.float64(lo >> wp.uint32(6))) \
        * wp.float64(1.0 / 9007199254740992.0)


@wp.kernel
def _words(counters: wp.array(dtype=wp.vec4ui), keys: wp.array(dtype=wp.vec2ui), out: wp.array(dtype=wp.vec4ui)):
    i = wp.tid()
    out[i] = philox(counters[i], keys[i][0], keys[i][1])


@wp.kernel
def _draw(keys: wp.array(dtype=wp.int64), calls: wp.array(dtype=wp.int64), rows: wp.array(dtype=wp.int64),
          every: int, ends: wp.vec4i, normals: wp.vec4i, draws: int, n: int, out: wp.array(dtype=wp.float64),
          advanced: wp.array(dtype=wp.int64)):
    """Draw k (< draws) of world w = rows[i] (i itself if every) takes the columns ends[k-1] <= j <
    ends[k] of thread (i, j) and is out[n ends[k-1] + i m_k + j - ends[k-1]] (one (n, m_k) block per
    draw): uniform in [0, 1) (normals[k] = 0) or standard normal (Box-Muller), from counter (j -
    ends[k-1], call lo, call hi, 0) of the world's call + k, under its key (low word k0, high word
    k1); advanced[i] = its call + draws (unless every)."""
    i, j = wp.tid()
    w = i
    if every == 0:
        w = int(rows[i])
    k = int(0)
    start = int(0)
    for d in range(3):
        if d < draws - 1 and j >= ends[d]:
            k = d + 1
            start = ends[d]
    call, key = wp.uint64(calls[w] + wp.int64(k)), wp.uint64(keys[w])
    c = philox(wp.vec4ui(wp.uint32(j - start), wp.uint32(call & _MASK32), wp.uint32(call >> _SHIFT), wp.uint32(0)),
               wp.uint32(key & _MASK32), wp.uint32(key >> _SHIFT))
    u = unit(c[0], c[1])
    if normals[k] != 0:
        radius = wp.sqrt(wp.float64(-2.0) * wp.log(wp.float64(1.0) - u))      # 1 - u in (0, 1]
        u = radius * wp.cos(wp.float64(2.0 * wp.pi) * unit(c[2], c[3]))
    out[n * start + i * (ends[k] - start) + j - start] = u
    if every == 0 and j == 0:
        advanced[i] = calls[w] + wp.int64(draws)


@wp.kernel
def _advance(rows: wp.array(dtype=wp.int64), advanced: wp.array(dtype=wp.int64), calls: wp.array(dtype=wp.int64)):
    """calls[rows[i]] = advanced[i] (a world listed twice advances once, as torch's calls[rows] += 1)."""
    i = wp.tid()
    calls[rows[i]] = advanced[i]


def philox_words(counters, keys) -> np.ndarray:
    """Philox4x32-10 of counters (n, 4) under keys (n, 2), uint32 -> (n, 4) uint32 (on the CPU)."""
    c = wp.array(np.asarray(counters, dtype=np.uint32), dtype=wp.vec4ui, device="cpu")
    k = wp.array(np.asarray(keys, dtype=np.uint32), dtype=wp.vec2ui, device="cpu")
    out = wp.empty(c.shape[0], dtype=wp.vec4ui, device="cpu")
    wp.launch(_words, dim=c.shape[0], inputs=[c, k], outputs=[out], device="cpu")
    return out.numpy()


def world_sequences(seed, nworld: int) -> list:
    """The seeding rule of every per-world stream, numpy's or Philox's: nworld SeedSequences from one
    seed per world (each its own stream: a world of a batched mission draws what it draws alone) or
    from one int split into nworld streams (SeedSequence.spawn)."""
    seeds = np.asarray(seed, dtype=np.int64).reshape(-1)
    if seeds.size == nworld:                         # checked first: one world's seed is its own stream's
        return [np.random.SeedSequence(int(s)) for s in seeds]
    if seeds.size == 1:
        return np.random.SeedSequence(int(seeds[0])).spawn(nworld)
    raise ConfigError(f"seed has {seeds.size} entries; give one int or one per world ({nworld})")


def stream_keys(seed, nworld: int) -> np.ndarray:
    """Keys (nworld, 2) uint32 of the worlds' Philox streams (world_sequences)."""
    return np.stack([q.generate_state(2, np.uint32) for q in world_sequences(seed, nworld)])


class Streams:
    """One Philox stream per world on `device`, drawn into torch tensors: `uniform(rows, m)` and
    `normal(rows, m)` give (n, m) float64 for the worlds rows (n,) (None: every world, in order), and
    advance those worlds' streams only."""

    def __init__(self, seed, nworld: int, device: str = "cpu"):
        self.device = resolve_device(device)
        self.torch_device = torch.device(self.device)
        self.keys = torch.as_tensor(self._packed(stream_keys(seed, nworld)), device=self.torch_device)
        self.calls = torch.zeros(nworld, dtype=torch.int64, device=self.torch_device)

    def reseed(self, rows, seeds) -> None:
        """Restart the streams of worlds rows (n,) from their seeds (n,) (one per world)."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1)
        fresh = stream_keys(np.asarray(seeds, dtype=np.int64).reshape(-1), len(rows))
        packed = upload(np.concatenate([rows, self._packed(fresh)]), self.torch_device)   # one upload
        rows = packed[:len(rows)]
        self.keys[rows] = packed[len(rows):]
        self.calls[rows] = 0

    @staticmethod
    def _packed(keys: np.ndarray) -> np.ndarray:
        """Keys (n, 2) uint32 as one int64 each, k0 in the low word."""
        return (keys[:, 0].astype(np.uint64) | (keys[:, 1].astype(np.uint64) << np.uint64(32))).view(np.int64)

    def uniform(self, rows, m: int) -> torch.Tensor:
        """(n, m) uniform draws of the worlds rows (indices on the host, or a tensor of them on the
        device; None: every world)."""
        return self.draws(rows, ("uniform", m))[0]

    def normal(self, rows, m: int) -> torch.Tensor:
        """uniform's standard normal draws."""
        return self.draws(rows, ("normal", m))[0]

    def draws(self, rows, *kinds) -> list:
        """Up to four draws one after another, ("uniform" or "normal", m) each, in one launch: the
        (n, m) tensors that as many calls of uniform and normal would give in that order (a draw of
        no numbers is no call)."""
        every = rows is None                 # every world: no index upload, no gathers
        if not every and not torch.is_tensor(rows):
            rows = upload(np.asarray(rows, dtype=np.int64), self.torch_device)
        n = self.keys.shape[0] if every else len(rows)
        if any(kind not in ("uniform", "normal") for kind, _ in kinds):
            raise ValueError(f"draws {kinds!r}: each kind must be 'uniform' or 'normal'")
        sizes = [int(m) for _, m in kinds]
        drawn = [(kind, m) for kind, m in kinds if m > 0] if n else []
        if len(drawn) > 4:
            raise ValueError(f"{len(drawn)} draws at once; at most 4")
        out = torch.empty(n * sum(sizes), dtype=torch.float64, device=self.torch_device)
        if drawn:
            ends = np.cumsum([m for _, m in drawn]).tolist()
            stream = torch_stream(self.device)
            # every world: the kernel reads no rows and writes no advanced calls (any int64 arrays do)
            index, advanced = (self.calls, self.calls) if every else (rows, torch.empty_like(rows))
            launch(_draw, (n, ends[-1]), [self.keys, self.calls, index, int(every), wp.vec4i(*(ends + [0] * 4)[:4]),
                                          wp.vec4i(*([int(kind == "normal") for kind, _ in drawn] + [0] * 4)[:4]),
                                          len(drawn), n, out, advanced], self.device, stream=stream)
            if every:                        # after the launch on the same stream, which reads calls
                self.calls += len(drawn)
            else:
                launch(_advance, n, [rows, advanced, self.calls], self.device, stream=stream)
        blocks = torch.split(out, [n * m for m in sizes])
        return [block.view(n, m) for block, m in zip(blocks, sizes)]

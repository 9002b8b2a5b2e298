"""``gsl bench estimation``: CPU time of the estimators per control step for W worlds.

MLE add (one coarse column of the forward model), MLE estimate (coarse-to-fine search on a full
window with new data), PF update and the KL mismatch, each averaged over `--repeats` calls, on a
synthetic survey through forward-model plumes.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

NAME = "estimation"
HELP = "time MLE add/estimate, PF update and KL per step for W = 1 and W = 16 (CPU)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--worlds", default="1,16", help="comma-separated world counts")
    parser.add_argument("--repeats", type=int, default=10)


def _time(fn, repeats: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t) / repeats * 1e3


def _one(W: int, repeats: int) -> dict:
    from ..config import KLConfig, MLEConfig, ParticleFilterConfig, PlumeConfig
    from ..estimation import MLE, ForwardModel, ParticleFilter, window_mismatch

    plume = PlumeConfig()
    rng = np.random.default_rng(0)
    src = np.stack([rng.uniform(60, 190, W), rng.uniform(40, 90, W), rng.uniform(0, 12, W)], 1)
    wind = np.tile([1.5, 0.2, 0.0], (W, 1))
    model = ForwardModel(plume)
    mle_cfg = MLEConfig()
    mle = MLE(mle_cfg, plume, W)
    pf = ParticleFilter(ParticleFilterConfig(), plume, W, seed=0)
    k = [0]

    def sample():
        t = k[0] * 0.1
        k[0] += 1
        r = src + np.stack([20 + 5 * np.sin(0.2 * t) + 0 * src[:, 0], 25 * np.sin(0.7 * t) + 0 * src[:, 0],
                            3 + 0 * src[:, 0]], 1)
        return model.at(r[:, None], wind, src)[:, 0] + 1e-4, r

    for _ in range(mle_cfg.window):
        y, r = sample()
        mle.add(y, r, wind)

    def add():
        y, r = sample()
        mle.add(y, r, wind)

    def estimate():
        mle._dirty[:] = True                         # force a full search in every world
        mle.estimate()

    def pf_update():
        y, r = sample()
        pf.update(y, r, wind)

    theta, _ = mle.estimate()
    kl = lambda: window_mismatch(mle.newest(np.arange(mle.nworld), KLConfig().buffer), theta, mle.forward,
                                 KLConfig())
    return {"worlds": W, "mle_add_ms": _time(add, repeats), "mle_estimate_ms": _time(estimate, repeats),
            "pf_update_ms": _time(pf_update, repeats), "kl_ms": _time(kl, repeats),
            "window": mle_cfg.window, "coarse_hypotheses": int(np.prod(mle_cfg.coarse)),
            "particles": pf.cfg.particles}


def run(args) -> dict:
    results = [_one(int(w), args.repeats) for w in args.worlds.split(",")]
    return {"benchmark": NAME, "device": "cpu (numpy)", "results": results,
            "note": "wall-clock ms per call; shared CPUs make these provisional"}

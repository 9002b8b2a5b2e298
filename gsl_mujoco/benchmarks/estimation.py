"""``gsl bench estimation``: time of the estimators per control step for W worlds.

MLE add (one coarse column of the forward model), MLE estimate (coarse-to-fine search on a full
window with new data), PF update, the KL mismatch and the EMGR planner's velocity, each averaged
over `--repeats` calls, on a synthetic survey through forward-model plumes; with `--forward-backend
warp` on `--device` (the GPU rollouts' estimators, each call waited for before the clock is read).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

NAME = "estimation"
HELP = "time MLE add/estimate, PF update, KL and the planner per step for W worlds"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--worlds", default="1,16", help="comma-separated world counts")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--device", default="cpu", help="cpu or cuda (with --forward-backend warp)")
    parser.add_argument("--forward-backend", choices=("numpy", "warp"), default="numpy",
                        help="the estimators' implementation (ForwardConfig.backend)")


def _time(fn, repeats: int, sync) -> float:
    fn()
    sync()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    sync()
    return (time.perf_counter() - t) / repeats * 1e3


def _one(W: int, repeats: int, backend: str, device: str) -> dict:
    import torch

    from ..config import EMGRConfig, ForwardConfig, KLConfig, MLEConfig, ParticleFilterConfig, PlumeConfig
    from ..estimation import MLE, ForwardModel, ParticleFilter, window_mismatch
    from ..estimation.particle_filter_device import DeviceParticleFilter
    from ..planning.emgr import EMGRPlanner
    from ..planning.emgr_device import DeviceEMGRPlanner
    from ..warp_util import device_sync

    plume, on_device = PlumeConfig(), backend == "warp"
    wait = device_sync(device)
    sync = (lambda: (wait(), torch.cuda.synchronize())) if wait else (lambda: None)
    rng = np.random.default_rng(0)
    src = np.stack([rng.uniform(60, 190, W), rng.uniform(40, 90, W), rng.uniform(0, 12, W)], 1)
    wind = np.tile([1.5, 0.2, 0.0], (W, 1))
    model, forward_cfg, mle_cfg = ForwardModel(plume), ForwardConfig(backend=backend), MLEConfig()
    mle = MLE(mle_cfg, plume, W, forward_cfg=forward_cfg, device=device)
    pf = (DeviceParticleFilter if on_device else ParticleFilter)(ParticleFilterConfig(), plume, W, seed=0,
                                                                 forward_cfg=forward_cfg, device=device)
    planner_args = (EMGRConfig(), plume.domain, (4.0, 60.0))
    planner = DeviceEMGRPlanner(*planner_args, mle.forward.device) if on_device else EMGRPlanner(*planner_args)
    wind_t = torch.as_tensor(wind, device=mle.forward.device)
    conc = ((lambda p, t: mle.forward.predict_on_device(p, wind_t, t)) if on_device
            else (lambda p, t: mle.forward.predict(p, wind, t)))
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
        mle._dirty[:] = mle.cfg.refresh_every        # force a full search in every world
        mle.estimate()

    def pf_update():
        y, r = sample()
        pf.update(y, r, wind)

    theta, _ = mle.estimate()
    kl = lambda: window_mismatch(mle.newest(np.arange(mle.nworld), KLConfig().buffer), theta, mle.forward,
                                 KLConfig())
    r_now = sample()[1]
    plan = lambda: planner.velocity(conc, r_now, theta, np.zeros((W, 3, 3)))
    timed = {name: _time(fn, repeats, sync) for name, fn in
             (("mle_add_ms", add), ("mle_estimate_ms", estimate), ("pf_update_ms", pf_update), ("kl_ms", kl),
              ("planner_ms", plan))}
    return {"worlds": W, **timed, "window": mle_cfg.window, "coarse_hypotheses": int(np.prod(mle_cfg.coarse)),
            "particles": pf.cfg.particles}


def run(args) -> dict:
    from ..warp_util import resolve_device

    device = resolve_device(args.device)
    results = [_one(int(w), args.repeats, args.forward_backend, device) for w in args.worlds.split(",")]
    return {"benchmark": NAME, "device": device, "forward_backend": args.forward_backend, "results": results,
            "note": "wall-clock ms per call; shared CPUs make these provisional"}

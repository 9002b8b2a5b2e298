"""How many window evaluations the MLE's device search (mle_device.py) runs, against the candidates
it ranks: ``python bench/search_evaluations.py [--worlds 16]`` prints JSON. A survey of test_mle's
(sources, winds, a lawnmower path), the warp backend on this machine's default device, a search of
every world every 40 samples; each scoring goes through the queue of distinct positions
(queue_above = 0, the CPU's default), whose length is counted (DeviceSearch.count after _score)."""
import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gsl_mujoco.warp_util import init_warp

init_warp()                                   # quietly: the JSON alone on stdout
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_mle import PLUME, survey  # noqa: E402

from gsl_mujoco.config import ForwardConfig, MLEConfig, SensorConfig  # noqa: E402
from gsl_mujoco.estimation import mle_device  # noqa: E402
from gsl_mujoco.estimation.forward import ForwardModel  # noqa: E402
from gsl_mujoco.estimation.mle import MLE  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=16)
    args = parser.parse_args()
    if args.worlds < 1:
        parser.error(f"--worlds {args.worlds}: give at least 1 world")
    src, wind, path = survey(args.worlds, seed=3)
    mle = MLE(MLEConfig(alpha=0.0), PLUME, nworld=args.worlds, forward_cfg=ForwardConfig(backend="warp"))
    mle._device_search.queue_above = 0
    model, rng, rounds = ForwardModel(PLUME), np.random.default_rng(4), []
    score = mle_device.DeviceSearch._score

    def counted(self, window, cand, active, known, known_score, out):
        score(self, window, cand, active, known, known_score, out)
        rounds.append((cand.shape[1], int(active.numpy().sum()), int(self.count.numpy()[0])))

    mle_device.DeviceSearch._score = counted
    for step, r in enumerate(path):
        y = model.at(r[:, None], wind, src)[:, 0] + SensorConfig().bias + 3e-4 * rng.normal(size=args.worlds)
        mle.add(y, r, wind)
        if step % 40 == 39:
            mle._search(np.arange(args.worlds))
    out = {"worlds": args.worlds, "searches": len(path) // 40}
    for name, size in (("refinement", 27 * mle.cfg.refine_top), ("hill_climb", 27)):
        mine = [r for r in rounds if r[0] == size]
        out[name] = {"candidates_of_searching_worlds": sum(h * a for h, a, _ in mine),
                     "evaluated": sum(c for _, _, c in mine)}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""On a GPU machine: the forward model's kernels on CUDA against the CPU (same float32 model), and
their speed per (hypothesis, sample) pair on each device. Prints one JSON line."""
import json
import time

import numpy as np

from gsl_mujoco.config import ForwardConfig, PlumeConfig
from gsl_mujoco.estimation.forward import ForwardModel
from gsl_mujoco.estimation.mle import centred

rng = np.random.default_rng(0)
W, H, N = 512, 81, 200
pts = rng.uniform([0, 0, 4], [256, 128, 30], (W, N, 3))
hyp = pts[:, :1] + rng.normal(0, 10, (W, H, 3)) - np.array([30.0, 0.0, 0.0])
wind = rng.normal([1.5, 0.3, 0.0], [0.5, 0.5, 0.1], (W, N, 3))
Y = rng.uniform(0, 1e-3, (W, N))
mask = rng.uniform(size=(W, N)) < 0.9
out = {}
scores = {}
for dev in ("cpu", "cuda"):
    fm = ForwardModel(PlumeConfig(), ForwardConfig(backend="warp"), device=dev)
    yc = centred(Y, mask.astype(float))
    fm.correlation(fm.upload_window(yc[:2], mask[:2], pts[:2], wind[:2]), hyp[:2], 4e-6, True)   # compile, load
    window = fm.upload_window(yc, mask, pts, wind)
    t = time.perf_counter()
    scores[dev] = fm.correlation(window, hyp, 4e-6, True)
    out[f"correlation_ns_per_pair_{dev}"] = (time.perf_counter() - t) / (W * H * mask.sum() / W) * 1e9
    t = time.perf_counter()
    pred = fm.predict(pts[:, :1], wind[:, 0], hyp)
    out[f"predict_ms_{dev}_{W}x{H}"] = (time.perf_counter() - t) * 1e3
    scores[dev + "_predict"] = pred
rel = np.abs(scores["cuda"] - scores["cpu"]) / np.maximum(np.abs(scores["cpu"]), 1e-30)
out["correlation_max_rel_diff_cuda_vs_cpu"] = float(rel[scores["cpu"] > 1e-6 * scores["cpu"].max()].max())
out["same_argmax_fraction"] = float(np.mean(np.argmax(scores["cuda"], 1) == np.argmax(scores["cpu"], 1)))
p, q = scores["cpu_predict"], scores["cuda_predict"]
out["predict_max_abs_diff"] = float(np.abs(p - q).max())
out["predict_max"] = float(p.max())
print(json.dumps(out))

"""Where do Stage 1 episodes fail? Flies the shipped Stage 1 policy (or `hint`) on the gated stack
(supervisor.pf_fusion = mle_valid, d_sigma = 30 m) and prints, as JSON, for every failed episode:
the share of tracking steps with omega_act > 0.5 and with more than n_1 = 100 void steps, the mean
proximity and KL weights, the stagnation-override share, and the held estimate's error.

    python bench/void_diagnosis.py --method sac --seed 7 [--plumes 8 --drones-per-plume 4]
"""
import argparse
import json

import numpy as np

from gsl_mujoco.agents.policies import make_policy
from gsl_mujoco.mission import Mission

GATED = {"supervisor.pf_fusion": "mle_valid", "supervisor.d_sigma": "30"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", choices=("sac", "hint"), default="sac")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--plumes", type=int, default=8)
    ap.add_argument("--drones-per-plume", type=int, default=4)
    args = ap.parse_args()
    m = Mission("stage1", nplume=args.plumes, drones_per_plume=args.drones_per_plume, method="sac",
                seed=args.seed, autoreset=False, autonomy_overrides=GATED)
    policy = make_policy(args.method, "stage1", seed=args.seed)
    sup, onboard = m.onboard.supervisor, m.onboard
    keys = ("w_act", "n_void", "w_prox", "w_kl", "escape", "error")
    log = {k: [[] for _ in range(m.nworld)] for k in keys}
    obs = m.reset()
    while not m.all_done:
        live = ~m.done
        obs, _, _, _, info = m.step(policy(obs))
        row = {"w_act": info["w_act"], "n_void": onboard.n_void,
               "w_prox": sup.proximity_weight(m.vehicle.position, info["theta_hat"]),
               "w_kl": sup.kl_weight(onboard.d_kl), "escape": sup.escape_left > 0,
               "error": np.linalg.norm(info["theta_hat"] - m.source, axis=1)}
        for i in np.flatnonzero(live & (info["phase"] == 1)):
            for k in keys:
                log[k][i].append(float(row[k][i]))
    failed = []
    for i, outcome in enumerate(m.outcome):
        if outcome == "success":
            continue
        a = {k: np.array(log[k][i]) for k in keys}
        failed.append({"episode": i, "plume_world": i // args.drones_per_plume, "outcome": str(outcome),
                       "tracking_steps": len(a["w_act"]), "w_act_above_half": float(np.mean(a["w_act"] > 0.5)),
                       "void_beyond_n1": float(np.mean(a["n_void"] > sup.cfg.n_1)),
                       "mean_w_prox": float(a["w_prox"].mean()), "mean_w_kl": float(a["w_kl"].mean()),
                       "escape_share": float(a["escape"].mean()), "median_estimate_error_m": float(np.median(a["error"]))})
    print(json.dumps({"method": args.method, "seed": args.seed, "overrides": GATED,
                      "successes": int(np.sum(m.outcome == "success")), "episodes": m.nworld,
                      "failed": failed}, indent=1))


if __name__ == "__main__":
    main()

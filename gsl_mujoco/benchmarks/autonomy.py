"""``gsl bench autonomy``: time per control step of each onboard block (MLE, PF, KL, Gramians and
planner, supervisor, search, RCBF) and of the whole closed loop, for 1 and for many worlds."""
from __future__ import annotations

from ._common import int_list

NAME = "autonomy"
HELP = "ms per step of each autonomy block (MLE, PF, KL, Gramians+planner, RCBF) and the closed loop"


def add_arguments(parser) -> None:
    parser.add_argument("--worlds", type=int_list, default="1,16", help="comma list of world counts")
    parser.add_argument("--steps", type=int, default=300, help="timed control steps")
    parser.add_argument("--warmup", type=int, default=500,
                        help="untimed steps first, so that most drones have found the plume (Phase 1)")
    parser.add_argument("--stage", type=int, choices=(1, 2, 3), default=1)
    parser.add_argument("--vehicle", choices=("kinematic", "quadrotor"), default="kinematic")
    parser.add_argument("--device", default="cpu", help="plume device (the autonomy runs on the CPU)")


def run(args) -> dict:
    from gsl_mujoco.mission import Mission

    from ._common import run_mission

    out = {"device": args.device, "stage": args.stage, "vehicle": args.vehicle, "runs": []}
    for w in args.worlds:
        m = Mission(f"stage{args.stage}", nplume=w, method="sac", vehicle=args.vehicle, device=args.device,
                    seed=0, autoreset=True, profile=True)
        res = run_mission(m, args.steps, args.warmup)
        res["control_steps_per_s_per_world"] = res["mission_steps_per_s"]
        out["runs"].append(res)
    one = next((r for r in out["runs"] if r["worlds"] == 1), None)
    if one is not None:
        out["closed_loop_steps_per_s_one_world"] = one["mission_steps_per_s"]
        out["target_steps_per_s_one_world"] = 60
    return out

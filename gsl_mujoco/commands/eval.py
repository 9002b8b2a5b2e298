"""``gsl eval``: fly a method over many episodes and print the paper's Table I and II rows."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import add_episode_arguments, autonomy_overrides, comma_ints

NAME = "eval"
HELP = "evaluate a method (emgr, emgr-pf-kl, sac, hint, random) on a stage: Table I/II rows and JSON"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from gsl_mujoco.agents.policies import METHOD_NAMES

    parser.add_argument("--method", choices=METHOD_NAMES, default="sac")
    parser.add_argument("--stage", type=int, choices=(1, 2, 3), default=1)
    parser.add_argument("--episodes", type=int, default=20)
    add_episode_arguments(parser)
    parser.add_argument("--policy-file", type=Path, default=None,
                        help="policy for --method sac (default: the shipped policy of the stage)")
    parser.add_argument("--json", type=Path, default=None, help="write summary + episodes to this file")
    parser.add_argument("--episode-ids", type=episode_list, default=None,
                        help="fly only these episodes (e.g. 4,28) of the evaluation with these --episodes, "
                             "--seed and --batch: the same scenes (one drone per plume world)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def episode_list(text: str) -> list:
    """'4,28,30' -> [4, 28, 30]."""
    try:
        return list(comma_ints(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--episode-ids = {text!r} must be comma-separated integers") from None


def run(args) -> int:
    from gsl_mujoco.agents.evaluate import (TABLE1_HEADER, TABLE2_HEADER, provenance, run_episodes, summarize,
                                            table_rows)

    if args.episodes < 1:
        print(f"--episodes = {args.episodes} must be >= 1", file=sys.stderr)
        return 2
    from gsl_mujoco.agents.policies import policy_constants, policy_path

    stage = f"stage{args.stage}"
    overrides = autonomy_overrides(args)
    if args.method == "sac":
        carried = policy_constants(policy_path(stage, args.policy_file))
        if carried:
            print(f"the policy flies with the onboard constants it was trained with: {carried}"
                  + (f", and --set {overrides}" if overrides else ""), file=sys.stderr)
    records = run_episodes(args.method, stage, args.episodes, args.seed, args.vehicle, args.batch,
                           args.policy_file, args.device, progress=not args.no_progress,
                           drones_per_plume=args.drones_per_plume, action=args.action,
                           workers=args.workers, episode_ids=args.episode_ids,
                           mission_kwargs={"autonomy_overrides": overrides})
    summary = summarize(records)
    label = f"{args.method} ({stage}, {args.vehicle})"
    t1, t2 = table_rows(label, summary)
    print("Table I\n" + TABLE1_HEADER + "\n" + t1 + "\n\nTable II\n" + TABLE2_HEADER + "\n" + t2)
    if args.json is not None:
        out = {"method": args.method, "stage": stage, "vehicle": args.vehicle, "seed": args.seed,
               "drones_per_plume": args.drones_per_plume, "action": args.action, **summary,
               **provenance(args.method, stage, args.policy_file, overrides), "records": records}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_name(f".{args.json.name}.tmp")
        tmp.write_text(json.dumps(out, indent=1))
        tmp.replace(args.json)
        print(f"wrote {args.json}", file=sys.stderr)
    return 0

"""``gsl paper``: regenerate Table I, Table II, Fig. 3 and Fig. 4 of the paper."""
from __future__ import annotations

import argparse
from pathlib import Path

from . import add_episode_arguments, autonomy_overrides, comma_ints

NAME = "paper"
HELP = "evaluate the paper's five configurations; write Tables I-II (Markdown, JSON) and Figs. 3-4"


def stage_list(text: str) -> tuple:
    try:
        stages = comma_ints(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--stages = {text!r}: give a comma list of 1, 2, 3") from None
    if not stages or any(s not in (1, 2, 3) for s in stages):
        raise argparse.ArgumentTypeError(f"--stages = {text!r}: give a comma list of 1, 2, 3")
    return stages


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=int, default=100, help="episodes per configuration (paper: 100)")
    parser.add_argument("--stages", type=stage_list, default=(1, 2, 3), help="SAC stages, e.g. 1,2,3")
    parser.add_argument("--baseline-stage", type=int, choices=(1, 2, 3), default=2,
                        help="stage the two baselines fly (the paper does not say)")
    parser.add_argument("--out", type=Path, default=Path("results"))
    add_episode_arguments(parser)
    parser.add_argument("--policy-dir", type=Path, default=None,
                        help="folder with stage1.pt.. (default: the shipped policies)")
    parser.add_argument("--only", default=None,
                        help="comma list of configuration labels to fly (e.g. 'MLE+EMGR,Stage 1'); each is "
                             "stored as OUT/<label>.json, so runs can be split and merged")
    parser.add_argument("--report-only", action="store_true",
                        help="fly nothing: rebuild tables and figures from the JSON files in --out")
    parser.add_argument("--no-progress", action="store_true")


def run(args) -> int:
    from gsl_mujoco.agents.paper import configurations, regenerate, report

    if args.episodes < 1:
        raise SystemExit(f"--episodes = {args.episodes} must be >= 1")
    if args.report_only:
        result = report(args.out, args.baseline_stage)
    else:
        only = None
        if args.only:
            only = [s.strip() for s in args.only.split(",")]
            labels = [c[0] for c in configurations(args.stages, args.baseline_stage)]
            bad = [s for s in only if s not in labels]
            if bad:
                raise SystemExit(f"--only {bad}: not among the configurations {labels}")
        result = regenerate(args.out, args.episodes, args.stages, args.baseline_stage, args.seed, args.vehicle,
                            args.batch, args.device, args.policy_dir, progress=not args.no_progress, only=only,
                            drones_per_plume=args.drones_per_plume, action=args.action,
                            workers=args.workers, overrides=autonomy_overrides(args))
    print(result["markdown"])
    print(f"wrote {result['tables']}, {result['json']}, " + ", ".join(result["figures"]))
    return 0

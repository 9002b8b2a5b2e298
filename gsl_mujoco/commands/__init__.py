"""Subcommands of ``gsl``; see gsl_mujoco.cli for the contract each module follows."""


def comma_ints(text: str) -> tuple:
    """'4,28' -> (4, 28) (blank items skipped); ValueError for anything that is not an integer."""
    return tuple(int(t) for t in text.split(",") if t.strip())


def autonomy_overrides(args) -> dict:
    """The --set overrides of an episode command, checked against AutonomyConfig before any flight
    (a bad name or value fails here, with the field and what is allowed)."""
    from gsl_mujoco.autonomy import AutonomyConfig
    from gsl_mujoco.config.overrides import apply_overrides, parse_overrides

    overrides = parse_overrides(args.set)
    apply_overrides(AutonomyConfig(), overrides)
    return overrides


def add_episode_arguments(parser) -> None:
    """The options of every command that flies evaluation episodes (gsl eval, gsl paper)."""
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--vehicle", choices=("kinematic", "quadrotor"), default="kinematic")
    parser.add_argument("--batch", type=int, default=16, help="episodes flown at once (worlds)")
    parser.add_argument("--device", default="cpu", help="plume device: cpu or cuda")
    parser.add_argument("--workers", type=int, default=1, help="processes flying batches at once")
    parser.add_argument("--action", choices=("sample", "mean"), default="sample",
                        help="how the SAC policy acts: sample its Gaussian (seeded) or take its mean")
    parser.add_argument("--drones-per-plume", type=int, default=1,
                        help="episodes sharing one plume world (1: the paper's setting; more is cheaper "
                             "where no GPU runs the plume; episodes and batch must be multiples)")
    add_set_argument(parser, "this run (recorded in the JSON)")


def add_set_argument(parser, scope: str) -> None:
    """--set SECTION.FIELD=VALUE (repeatable): onboard constants of AutonomyConfig for `scope`."""
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                        help=f"change an onboard constant of AutonomyConfig for {scope}, e.g. "
                             "supervisor.d_sigma=30 or pf.particles=4000 (repeatable)")

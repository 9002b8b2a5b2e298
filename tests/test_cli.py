"""The gsl command: every subcommand is found, parses its options and explains bad input."""
import json

import pytest

from gsl_mujoco import cli

COMMANDS = {"bench", "eval", "paper", "plume", "render", "train", "tune-alpha"}


def test_every_subcommand_is_found_and_has_help(capsys):
    names = {m.NAME for m in cli.discover(cli.commands)}
    assert COMMANDS <= names
    for name in names:
        with pytest.raises(SystemExit) as exit_:
            cli.main([name, "--help"])
        assert exit_.value.code == 0
        assert f"usage: gsl {name}" in capsys.readouterr().out


def test_episode_options_are_shared_and_checked(capsys):
    parser = cli.build_parser()
    for name in ("eval", "paper"):
        args = parser.parse_args([name, "--workers", "2", "--action", "mean", "--drones-per-plume", "4"])
        assert (args.workers, args.action, args.drones_per_plume) == (2, "mean", 4)
    with pytest.raises(SystemExit):
        parser.parse_args(["eval", "--action", "greedy"])
    assert "invalid choice: 'greedy'" in capsys.readouterr().err
    assert cli.main(["eval", "--episodes", "0"]) == 2
    assert "--episodes = 0 must be >= 1" in capsys.readouterr().err
    assert parser.parse_args(["eval", "--episode-ids", "4,28"]).episode_ids == [4, 28]
    with pytest.raises(SystemExit):
        parser.parse_args(["eval", "--episode-ids", "3,x"])
    assert "--episode-ids = '3,x' must be comma-separated integers" in capsys.readouterr().err


def test_bench_comma_lists_are_parsed_and_checked_before_any_run(capsys):
    parser = cli.build_parser()
    args = parser.parse_args(["bench", "rollout", "--nworld", "1,16", "--workers", ""])
    assert (args.nworld, args.drones_per_plume, args.workers) == ([1, 16], [1, 8], [])
    assert parser.parse_args(["bench", "plume"]).graph_worlds == []
    for argv, message in ((["rollout", "--nworld", "0"], "argument --nworld: '0': give one or more integers >= 1"),
                          (["plume", "--graph-worlds", "4,x"], "argument --graph-worlds: '4,x' is not a comma list"),
                          (["autonomy", "--worlds", ""], "argument --worlds: '': give one or more integers")):
        with pytest.raises(SystemExit) as exit_:
            parser.parse_args(["bench", *argv])
        assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_train_rejects_evaluations_that_do_not_fill_the_plume_worlds(capsys):
    assert cli.main(["train", "--eval-episodes", "6", "--eval-drones-per-plume", "4"]) == 2
    assert "--eval-episodes = 6 must be a multiple of --eval-drones-per-plume = 4" in capsys.readouterr().err


def test_bad_input_is_one_error_line_not_a_traceback(capsys, tmp_path):
    missing = tmp_path / "nope.pt"
    assert cli.main(["eval", "--method", "sac", "--policy-file", str(missing), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert f"gsl eval: error: policy file {missing} does not exist" in err and "Traceback" not in err
    for cmd in ("eval", "paper", "train"):
        assert cli.main([cmd, "--set", "supervisor.d_sigmaa=3", "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert f"gsl {cmd}: error: --set supervisor.d_sigmaa: SupervisorConfig has no field" in err
        assert "Traceback" not in err


def test_bench_host_names_the_cpu_and_its_vector_extension(tmp_path):
    """Benchmark JSON records the CPU model and its widest of AVX-512 / AVX2 / SSE4.2 (the native
    loops are compiled for the host), and nothing where /proc/cpuinfo cannot be read."""
    from gsl_mujoco.commands.bench import cpu_info

    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: Some CPU @ 2.0GHz\nflags\t\t: fpu sse4_2 avx avx2 fma\n")
    assert cpu_info(info) == {"cpu_model": "Some CPU @ 2.0GHz", "simd": "avx2"}
    info.write_text("model name\t: Other\nflags\t\t: fpu avx2 avx512f\n")
    assert cpu_info(info)["simd"] == "avx512f"
    assert cpu_info(tmp_path / "missing") == {}



def test_bench_rollout_plume_grid_reaches_the_mission(capsys):
    from gsl_mujoco.benchmarks import rollout
    from gsl_mujoco.config import PlumeConfig
    from gsl_mujoco.mission import Mission

    args = cli.build_parser().parse_args(["bench", "rollout", "--plume-grid", "8,4,4"])
    assert Mission("stage1", nplume=2, **rollout.mission_kwargs(args)).plume.wind.shape == (2, 8, 4, 4)
    for choice, on in (("on", True), ("off", False)):
        args = cli.build_parser().parse_args(["bench", "rollout", "--overlap-plume", choice])
        assert Mission("stage1", plume_cfg=PlumeConfig(grid=(8, 4, 4)), **rollout.mission_kwargs(args)).overlap_plume == on
    args = cli.build_parser().parse_args(["bench", "rollout", "--sor-solver", "256x4"])
    wind = Mission("stage1", plume_cfg=PlumeConfig(grid=(8, 4, 4)), **rollout.mission_kwargs(args)).plume.wind
    assert (wind.sor_block_threads, wind.sor_cluster_blocks) == (256, 1)    # no clusters on the CPU
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["bench", "rollout", "--sor-solver", "256"])
    assert "'256' is not BLOCKxCLUSTER, e.g. 512x8" in capsys.readouterr().err
    assert cli.main(["bench", "rollout", "--plume-grid", "16,8", "--workers", ""]) == 2
    assert "--plume-grid [16, 8]: give three cell counts NX,NY,NZ" in capsys.readouterr().err


def test_bench_rollout_cut_short_keeps_its_finished_runs(tmp_path, monkeypatch):
    """A run that dies after its timed runs (here in the batched-vs-separate comparison) leaves
    them in --json, marked partial; a finished one is written whole, without the mark."""
    from gsl_mujoco.benchmarks import rollout

    out = tmp_path / "rollout.json"
    argv = ["bench", "rollout", "--nworld", "1,2", "--drones-per-plume", "1", "--steps", "1", "--warmup", "0",
            "--plume-grid", "8,4,4", "--workers", "", "--json", str(out)]

    def lost_machine(args, n):
        raise RuntimeError("the machine was taken back")

    monkeypatch.setattr(rollout, "separate_vs_batched", lost_machine)
    with pytest.raises(RuntimeError, match="taken back"):
        cli.main(argv + ["--compare", "2"])
    partial = json.loads(out.read_text())
    assert partial["partial"] is True and [r["plume_worlds"] for r in partial["runs"]] == [1, 2]
    assert "cpus" in partial["host"]
    assert cli.main(argv + ["--compare", "0", "--overlap-compare", "2"]) == 0
    whole = json.loads(out.read_text())
    assert "partial" not in whole and whole["overlap"][0]["plume_worlds"] == 2
    assert len(whole["overlap"][0]["on_agent_steps_per_s"]) == 2
    assert whole["overlap"][0]["phase1_fraction"]["on"] == whole["overlap"][0]["phase1_fraction"]["off"]


@pytest.mark.parametrize("backend", ["numpy", "warp"])
def test_bench_estimation_searches_every_world_it_times(backend, monkeypatch):
    """`gsl bench estimation` times a full search per call (each world due), on either backend."""
    from gsl_mujoco.benchmarks import estimation
    from gsl_mujoco.estimation.mle import MLE

    searched = []
    search = MLE._search
    monkeypatch.setattr(MLE, "_search", lambda self, idx: searched.append(len(idx)) or search(self, idx))
    args = cli.build_parser().parse_args(["bench", "estimation", "--worlds", "2", "--repeats", "1",
                                          "--forward-backend", backend])
    out = estimation.run(args)
    row = out["results"][0]
    assert out["forward_backend"] == backend and row["worlds"] == 2
    assert all(row[k] > 0 for k in ("mle_add_ms", "mle_estimate_ms", "pf_update_ms", "kl_ms", "planner_ms"))
    assert searched.count(2) >= 3                 # the first estimate, then the timed calls

"""Regenerate the paper's results: Table I, Table II, Fig. 3 and Fig. 4 (Sec. V-B).

The five configurations of Table I: the two baselines and the SAC policy of each curriculum stage,
each evaluated over the same number of episodes with d_conv = 5 m. The paper does not say on which
stage the baselines fly; we fly them on ``baseline_stage`` (default 2: the full domain, static
source) and say so in the tables.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .evaluate import TABLE1_HEADER, TABLE2_HEADER, provenance, run_episodes, summarize, table_rows

# The paper's Table I and Table II, for the side-by-side comparison.
PAPER_TABLE1 = {"MLE+EMGR": (30.4, 24.3, 4.7, 135.8, 1173), "MLE+EMGR+PF+KL": (32.1, 25.0, 4.8, 159.3, 2000),
                "Stage 1": (98.8, 4.9, 4.7, 5.0, 256), "Stage 2": (79.3, 4.9, 4.7, 43.8, 310),
                "Stage 3": (78.6, 4.8, 4.5, 59.2, 276)}
PAPER_TABLE2 = {"MLE+EMGR": (12.9, 4.87, 2.54, 0), "MLE+EMGR+PF+KL": (7.2, 4.84, 2.54, 0),
                "Stage 1": (88.9, 6.91, 3.04, 0), "Stage 2": (84.3, 5.77, 3.04, 0),
                "Stage 3": (88.4, 5.59, 3.04, 0)}


def configurations(stages, baseline_stage: int) -> list:
    """(label, method, stage) of each row of Table I."""
    rows = [("MLE+EMGR", "emgr", baseline_stage), ("MLE+EMGR+PF+KL", "emgr-pf-kl", baseline_stage)]
    rows += [(f"Stage {s}", "sac", s) for s in stages]
    return rows


def distance_curves(records: list, horizon: int) -> np.ndarray:
    """(episodes, horizon) distance to the source per tracking step; an ended episode keeps its
    final distance (Fig. 3); episodes that never tracked are left out."""
    rows = [r["trace"] for r in records if r["trace"]]
    out = np.full((len(rows), horizon), np.nan)
    for i, tr in enumerate(rows):
        n = min(len(tr), horizon)
        out[i, :n] = tr[:n]
        out[i, n:] = tr[n - 1]
    return out


def cumulative_success(records: list, horizon: int) -> np.ndarray:
    """Fraction of all episodes that have succeeded by each tracking step (Fig. 4)."""
    k = np.array([r["steps"] for r in records if r["outcome"] == "success"])
    steps = np.arange(1, horizon + 1)
    return (k[None, :] <= steps[:, None]).sum(axis=1) / max(len(records), 1)


def plot_figures(results: dict, out: Path, horizon: int) -> list:
    """Fig. 3 (median distance with interquartile bands) and Fig. 4 (cumulative success) as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.arange(1, horizon + 1)

    def figure(name: str, draw, **axes) -> Path:
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for label, res in results.items():
            draw(ax, label, res["records"])
        ax.set(xlabel="tracking step", **axes)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / name, dpi=150)
        plt.close(fig)
        return out / name

    def distance(ax, label, records):
        d = distance_curves(records, horizon)
        if len(d):
            q25, q50, q75 = np.nanpercentile(d, [25, 50, 75], axis=0)
            ax.plot(steps, q50, label=label)
            ax.fill_between(steps, q25, q75, alpha=0.2)

    def success(ax, label, records):
        ax.plot(steps, 100 * cumulative_success(records, horizon), label=label)

    fig3 = figure("fig3_distance.png", distance, ylabel="distance to source [m]", yscale="log",
                  title="Median distance to source (IQR bands), d_conv = 5 m")
    fig4 = figure("fig4_success.png", success, ylabel="cumulative success [%]", ylim=(0, 100),
                  title="Cumulative success rate")
    return [fig3, fig4]


def markdown_tables(results: dict, baseline_stage: int) -> str:
    t1, t2 = [TABLE1_HEADER], [TABLE2_HEADER]
    p1 = ["| Method | Success | Med. Dist. [5th, 95th] | Med. Steps |", "|---|---|---|---|"]
    p2 = ["| Method | Active | Max Corr. | Min h(r) | Violations |", "|---|---|---|---|---|"]
    for label, res in results.items():
        a, b = table_rows(label, res["summary"])
        t1.append(a)
        t2.append(b)
        if label in PAPER_TABLE1:
            s, m, lo, hi, st = PAPER_TABLE1[label]
            p1.append(f"| {label} | {s}% | {m} [{lo}, {hi}] m | {st} |")
            act, corr, h, v = PAPER_TABLE2[label]
            p2.append(f"| {label} | {act}% | {corr} | {h} m | {v} |")
    counts = ", ".join(f"{label} {res['summary']['episodes']}"
                       + (f" ({res['drones_per_plume']} per plume world)" if res.get("drones_per_plume", 1) > 1 else "")
                       for label, res in results.items())
    note = (f"Episodes per configuration: {counts}; d_conv = 5 m; baselines fly stage {baseline_stage}; "
            f"steps are Phase 1 (tracking) steps; Table II is over Phase 1 steps.")
    return "\n".join(["## Table I (ours)", *t1, "", "## Table I (paper)", *p1, "", "## Table II (ours)", *t2,
                      "", "## Table II (paper)", *p2, "", note, ""])


def slug(label: str) -> str:
    return label.lower().replace("+", "-").replace(" ", "")


def evaluate_configuration(out: Path, label: str, method: str, stage: int, episodes: int, seed: int,
                           vehicle: str, batch: int, device: str, policy_dir=None, progress: bool = True,
                           drones_per_plume: int = 1, action: str = "sample", workers: int = 1,
                           overrides: dict | None = None) -> dict:
    """Fly one configuration and store it as out/<slug>.json (records + summary); `overrides`: the
    onboard constants changed by ``--set``."""
    policy_file = Path(policy_dir) / f"stage{stage}.pt" if (policy_dir and method == "sac") else None
    records = run_episodes(method, f"stage{stage}", episodes, seed, vehicle, batch, policy_file, device,
                           progress=progress, drones_per_plume=drones_per_plume, action=action, workers=workers,
                           mission_kwargs={"autonomy_overrides": overrides})
    result = {"label": label, "method": method, "stage": stage, "episodes": episodes, "seed": seed,
              "vehicle": vehicle, "drones_per_plume": drones_per_plume,
              "action": action if method == "sac" else None, "summary": summarize(records),
              **provenance(method, f"stage{stage}", policy_file, overrides), "records": records}
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{slug(label)}.json.tmp"
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(out / f"{slug(label)}.json")
    return result


def report(out: Path, baseline_stage: int, horizon: int = 2000) -> dict:
    """Tables (Markdown, JSON) and figures from the configuration files in `out`, in Table I order."""
    order = list(PAPER_TABLE1)
    found = [json.loads(p.read_text()) for p in sorted(out.glob("*.json")) if p.name != "results.json"]
    found = [r for r in found if "label" in r and "records" in r]
    if not found:
        raise FileNotFoundError(f"no configuration results (*.json written by `gsl paper`) in {out}")
    found.sort(key=lambda r: order.index(r["label"]) if r["label"] in order else len(order))
    results = {r["label"]: r for r in found}
    md = markdown_tables(results, baseline_stage)
    (out / "tables.md").write_text(md)
    (out / "results.json").write_text(json.dumps(
        {label: {k: v for k, v in r.items() if k != "records"} for label, r in results.items()}, indent=1))
    figures = plot_figures(results, out, horizon)
    return {"tables": str(out / "tables.md"), "json": str(out / "results.json"),
            "figures": [str(p) for p in figures], "markdown": md}


def regenerate(out: Path, episodes: int = 100, stages=(1, 2, 3), baseline_stage: int = 2, seed: int = 0,
               vehicle: str = "kinematic", batch: int = 16, device: str = "cpu", policy_dir=None,
               progress: bool = True, only=None, drones_per_plume: int = 1, action: str = "sample",
               workers: int = 1, overrides: dict | None = None) -> dict:
    """Evaluate the configurations (all, or the labels in `only`), then write the report."""
    for label, method, stage in configurations(stages, baseline_stage):
        if only and label not in only:
            continue
        evaluate_configuration(out, label, method, stage, episodes, seed, vehicle, batch, device, policy_dir,
                               progress, drones_per_plume, action, workers, overrides)
    return report(out, baseline_stage)

r"""The per-answer diagnostics of one scorecard case, medians over its trials.

Reads the case's run CSVs and its searched optima from ``scorecard.json`` (one per
trial where the passengers are distinct; no planner runs), writes the medians over
trials per answer and method as CSV, then the figure
(:func:`pkpbo.simulation.report.fig_diagnostics`). Example::

    python benchmarks/fig_diagnostics.py benchmarks/results/scorecard_distinct/polar loo-brisk-none \
        --methods pk_pbo_checked,standard_pbo --output results/diagnostics
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from pkpbo.simulation import report
from pkpbo.simulation.scorecard_folder import run_files


def regret_per_trial(runs: pd.DataFrame, entry: dict) -> pd.DataFrame:
    r"""``runs`` with a ``regret`` column, each trial against its passenger's optimum."""
    optima = entry.get("best_utilities") if entry.get("distinct_passengers") else None
    if optima is None:
        return report.add_regret(runs, entry["best_utility"])[0]
    return pd.concat(
        [report.add_regret(trial_runs, optima[int(trial)])[0] for trial, trial_runs in runs.groupby("trial")],
        ignore_index=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scorecard", type=Path, help="a scorecard folder (with scorecard.json and runs/)")
    parser.add_argument("case", help="case name, e.g. loo-relaxed-none")
    parser.add_argument("--methods", default="pk_pbo_checked,standard_pbo", help="comma-separated methods to show")
    parser.add_argument("--output", type=Path, default=Path("results") / "diagnostics")
    args = parser.parse_args()
    card = json.loads((args.scorecard / "scorecard.json").read_text())
    study, passenger, noise = args.case.split("-")
    entry = next(c for c in card["cases"] if (c["study"], c["passenger"], c["noise"]) == (study, passenger, noise))
    methods = [m for m in args.methods.split(",") if m]
    runs = pd.concat(
        [pd.read_csv(p) for m in methods for p in run_files(args.scorecard / "runs" / args.case, m)],
        ignore_index=True,
    )
    runs = regret_per_trial(runs, entry)
    queries = runs[runs.kind == "query"]
    columns = [c for c, _, _ in report.DIAGNOSTICS_PANELS if c in queries and c != "simple_regret"]
    medians = queries.groupby(["method", "iteration"])[columns].median().reset_index()
    curves = report.simple_regret(runs, card["iterations"]).groupby(["method", "iteration"]).simple_regret.median()
    medians = medians.merge(curves.reset_index(), on=["method", "iteration"], how="left")
    args.output.mkdir(parents=True, exist_ok=True)
    medians.to_csv(args.output / f"diagnostics_{args.case}.csv", index=False)
    fig = report.fig_diagnostics(runs, card["iterations"], title=f"{args.case}: medians over trials")
    fig.savefig(args.output / f"diagnostics_{args.case}.png", dpi=100)
    print(f"wrote {args.output / f'diagnostics_{args.case}.csv'} and .png")


if __name__ == "__main__":
    main()

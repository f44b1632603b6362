r"""A quick look at a candidate method on a few passengers of a committed scorecard.

Before a candidate's full scorecard (8 passengers x 30 answers in every case, hours on 2
cores), this runs it for ``--answers`` answers on the ``--trials`` of every case of a
scorecard folder whose runs were made on this machine's passengers (the trial's setup
here must match the fingerprint its runs recorded in ``passenger.json``; other trials are
skipped and named), and sets its recommendation's regret beside the folder's default and
best baseline on those very passengers, each measured against the yardstick of the
folder's ``scorecard.json`` (the optimum, or a better ride asked). Per case: medians over
the trials; over the cases: the geometric mean of each method's ratio to the best
baseline (regrets floored at a thousandth of the case's uncomfortable threshold). A
screen of 2 passengers decides nothing; it says whether the full scorecard is worth its
hours.

Writes ``benchmarks/results/screen_<method>_<folder name>_trials<trials>.json``.

Run: ``python benchmarks/screen_candidate.py --method pk_pbo_discrepancy --folder
benchmarks/results/scorecard_distinct/handling --trials 6,7`` (``--workers 2``).
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from botorch_pkpbo.methods import DEFAULT_METHOD
from pkpbo.simulation.experiment import cached_setup, method_runner
from pkpbo.simulation.scorecard import BASELINES, cases
from pkpbo.simulation.scorecard_folder import recorded_grid, recorded_optimum, recorded_passenger
from pkpbo.simulation.setup import StudyConfig, passenger_fingerprint

ROOT = Path(__file__).resolve().parent
REPORTED = (5, 10)
REGRET_FLOOR_SHARE = 1e-3


def screen_trial(method: str, folder: Path, case_name: str, trial: int, answers: int, cache: str) -> dict[str, Any]:
    r"""The candidate's recommendation utilities after each answer, or why the trial was skipped."""
    torch.set_num_threads(1)  # PairwiseGP fits were far slower with more threads on 2 cores
    warnings.filterwarnings("ignore")
    base = StudyConfig(**json.loads((folder / "base_config.json").read_text()))
    case = next(c for c in cases() if c.name == case_name)
    config = case.config(base).for_trial(trial)
    met = recorded_passenger(folder / "runs" / case_name, trial if base.individual_passengers else None)
    setup = cached_setup(config, Path(cache), recorded_optimum(met), recorded_grid(folder, config.passenger_name, met))
    if met is None or passenger_fingerprint(setup) != met:
        return {"case": case_name, "trial": trial, "skipped": "this machine's passenger is not the runs'"}
    setup = replace(setup, config=replace(setup.config, iterations=answers))
    rows = method_runner(method)(setup, trial)
    recs = rows[rows.kind == "recommendation"].groupby("iteration").utility.first()
    return {"case": case_name, "trial": trial, "utility": {str(int(i)): float(u) for i, u in recs.items()}}


def _ratio(regret: float, reference: float, floor: float) -> float:
    return max(regret, floor) / max(reference, floor)


def summarize(method: str, folder: Path, results: list[dict[str, Any]]) -> dict[str, Any]:
    r"""Per case the medians over the screened trials, and the geometric means over cases."""
    entries = {
        f"{c['study']}-{c['passenger']}-{c['noise']}": c
        for c in json.loads((folder / "scorecard.json").read_text())["cases"]
    }
    per_case: dict[str, Any] = {}
    for name in sorted({r["case"] for r in results if "utility" in r}):
        entry = entries[name]
        trials = sorted(int(t) for t in entry["passengers"])
        sticks = dict(zip(trials, entry["best_utilities"]))
        floor = REGRET_FLOOR_SHARE * max(entry["uncomfortable_regret_threshold"], 1e-12)
        mine = [r for r in results if r["case"] == name and "utility" in r]
        out: dict[str, Any] = {"trials": [r["trial"] for r in mine]}
        for k in (str(a) for a in REPORTED):
            medians = {
                m: float(
                    np.median(
                        [entry["methods"][m]["recommendation_regret_per_trial"][k][str(r["trial"])] for r in mine]
                    )
                )
                for m in (DEFAULT_METHOD, *BASELINES)
                if m in entry["methods"]
            }
            candidate = float(np.median([max(sticks[r["trial"]] - r["utility"][k], 0.0) for r in mine]))
            best = min(v for m, v in medians.items() if m in BASELINES)
            out[k] = {
                method: candidate,
                DEFAULT_METHOD: medians[DEFAULT_METHOD],
                "best_baseline": best,
                f"{method}_over_best_baseline": _ratio(candidate, best, floor),
                f"{DEFAULT_METHOD}_over_best_baseline": _ratio(medians[DEFAULT_METHOD], best, floor),
            }
        per_case[name] = out
    geometric = {
        k: {
            m: float(math.exp(np.mean([math.log(c[k][f"{m}_over_best_baseline"]) for c in per_case.values()])))
            for m in (method, DEFAULT_METHOD)
        }
        for k in (str(a) for a in REPORTED)
    }
    return {
        "method": method,
        "folder": str(folder.relative_to(ROOT.parent)),
        "cases": per_case,
        "geometric_mean_over_best_baseline": geometric,
        "skipped": [f"{r['case']} trial {r['trial']}" for r in results if "skipped" in r],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--method", required=True)
    parser.add_argument("--folder", type=Path, required=True, help="a scorecard folder with its scorecard.json")
    parser.add_argument("--trials", default="6,7", help="comma-separated trials (default 6,7)")
    parser.add_argument("--answers", type=int, default=max(REPORTED))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", default="pkpbo-cache")
    args = parser.parse_args()
    folder = args.folder.resolve()
    trials = [int(t) for t in args.trials.split(",") if t]
    names = sorted(p.name for p in (folder / "runs").iterdir() if p.is_dir())
    jobs = [(args.method, folder, name, t, args.answers, args.cache) for name in names for t in trials]
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(screen_trial, *job) for job in jobs]
        results = [f.result() for f in tqdm(futures, desc=f"screen {args.method}")]
    summary = {**summarize(args.method, folder, results), "answers": args.answers, "runs": results}
    out = ROOT / "results" / f"screen_{args.method}_{folder.name}_trials{'-'.join(map(str, trials))}.json"
    out.write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary["geometric_mean_over_best_baseline"], indent=2), "skipped:", summary["skipped"])


if __name__ == "__main__":
    main()

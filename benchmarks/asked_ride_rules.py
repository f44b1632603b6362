r"""Recommendation rules that count the answers, against the logged rules, on committed runs.

A rule that recommends a ride the passenger was asked needs no planner solve to judge:
the run CSV holds every asked ride's utility. This script rebuilds each noisy run's
comparisons after 5, 10, 20 and 30 answers and asks, among the rides asked so far:

* ``copeland``: the most wins minus losses (ties: the latest ride);
* ``most_wins``: the most wins (ties: the latest winner among them);
* ``bradley_terry``: the largest Bradley-Terry score (logistic, a ridge of 0.5);
* ``bradley_terry_lapse``: the same with a lapse, ``p = eps / 2 + (1 - eps) sigmoid``,
  ``eps = 0.2``, the noisy passengers' share of wrong answers;

beside the rules the runs logged (``answers``, ``asked``, ``latest_winner``, ``box``)
and the simple regret. It writes one row per run and budget (CSV) and prints, per
method, the geometric mean of each rule's ``(regret + 1)`` over the ``answers`` rule's
from 10 answers on::

    python benchmarks/asked_ride_rules.py benchmarks/results/screening_agree/handling \
        benchmarks/results/screening_agree/polar benchmarks/results/scorecard_r4/handling \
        benchmarks/results/scorecard_r4/polar --out benchmarks/results/asked_ride_rules.csv
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import minimize
from scipy.special import expit

LOGGED = ("answers", "asked", "latest_winner", "box")
BUDGETS = (5, 10, 20, 30)
LAPSE = 0.2


def asked_comparisons(run: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""The distinct rides a run asked and its decided comparisons, with the answer each came at.

    Returns:
        ``k`` utilities and ``k`` first-asked answers of the rides (in the order first
        asked, so the rides of the first ``n`` answers are a prefix), ``m x 2`` (winner,
        loser) indices and ``m`` answers of the comparisons; ties are left out.
    """
    thetas = [c for c in run.columns if c.startswith("theta_")]
    index: dict[tuple[float, ...], int] = {}
    utilities: list[float] = []
    first_asked: list[int] = []
    pairs: list[tuple[int, int]] = []
    answered: list[int] = []
    for iteration, pair in run[run.kind == "query"].groupby("iteration"):
        sides = []
        for _, ride in pair.iterrows():
            key = tuple(np.round(ride[thetas].to_numpy(float), 9))
            if key not in index:
                index[key] = len(index)
                utilities.append(float(ride.utility))
                first_asked.append(int(iteration))
            sides.append((index[key], bool(ride.won)))
        if len(sides) == 2 and sides[0][1] != sides[1][1]:
            winner, loser = sides if sides[0][1] else sides[::-1]
            pairs.append((winner[0], loser[0]))
            answered.append(int(iteration))
    return np.array(utilities), np.array(first_asked), np.array(pairs, dtype=int).reshape(-1, 2), np.array(answered)


def copeland(k: int, comparisons: np.ndarray) -> int:
    score = np.bincount(comparisons[:, 0], minlength=k) - np.bincount(comparisons[:, 1], minlength=k)
    return int(np.flatnonzero(score == score.max())[-1])


def most_wins(k: int, comparisons: np.ndarray) -> int:
    wins = np.bincount(comparisons[:, 0], minlength=k)
    best = set(np.flatnonzero(wins == wins.max()))
    return next(int(w) for w in comparisons[::-1, 0] if w in best)


def bradley_terry(k: int, comparisons: np.ndarray, lapse: float = 0.0, ridge: float = 0.5) -> int:
    def loss(score: np.ndarray) -> float:
        p = lapse / 2 + (1 - lapse) * expit(score[comparisons[:, 0]] - score[comparisons[:, 1]])
        return float(-np.log(p).sum() + ridge * (score**2).sum())

    return int(np.argmax(minimize(loss, np.zeros(k), method="L-BFGS-B").x))


def rule_regrets(run: pd.DataFrame, best_utility: float) -> list[dict]:
    r"""One row per budget: the regret of each counting rule, each logged rule and the simple regret."""
    all_utilities, first_asked, all_comparisons, answered = asked_comparisons(run)
    rows = []
    for answers in BUDGETS:
        comparisons = all_comparisons[answered <= answers]
        if len(comparisons) == 0:
            continue
        k = int((first_asked <= answers).sum())
        utilities = all_utilities[:k]
        picks = {
            "copeland": copeland(k, comparisons),
            "most_wins": most_wins(k, comparisons),
            "bradley_terry": bradley_terry(k, comparisons),
            "bradley_terry_lapse": bradley_terry(k, comparisons, LAPSE),
        }
        row = {"answers_n": answers, "simple": best_utility - utilities.max()}
        row.update({name: best_utility - utilities[i] for name, i in picks.items()})
        for rule in LOGGED:
            logged = run[(run.kind == f"recommendation:{rule}") & (run.iteration == answers)]
            row[rule] = best_utility - float(logged.utility.iloc[0]) if len(logged) else np.nan
        rows.append(row)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="scorecard folders (one course each)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    rows = []
    for folder in args.folders:
        for case in sorted(p for p in (folder / "runs").iterdir() if p.name.endswith("-noisy")):
            best = float(json.loads((case / "passenger.json").read_text())["best_utility"])
            for path in sorted(case.glob("*-trial*.csv")):
                run = pd.read_csv(path)
                if run.method.iloc[0] == "glisp":  # logs no rule
                    continue
                common = {"folder": folder.as_posix(), "case": case.name, "method": run.method.iloc[0]}
                rows += [{**common, "trial": int(run.trial.iloc[0]), **r} for r in rule_regrets(run, best)]
    table = pd.DataFrame(rows)
    table.to_csv(args.out, index=False)
    rules = ["simple", *LOGGED, "copeland", "most_wins", "bradley_terry", "bradley_terry_lapse"]
    late = table[(table.answers_n >= 10) & table.answers.notna()]
    ratio = np.exp(np.log((late[rules] + 1).div(late.answers + 1, axis=0)).groupby(late.method).mean())
    print(f"wrote {args.out}; geometric mean of (regret + 1) over the answers rule's, 10-30 answers:")
    print(ratio.assign(runs=late.groupby("method").size() // 3).round(2).to_string())


if __name__ == "__main__":
    main()

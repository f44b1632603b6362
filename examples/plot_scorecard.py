r"""
The scorecard: which method to pick
===================================

The committed scorecards of distinct passengers (``benchmarks/results/scorecard_distinct``,
made by ``pkpbo scorecard``; one folder per course): the regret of the ride each method
recommends (the one a passenger keeps) against the number of passenger answers, median
over the trials, for every case that was run: leave-one-out passengers, whose virtual
decision maker was built from the other four driving styles, and the misleading prior,
noise-free and with a noisy passenger. Every trial meets another passenger of the style,
and each trial's regret is measured against that passenger's own searched optimum.

This page reads the committed JSON summaries and draws them with the library's own
figure function; nothing is recomputed, so the figures are exactly what the data says.
Run: ``python examples/plot_scorecard.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt

import pkpbo
from botorch_pkpbo.methods import DEFAULT_METHOD
from pkpbo.simulation.scorecard_report import figure

# the repository this package is installed from (editable): the committed results live there
RESULTS = Path(pkpbo.__file__).resolve().parents[1] / "benchmarks" / "results" / "scorecard_distinct"
SHOWN = (DEFAULT_METHOD, "pk_pbo_paper", "pibo_pbo", "standard_pbo", "glisp")

for course in ("polar", "handling"):
    scorecard = json.loads((RESULTS / course / "scorecard.json").read_text())
    # the library's default, the paper's method and the three baselines; every method is in the JSON
    fig = figure(scorecard, columns=5, methods=SHOWN)
    fig.suptitle(f"{course} course: recommendation regret, median over passengers")

    # %%
    # The medians behind the figure, at the budgets a session reaches: each case's
    # best method at 10 and at 30 answers (lowest median recommendation regret).
    for case in scorecard["cases"]:
        best = {}
        for budget in (10, 30):
            medians = {
                m: v["recommendation_regret_median"][budget]
                for m, v in case["methods"].items()
                if m in SHOWN and v["recommendation_regret_median"][budget] is not None
            }
            winner = min(medians, key=lambda m: medians[m])
            best[budget] = f"{winner} ({medians[winner]:.0f})"
        name = f"{course} {case['study']} {case['passenger']} {case['noise']}"
        print(f"{name:36s} best @10: {best[10]:30s} best @30: {best[30]}")

plt.show()

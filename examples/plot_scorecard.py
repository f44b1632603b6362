r"""
The scorecard: which method to pick
===================================

The committed scorecard (``benchmarks/results/scorecard``, made by ``pkpbo
scorecard``): simple regret against the number of passenger answers, median over the
trials, for every case that was run: leave-one-out passengers, whose virtual decision
maker was built from the other four driving styles, and the misleading prior, noise-free
and with a noisy passenger. Regret is measured against one searched optimum per
passenger, the same in every case.

This page reads the committed JSON summary and draws it with the library's own
figure function; nothing is recomputed, so the figure is exactly what the data says.
Run: ``python examples/plot_scorecard.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt

import pkpbo
from pkpbo.study.scorecard import figure

# the repository this package is installed from (editable): the committed results live there
REPOSITORY = Path(pkpbo.__file__).resolve().parents[1]
SCORECARD = REPOSITORY / "benchmarks" / "results" / "scorecard" / "scorecard.json"

scorecard = json.loads(SCORECARD.read_text())
# the library's default against the three baselines; every method is in the JSON
fig = figure(scorecard, columns=4, methods=("pk_pbo", "pibo_pbo", "standard_pbo", "glisp"))

# %%
# The medians behind the figure, at the budgets a session reaches: each case's
# best method at 10 and at 30 answers (lowest median simple regret).
for case in scorecard["cases"]:
    best = {}
    for budget in (10, 30):
        medians = {m: v["simple_regret_median"][budget] for m, v in case["methods"].items()}
        winner = min(medians, key=lambda m: medians[m])
        best[budget] = f"{winner} ({medians[winner]:.0f})"
    name = f"{case['study']} {case['passenger']} {case['noise']}"
    print(f"{name:28s} best @10: {best[10]:24s} best @30: {best[30]}")

plt.show()

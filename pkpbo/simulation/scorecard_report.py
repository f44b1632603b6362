r"""The scorecard as a reader sees it: the Markdown summary, the goals table and the figure."""

from __future__ import annotations

from pathlib import Path
from typing import cast

import numpy as np

from botorch_pkpbo.methods import DEFAULT_METHOD
from pkpbo.simulation import baseline_ratio, report
from pkpbo.simulation import scorecard_summary as summary
from pkpbo.simulation.ride_goals import BASELINES, is_interior, ride_goals
from pkpbo.simulation.trust_goals import trust_goals

#: Answers at which the summary reports intervals and win shares.
REPORTED = (1, 5, 10, 20, 30, 50)
#: What :func:`figure` can draw: name -> the per-method key of ``scorecard.json``.
FIGURE_STATISTICS = {"recommendation": "recommendation_regret_median", "simple": "simple_regret_median"}
#: The method a ``scorecard.json`` judged before it named its ``judged_method``.
JUDGED_BEFORE_THE_KEY = "pk_pbo"


def track_name(track: str | None) -> str:
    r"""The track as committed results name it: the built-in course, or the file's name."""
    return "handling_course" if track is None else Path(track).name


def goals(case: dict, judged: str = DEFAULT_METHOD) -> list[tuple[str, bool, str]]:
    r"""The keep-learning goals of ``judged`` in one case (see :func:`scorecard_summary.goals`)."""
    return summary.goals(case, BASELINES, is_interior(case), judged)


def summary_goals(case: dict, judged: str = DEFAULT_METHOD) -> list[tuple[str, bool, str]]:
    r"""The goals the summary lists for ``judged`` in one case: those of "the ride a passenger
    keeps" (:func:`~pkpbo.simulation.ride_goals.ride_goals`) and "one passenger" (every ride's
    utility one number in all runs): ``(goal, met, numbers)``."""
    if judged not in case["methods"]:
        return []
    listed = [(goal.name, goal.met, goal.numbers()) for goal in ride_goals(case, judged)]
    one_passenger = summary.one_passenger_goal(case)
    return listed + ([one_passenger] if one_passenger is not None else [])


def beaten_lines(cases: list[dict]) -> list[str]:
    r"""The passengers whose searched optimum a run's ride beat, with both utilities."""
    beaten = {person: v for case in cases for person, v in case.get("optimum_beaten", {}).items()}
    if not beaten:
        return []
    listed = ", ".join(
        f"{person} ({v['searched']:.6g} searched, {v['best_ride_asked']:.6g} asked)"
        for person, v in sorted(beaten.items())
    )
    return [f"Searched optima beaten by a ride a run asked (those passengers are measured against it): {listed}.\n"]


def markdown(scorecard: dict) -> str:
    r"""``scorecard.md``: medians with 90% intervals, win shares, diagnostics and goals."""
    its = [i for i in REPORTED if i <= scorecard["iterations"]]
    judged = scorecard.get("judged_method", JUDGED_BEFORE_THE_KEY)
    commits = scorecard.get("runs_git_commits") or {"all methods": scorecard["git_commit"]}
    runs_by = ", ".join(f"{method} {commit}" for method, commit in commits.items())
    lines = [
        f"# Scorecard\n\nCommand: `{scorecard['command']}` (runs by commit: {runs_by}; "
        f"summary by {scorecard.get('summary_git_commit')}; wall time of this call "
        f"{scorecard['wall_time_s']:.0f} s with {scorecard['workers']} worker(s)).\n",
        "Simple regret (median over trials, [90% bootstrap interval of the median]) after n answers, "
        "against one optimum per passenger and track (searched; or the best ride a run asked, where it "
        "beats the search); recommendation regret at 10 and 20 answers and at the last; uncomfortable share "
        "of all queried rides; share of ride coordinates on a face of the box after answer 5.\n",
        *beaten_lines(scorecard["cases"]),
        "| case | method | trials | "
        + " | ".join(f"@{i}" for i in its)
        + " | rec. @10 | rec. @20 | rec. @last | uncomf. | on faces |",
        "|---|---|---|" + "---|" * (len(its) + 5),
    ]

    def fmt(value):
        return "-" if value is None else f"{value:.4g}"

    def with_ci(m: dict, key: str, i: int) -> str:
        values = m[key]
        cell = fmt(values[i] if i < len(values) else None)
        ci = m.get(key.replace("median", "ci90"), {}).get(str(i))
        return cell if not ci else f"{cell} [{ci[0]:.3g}, {ci[1]:.3g}]"

    for case in scorecard["cases"]:
        for method, m in case["methods"].items():
            cells = [with_ci(m, "simple_regret_median", i) for i in its]
            recs = [
                with_ci(m, "recommendation_regret_median", i) if i <= scorecard["iterations"] else "-" for i in (10, 20)
            ]
            face = (m.get("diagnostics") or {}).get("face_share_after_5")
            lines.append(
                f"| {case['study']} {case['passenger']} {case['noise']} | {method} | {m['trials']} | "
                + " | ".join(cells + recs)
                + f" | {fmt(m['recommendation_regret_median'][-1])} | "
                f"{m['uncomfortable_share']:.2f} | {fmt(face)} |"
            )
    lines += ratio_lines(scorecard["cases"], scorecard["iterations"])
    lines += challenger_lines(scorecard["cases"])
    lines += trust_goal_lines(scorecard["cases"], judged)
    lines += rules_table(scorecard)
    lines += [
        f"\n## Share of trials won (lowest simple regret among {judged} and the baselines)\n",
        "| case | answers | " + " | ".join((judged,) + BASELINES) + " |",
        "|---|---|" + "---|" * (1 + len(BASELINES)),
    ]
    for case in scorecard["cases"]:
        for i, shares in (case.get("win_share") or {}).items():
            if shares:
                lines.append(
                    f"| {case['study']} {case['passenger']} {case['noise']} | {i} | "
                    + " | ".join(fmt(shares.get(m)) for m in (judged,) + BASELINES)
                    + " |"
                )
    lines += [
        f"\n## Goals of {judged}, per case\n",
        'The goals of "the ride a passenger keeps" (`pkpbo.simulation.ride_goals`): "rec" is the '
        'median recommendation regret, "simple" the median simple regret, "best baseline" the '
        "lowest of standard_pbo, glisp and pibo_pbo at that budget.\n",
        "| case | goal | met | numbers |",
        "|---|---|---|---|",
    ]
    shortfalls = 0
    for case in scorecard["cases"]:
        for goal, met, numbers in summary_goals(case, judged):
            shortfalls += not met
            lines.append(
                f"| {case['study']} {case['passenger']} {case['noise']} | {goal} | "
                f"{'yes' if met else 'no'} | {numbers} |"
            )
    for goal, met, numbers in summary.one_optimum_per_passenger(scorecard["cases"]):
        shortfalls += not met
        lines.append(f"| all | {goal} | {'yes' if met else 'no'} | {numbers} |")
    lines.append(f"\nShortfalls: {shortfalls}.")
    lines.append(
        "\nThe virtual DM's own best grid theta, regret for the passenger: "
        + ", ".join(
            f"{c['passenger']} ({c['study']}, {c['noise']}) {c['dm_best_grid_regret']:.4g}" for c in scorecard["cases"]
        )
        + "."
    )
    return "\n".join(lines) + "\n"


#: Answers at which the methods' ratios to the best baseline are reported.
RATIO_BUDGETS = (5, 10, 20, 30)


def ratio_lines(cases: list[dict], iterations: int) -> list[str]:
    r"""The table of each method's recommendation regret over the best baseline's
    (:mod:`pkpbo.simulation.baseline_ratio`); empty for cases without per-trial regrets."""
    budgets = [i for i in RATIO_BUDGETS if i <= iterations]
    methods = list(dict.fromkeys(m for case in cases for m in case["methods"]))
    rows = {(r["group"], r["method"], r["answers"]): r for r in baseline_ratio.ratio_table(cases, methods, budgets)}
    if not rows:
        return []

    def cell(row: dict | None) -> str:
        if row is None:
            return "-"
        ci = row["ci"]
        return f"{row['ratio']:.3g}" + ("" if ci is None else f" [{ci[0]:.3g}, {ci[1]:.3g}]")

    lines = [
        "\n## Recommendation regret over the best baseline's\n",
        "Per case the method's median recommendation regret over the lowest median of standard_pbo, glisp and "
        "pibo_pbo (a baseline: of the other two); the geometric mean over the cases of the group, [90% bootstrap "
        "interval over passengers, each replicate against the same baseline]. Below 1: better than the best "
        "baseline of each case.\n",
        "| cases | method | " + " | ".join(f"@{i}" for i in budgets) + " | cases |",
        "|---|---|" + "---|" * (len(budgets) + 1),
    ]
    for group in baseline_ratio.GROUPS:
        for method in methods:
            found = [rows.get((group, method, i)) for i in budgets]
            if any(found):
                count = max(int(cast(int, r["cases"])) for r in found if r)
                lines.append(f"| {group} | {method} | " + " | ".join(map(cell, found)) + f" | {count} |")
    return lines


def challenger_lines(cases: list[dict]) -> list[str]:
    r"""Per method, over cases: where its challengers lie and how often they win
    (:func:`~pkpbo.simulation.scorecard_summary.challengers`, rides after answer 5)."""
    methods = list(dict.fromkeys(m for case in cases for m in case["methods"]))
    keys = ("challenger_distance_median_after_5", "challenger_win_share_after_5", "face_share_after_5")
    lines = [
        "\n## Challengers\n",
        "Of each pair after answer 5, the challenger is the ride farther from those asked before. Median over "
        "cases of: its distance to the nearest earlier ride (unit cube), the share of pairs it wins, and the share "
        "of the rides' coordinates on a face of the box.\n",
        "| method | distance | wins | on faces | cases |",
        "|---|---|---|---|---|",
    ]
    for method in methods:
        found = [(c["methods"][method].get("diagnostics") or {}) for c in cases if method in c["methods"]]
        medians = [np.median([d[k] for d in found if d.get(k) is not None] or [np.nan]) for k in keys]
        if np.isfinite(medians[0]):
            cells = ["-" if not np.isfinite(v) else f"{v:.3g}" for v in medians]
            lines.append(f"| {method} | " + " | ".join(cells) + f" | {len(found)} |")
    return lines if len(lines) > 5 else []


def trust_goal_lines(cases: list[dict], judged: str) -> list[str]:
    r"""The table of :func:`~pkpbo.simulation.trust_goals.trust_goals` for ``judged`` (empty
    where the cases hold no per-trial regrets, as scorecards written before them)."""
    if not any("recommendation_regret_per_trial" in m for c in cases for m in c["methods"].values()):
        return []
    goals = trust_goals(cases, judged)
    missed = sum(not goal.met for goal in goals)
    return [
        f"\n## Goals of {judged}: trusting the prior as far as the answers do\n",
        "`pkpbo.simulation.trust_goals`: geometric means with [90% bootstrap intervals over passengers]; "
        "per case medians over its passengers.\n",
        "| goal | met | numbers |",
        "|---|---|---|",
        *(f"| {goal.name} | {'yes' if goal.met else 'no'} | {goal.numbers()} |" for goal in goals),
        f"\nMissed: {missed} of {len(goals)}.",
    ]


#: Answers at which the recommendation rules are compared.
RULE_BUDGETS = (5, 10, 20, 30)


def best_baseline_recommendation(case: dict, i: int) -> float | None:
    r"""The lowest median recommendation regret of the baselines after ``i`` answers."""
    values = [
        case["methods"][m]["recommendation_regret_median"][i]
        for m in BASELINES
        if m in case["methods"] and i < len(case["methods"][m]["recommendation_regret_median"])
    ]
    values = [v for v in values if v is not None]
    return min(values) if values else None


def rules_table(scorecard: dict) -> list[str]:
    r"""Median recommendation regret of every logged rule, per case and method, beside the
    method's simple regret and the best baseline's recommendation (empty without rules)."""
    its = [i for i in RULE_BUDGETS if i <= scorecard["iterations"]]
    rows = []
    for case in scorecard["cases"]:
        name = f"{case['study']} {case['passenger']} {case['noise']}"
        for method, m in case["methods"].items():
            rules = m.get("recommendation_rules") or {}
            if not rules:
                continue
            simple = m["simple_regret_median"]
            rows.append(f"| {name} | {method} | (simple regret) | " + " | ".join(_fmt(simple[i]) for i in its) + " |")
            for rule, r in rules.items():
                rows.append(
                    f"| {name} | {method} | {rule} | " + " | ".join(_fmt(r["regret_median"][i]) for i in its) + " |"
                )
        best = [best_baseline_recommendation(case, i) for i in its]
        rows.append(f"| {name} | best baseline | (its recommendation) | " + " | ".join(map(_fmt, best)) + " |")
    if not rows:
        return []
    return [
        "\n## Recommendation rules (median regret of the recommended ride; the rides asked are the same)\n",
        "| case | method | rule | " + " | ".join(f"@{i}" for i in its) + " |",
        "|---|---|---|" + "---|" * len(its),
        *rows,
    ]


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.4g}"


def figure(
    scorecard: dict, columns: int = 6, methods: tuple[str, ...] | None = None, statistic: str = "recommendation"
):
    r"""Regret vs answers per case (median over trials), one panel per case, at most
    ``columns`` panels a row; only ``methods`` if given, one legend for all panels.

    Args:
        scorecard: A ``scorecard.json``'s content.
        columns: Panels per row at most.
        methods: The methods drawn (default: every method of a case).
        statistic: ``"recommendation"`` (the ride a passenger keeps) or ``"simple"``
            (the best ride asked).

    Returns:
        The matplotlib figure.
    """
    import matplotlib.pyplot as plt

    if statistic not in FIGURE_STATISTICS:
        raise ValueError(f"statistic must be one of {sorted(FIGURE_STATISTICS)}, not {statistic!r}")
    key = FIGURE_STATISTICS[statistic]
    n = len(scorecard["cases"])
    cols = max(1, min(columns, n))
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows + 0.6), squeeze=False, sharex=True)
    for ax, case in zip(axes.ravel(), scorecard["cases"]):
        for method, m in case["methods"].items():
            if methods is not None and method not in methods:
                continue
            y = np.array([np.nan if v is None else v for v in m[key]], dtype=float)
            ax.plot(np.arange(len(y)), y, color=report.COLORS.get(method), label=method, linewidth=1.4)
        ax.set_yscale("symlog", linthresh=10)
        ax.set_title(f"{case['passenger']} ({case['study']}, {case['noise']})", fontsize=9)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=10, frameon=False)
    fig.supxlabel("answers (PBO iterations)", y=0.06)
    fig.supylabel(f"{statistic} regret (median)")
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig

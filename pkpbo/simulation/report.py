r"""Regret bookkeeping, the summary table and the paper's Figs. 3-6 from tidy run data.

**Regret** = best achievable utility - utility of the queried theta. The best
achievable utility is searched once per passenger and track
(:func:`pkpbo.simulation.setup.best_achievable_utility`) and never moved by runs: a run
that beats it raises :class:`OptimumBeatenError`, so regrets of every case and every
method are on one scale. **Simple
regret** after ``k`` planner evaluations = regret of the best theta queried so far;
PBO iteration ``i`` is ``2 i`` evaluations (GLISp queries one theta per comparison).
A query is **uncomfortable** if its regret exceeds the regret of the median grid
theta (a uniform grid stands in for a random theta); the threshold is the same for
all methods.
"""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from botorch_pkpbo.methods import DEFAULT_METHOD, METHOD_SUMMARIES  # noqa: E402

#: A colour per method: every scorecard method, the earlier names and the ablation's variants.
COLORS = {
    "pk_pbo": "tab:red",
    "pk_pbo_average": "darkred",
    "pk_pbo_fade": "salmon",
    "pk_pbo_bma": "navy",
    "pk_pbo_keep": "darkgreen",
    "pk_pbo_keep_latest": "olive",
    "pk_pbo_keep5": "lime",
    "pk_pbo_keep_hedge": "teal",
    "pk_pbo_challenge_latest": "slategray",
    "pk_pbo_agree": "darkgoldenrod",
    "pk_pbo_agree_lapse": "peru",
    "pk_pbo_agree_drop": "darkorange",
    "pk_pbo_checked": "sandybrown",
    "pk_pbo_agree_pibo": "mediumseagreen",
    "pk_pbo_agree_exploit": "orchid",
    "pk_pbo_agree_mix": "darkcyan",
    "pk_pbo_agree_soft": "rosybrown",
    "pk_pbo_agree_sobol": "steelblue",
    "pk_pbo_agree_sobol1": "lightsteelblue",
    "pk_pbo_agree_open_answers": "yellowgreen",
    "pk_pbo_rank": "crimson",
    "pk_pbo_trust": "mediumblue",
    "pk_pbo_discrepancy": "darkmagenta",
    "pk_pbo_population": "indigo",
    "pk_pbo_population_handover": "slateblue",
    "pk_pbo_incumbent_first": "tab:pink",
    "pk_pbo_refine": "gold",
    "pk_pbo_refine10": "goldenrod",
    "pk_pbo_challenge": "tab:gray",
    "pk_pbo_hedge": "tab:brown",
    "pk_pbo_paper": "tab:purple",
    "pibo_pbo": "tab:green",
    "standard_pbo": "black",
    "glisp": "tab:cyan",
    "pk_pbo_r2": "tab:pink",
    "pk_pbo_hedge10": "tab:olive",
    "pk_pbo_agree_drop_lapse": "sandybrown",
    "pk_pbo_fixed_beta": "tab:red",
    "pk_pbo_learned_beta": "tab:orange",
}
THETA_COLUMNS = [f"theta_{i}" for i in range(5)]


#: A ride may beat the searched optimum by this much (relative), the planner's solve tolerance.
OPTIMUM_TOLERANCE = 1e-6


class OptimumBeatenError(RuntimeError):
    r"""A run found a better ride than the searched optimum: the regret scale is wrong."""


def add_regret(runs: pd.DataFrame, best_utility: float) -> tuple[pd.DataFrame, float]:
    r"""A ``regret`` column against ``best_utility``, which is never raised (a ride
    within the tolerance of the optimum has regret 0).

    Raises:
        OptimumBeatenError: If a row's utility beats ``best_utility`` by more than
            :data:`OPTIMUM_TOLERANCE` (relative): strengthen the optimum search
            (``refine_starts``, ``refine_evaluations``) rather than move the scale.
    """
    beaten = runs.utility > best_utility + OPTIMUM_TOLERANCE * max(1.0, abs(best_utility))
    if beaten.any():
        row = runs[beaten].sort_values("utility").iloc[-1]
        where = ", ".join(f"{k}={row[k]}" for k in ("method", "trial", "iteration") if k in row.index)
        raise OptimumBeatenError(
            f"{int(beaten.sum())} ride(s) beat the searched optimum {best_utility:.6g}, the best by "
            f"{row.utility - best_utility:.4g} ({where}); regret would be negative. Strengthen the search "
            "(StudyConfig.refine_starts / refine_evaluations) instead of raising the optimum from runs."
        )
    return runs.assign(regret=(best_utility - runs.utility).clip(lower=0.0)), float(best_utility)


def simple_regret(runs: pd.DataFrame, iterations: int) -> pd.DataFrame:
    r"""Simple regret per method, trial and PBO iteration ``0..iterations`` (0 is NaN)."""
    queries = runs[runs.kind == "query"]
    rows = []
    for (method, trial), group in queries.groupby(["method", "trial"]):
        by_eval = group.sort_values("evaluation")
        best_so_far = np.minimum.accumulate(by_eval.regret.to_numpy())
        evaluations = by_eval.evaluation.to_numpy()
        for i in range(iterations + 1):
            seen = evaluations <= 2 * i
            value = best_so_far[seen].min() if seen.any() else np.nan
            rows.append({"method": method, "trial": trial, "iteration": i, "simple_regret": value})
    return pd.DataFrame(rows)


def _list(values: pd.Series) -> list[float | None]:
    return [None if not np.isfinite(v) else float(v) for v in values]


def summarize(runs: pd.DataFrame, best_utility: float, threshold: float, iterations: int, command: str) -> dict:
    r"""The ``summary.json`` content (see the experiment issue for the shape)."""
    runs, best = add_regret(runs, best_utility)
    curves = simple_regret(runs, iterations)
    summary: dict = {
        "command": command,
        "best_utility": best,
        "uncomfortable_regret_threshold": threshold,
        "iterations": iterations,
    }
    for method, group in curves.groupby("method"):
        stats = group.groupby("iteration").simple_regret
        queries = runs[(runs.method == method) & (runs.kind == "query")]
        recs = runs[(runs.method == method) & (runs.kind == "recommendation")]
        summary[method] = {
            "simple_regret_median": _list(stats.median()),
            "simple_regret_min": _list(stats.min()),
            "simple_regret_max": _list(stats.max()),
            "recommendation_regret_median": _list(
                recs.groupby("iteration").regret.median().reindex(range(iterations + 1))
            ),
            "uncomfortable_share": float((queries.regret > threshold).mean()),
            "wall_time_s": float(runs[runs.method == method].groupby("trial").wall_time_s.first().sum()),
            "wall_time_per_trial_median_s": float(
                runs[runs.method == method].groupby("trial").wall_time_s.first().median()
            ),
            "trials": int(group.trial.nunique()),
            "simple_regret_ci90": {
                str(i): _interval(group[group.iteration == i].simple_regret) for i in _budgets(iterations)
            },
            "recommendation_regret_ci90": {
                str(i): _interval(recs[recs.iteration == i].regret) for i in _budgets(iterations)
            },
        }
    reference = next((m for m in REFERENCE_METHODS if m in summary), None)
    if reference is not None and "standard_pbo" in summary:
        summary["pk_reference_method"] = reference
        target = summary[reference]["simple_regret_median"][1]
        reached = [
            i for i, v in enumerate(summary["standard_pbo"]["simple_regret_median"]) if v is not None and v <= target
        ]
        summary["std_iterations_to_reach_pk_iteration1"] = reached[0] if reached else None
    return summary


#: The prior-informed method the others are read against, the first of these a study ran.
REFERENCE_METHODS = (DEFAULT_METHOD, "pk_pbo", "pk_pbo_fixed_beta")
#: The two statistics of a study's tables and figures: what the passenger keeps, and
#: the best ride asked so far (its simple regret).
STATISTICS = {"recommendation_regret": "recommendation", "simple_regret": "best ride asked"}


def _budgets(iterations: int) -> list[int]:
    return [i for i in (1, 5, 10, 15, 20, 30, 50) if i <= iterations]


def _interval(values: pd.Series) -> list[float] | None:
    from pkpbo.simulation.scorecard_summary import median_interval

    ci = median_interval(values.to_numpy(dtype=float))
    return None if ci is None else list(ci)


def standing(summary: dict, methods: list[str], statistic: str = "recommendation_regret") -> list[str]:
    r"""Plain sentences: where the study's reference method stands against each other
    method, per budget, by the median of ``statistic`` (a key of :data:`STATISTICS`).

    "ahead" / "behind" compare medians; "clearly" is added where the 90% intervals of
    the two medians do not overlap.
    """
    reference = summary.get("pk_reference_method")
    if reference not in summary:
        return []
    out = []
    for other in [m for m in methods if m != reference and m in summary]:
        parts = []
        for i in _budgets(summary["iterations"]):
            (a, ca), (b, cb) = (_median_and_interval(summary[m], statistic, i) for m in (reference, other))
            if a is None or b is None:
                continue
            word = "ahead" if a < b else "behind" if a > b else "level"
            separate = ca is not None and cb is not None and (ca[1] < cb[0] or cb[1] < ca[0])
            parts.append(f"@{i} {word}{' clearly' if separate and word != 'level' else ''} ({a:.4g} vs {b:.4g})")
        out.append(f"- {reference} against {other}: " + ", ".join(parts) + ".")
    return out


def _median_and_interval(method_summary: dict, statistic: str, i: int) -> tuple[float | None, list | None]:
    return method_summary[f"{statistic}_median"][i], method_summary.get(f"{statistic}_ci90", {}).get(str(i))


def _regret_cell(method_summary: dict, i: int, statistic: str = "simple_regret") -> str:
    r"""``median [90% interval]`` of ``statistic`` at answer ``i``."""
    value, ci = _median_and_interval(method_summary, statistic, i)
    if value is None:
        return "-"
    return f"{value:.4g}" + ("" if ci is None else f" [{ci[0]:.4g}, {ci[1]:.4g}]")


def method_sentence(summary: dict, method: str, budgets: tuple[int, ...] = (5, 10)) -> str:
    r"""One sentence on ``method``: its median recommendation regret with the 90%
    interval at ``budgets`` and at the last answer."""
    its = sorted({i for i in (*budgets, summary["iterations"]) if i <= summary["iterations"]})
    parts = [
        f"{_regret_cell(summary[method], i, 'recommendation_regret')} after {i}"
        for i in its
        if summary[method]["recommendation_regret_median"][i] is not None
    ]
    said = "; ".join(parts) if parts else "no recommendation recorded"
    return f"- **{method}** ({METHOD_SUMMARIES.get(method, 'a variant')}): {said}."


def title(summary: dict, methods: list[str]) -> str:
    r"""The summary's title: every method the study ran, the reference first."""
    reference = summary.get("pk_reference_method")
    others = [m for m in methods if m in summary and m != reference]
    named = f"{reference}{' (the default)' if reference == DEFAULT_METHOD else ''} against " if reference else ""
    return named + (", ".join(others[:-1]) + " and " + others[-1] if len(others) > 1 else "".join(others))


def preamble(summary: dict, methods: list[str]) -> list[str]:
    r"""What a newcomer needs before the numbers: title, passenger and their noise,
    prior, trials, what regret means, what the quick mode leaves out, and each method in
    one sentence."""
    config = summary["config"]
    quick = config.get("trials", 0) <= 5 and config.get("points_per_dim", 5) <= 3
    noise = (
        "answers without noise (always for the ride their utility ranks higher)"
        if config.get("noise", "none") == "none"
        else f"answers with noise (about {config.get('wrong_answer_rate', 0.2):.0%} of close calls wrong)"
    )
    lines = [
        "# " + ("Quick demo: " if quick else "") + title(summary, methods),
        "",
        f"A simulated passenger with the **{config['passenger_style']}** driving style {noise}, saying which of "
        f"two rides they prefer; the virtual decision maker was built from demonstration laps of the "
        f"{', '.join(config['dm_styles'])} styles (synthetic laps). "
        f"{summary[methods[0]]['trials']} trials of {summary['iterations']} answers per method.",
        "",
        "**Regret** is the passenger's utility (the log-likelihood of a ride under their driver model) of the best "
        "ride they could get, found by a search over the whole box, minus that of a ride; lower is better, 0 is the "
        "best ride. The **recommendation** after n answers is the ride the method would keep; the **best ride "
        "asked** is the best of the rides shown so far (its regret is the *simple regret*).",
    ]
    if quick:
        lines += [
            "",
            "This is the **quick mode**, a smoke test rather than the measurement: a 3^5 grid for the prior, 10 m "
            "planner steps, few trials and answers, and without the paper's method (`pk_pbo_paper`). Its intervals "
            "are wide; the measurement that counts is the scorecard (`docs/experiment.rst`, `pkpbo scorecard`).",
        ]
    if config.get("noise", "none") == "none" and not config.get("individual_passengers", False):
        lines += [
            "",
            "Every trial meets the same noise-free passenger, so a method whose pairs do not depend on its seed "
            "(the default and the paper's method) makes the same run in every trial, and its interval has no "
            "width; the scorecard meets a new passenger in every trial.",
        ]
    lines += ["", "Median recommendation regret [90% interval of the median] by answers:", ""]
    lines += [method_sentence(summary, m) for m in methods if m in summary]
    return lines + [""]


def _statistic_table(summary: dict, methods: list[str], statistic: str) -> list[str]:
    its = _budgets(summary["iterations"])
    head = f"| method | trials | {' | '.join(f'{STATISTICS[statistic]} @ {i}' for i in its)} |"
    head += " uncomfortable share | time per trial (s, median) |" if statistic == "recommendation_regret" else ""
    columns = len(its) + (4 if statistic == "recommendation_regret" else 2)
    lines = [head, "|" + "---|" * columns]
    for m in methods:
        s = summary[m]
        row = f"| {m} | {s['trials']} | " + " | ".join(_regret_cell(s, i, statistic) for i in its) + " |"
        if statistic == "recommendation_regret":
            row += f" {s['uncomfortable_share']:.2f} | {_per_trial_seconds(s):.0f} |"
        lines.append(row)
    return lines


def _per_trial_seconds(method_summary: dict) -> float:
    if "wall_time_per_trial_median_s" in method_summary:
        return method_summary["wall_time_per_trial_median_s"]
    return method_summary["wall_time_s"] / max(method_summary["trials"], 1)


def markdown_table(summary: dict, methods: list[str]) -> str:
    r"""Recommendation and best ride asked per budget (median [90% interval of the
    median]), where the reference method stands, and the rest."""
    lines = preamble(summary, methods) if "config" in summary else []
    lines += ["Regret of the recommendation (median [90% interval of the median]):", ""]
    lines += _statistic_table(summary, methods, "recommendation_regret")
    lines += ["", "Regret of the best ride asked (simple regret; median [90% interval of the median]):", ""]
    lines += _statistic_table(summary, methods, "simple_regret")
    reference = summary.get("pk_reference_method")
    if standing(summary, methods):
        lines += [
            "",
            f"Where {reference} stands (median recommendation regret; 'clearly' = the 90% intervals of "
            "the medians do not overlap):",
            "",
        ]
        lines += standing(summary, methods)
    if reference and "std_iterations_to_reach_pk_iteration1" in summary:
        reached = summary["std_iterations_to_reach_pk_iteration1"]
        needs = "does not, in these answers," if reached is None else f"needs {reached} answer{'s' * (reached != 1)}"
        lines += [
            "",
            f"Standard PBO {needs} to ask a ride as good as the best {reference} asked after 1 answer (medians).",
        ]
    lines.append(
        f"\nUncomfortable: regret above {summary['uncomfortable_regret_threshold']:.4g} "
        "(the regret of the median grid theta). Reproduce: `" + summary["command"] + "`"
    )
    return "\n".join(lines) + "\n"


def fig3_regret_one_run(runs: pd.DataFrame, trial: int = 0):
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for method in runs.method.unique():
        q = runs[(runs.method == method) & (runs.trial == trial) & (runs.kind == "query")]
        if q.empty:
            continue
        color = COLORS[method]
        won, lost = q[q.won], q[~q.won]
        ax.scatter(won.iteration, won.regret, marker="+", color=color, s=40, label=f"{method}: preferred")
        ax.scatter(
            lost.iteration,
            lost.regret,
            marker="o",
            facecolors="none",
            edgecolors=color,
            s=20,
            label=f"{method}: less preferred",
        )
        ax.plot(q.groupby("iteration").regret.min().cummin(), color=color, label=f"{method}: simple regret")
    ax.set_yscale("symlog")
    ax.set_xlabel("answers")
    ax.set_ylabel("regret")
    ax.legend(fontsize="small")
    ax.set_title(f"Regret of every query, trial {trial}")
    fig.tight_layout()
    return fig


def fig4_simple_regret(curves: pd.DataFrame, runs: pd.DataFrame | None = None):
    r"""Fig. 4: medians over trials with the 90% interval of the median, per answer, of
    the best ride asked (left) and, given ``runs`` with a ``regret`` column, of the
    recommendation (right): the statistic of the summary's tables."""
    from pkpbo.simulation.scorecard_summary import median_interval

    panels = [("simple_regret", curves)]
    if runs is not None and (runs.kind == "recommendation").any():
        panels.append(
            ("recommendation_regret", runs[runs.kind == "recommendation"].rename(columns={"regret": "value"}))
        )
    fig, axes = plt.subplots(1, len(panels), figsize=(8 * len(panels), 4.5), squeeze=False)
    for ax, (statistic, table) in zip(axes[0], panels):
        column = "simple_regret" if statistic == "simple_regret" else "value"
        for method, group in table[table.iteration > 0].groupby("method"):
            by_answer = group.groupby("iteration")[column]
            median = by_answer.median()
            ci = np.array([median_interval(v.to_numpy(dtype=float)) or (np.nan, np.nan) for _, v in by_answer])
            ax.plot(median.index, median.to_numpy(), color=COLORS.get(method), label=method, linewidth=1.2)
            ax.fill_between(median.index, ci[:, 0], ci[:, 1], color=COLORS.get(method), alpha=0.15)
        ax.set_yscale("symlog")
        ax.set_xlabel("answers (GLISp: the same number of planner evaluations, two per answer)")
        ax.set_ylabel(f"regret of the {STATISTICS[statistic]} (median, 90% interval)")
        ax.legend()
    fig.tight_layout()
    return fig


def fig5_queried_styles(runs: pd.DataFrame, trajectory, limits):
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.5), gridspec_kw={"width_ratios": [2, 1]})
    for method in runs.method.unique():
        q = runs[(runs.method == method) & (runs.kind == "query")]
        for theta in q[THETA_COLUMNS].to_numpy():
            lap = trajectory(theta)
            if lap is None:
                continue
            left.plot(lap.df.s, lap.df.v * 3.6, color=COLORS[method], alpha=0.15, linewidth=0.6)
            right.scatter(
                lap.df.a_y / limits.a_y_max, lap.df.a_x / limits.a_x_max, s=1, color=COLORS[method], alpha=0.1
            )
        left.plot([], [], color=COLORS[method], label=method)
    left.set_xlabel("s [m]")
    left.set_ylabel("speed [km/h]")
    left.legend()
    right.set_xlabel(r"$a_y/a_{y,\max}$")
    right.set_ylabel(r"$a_x/a_{x,\max}$")
    right.set_aspect("equal")
    fig.suptitle("Queried driving styles, all trials, by method")
    fig.tight_layout()
    return fig


def fig6_final_laps(runs: pd.DataFrame, trajectory, passenger_model, dm_model, trial: int = 0):
    fig, ax = plt.subplots(figsize=(11, 4.2))
    final = runs[(runs.kind == "recommendation") & (runs.trial == trial)]
    final = final[final.iteration == final.iteration.max()]
    lap = None
    for _, row in final.iterrows():
        lap = trajectory(row[THETA_COLUMNS].to_numpy(dtype=float))
        if lap is not None:
            ax.plot(lap.df.s, lap.df.v * 3.6, color=COLORS.get(row.method), label=f"{row.method} (recommended last)")
    if lap is not None:
        s = lap.df.s.to_numpy()
        for model, color, label in (
            (passenger_model, "tab:green", "passenger driver model"),
            (dm_model, "0.5", "virtual DM driver model"),
        ):
            mean, var = model.predict(s)
            ax.fill_between(
                s,
                (mean - 2 * np.sqrt(var)) * 3.6,
                (mean + 2 * np.sqrt(var)) * 3.6,
                color=color,
                alpha=0.3,
                label=f"{label} (2 sigma)",
            )
    ax.set_xlabel("s [m]")
    ax.set_ylabel("speed [km/h]")
    ax.legend(fontsize="small")
    fig.tight_layout()
    return fig


def write_summary(summary: dict, methods: list[str], folder) -> None:
    (folder / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (folder / "summary.md").write_text(markdown_table(summary, methods))


#: Per-iteration diagnostics of :func:`fig_diagnostics`: column, axis label, log scale.
DIAGNOSTICS_PANELS = (
    ("simple_regret", "simple regret", True),
    ("face_share", "share of coordinates on a face", False),
    ("nearest_distance", "distance to nearest earlier ride (unit cube)", True),
    ("outputscale", "fitted outputscale", True),
    ("acquisition_value", "EUBO of the pair", False),
)


def fig_diagnostics(runs: pd.DataFrame, iterations: int, title: str = ""):
    r"""Medians over trials, per answer, of the run CSVs' diagnostics, one line per method.

    Args:
        runs: Run rows with a ``regret`` column (:func:`add_regret`) and the
            diagnostics columns of :mod:`pkpbo.simulation.runs`.
        iterations: Answers shown.
        title: Figure title (e.g. the case).

    Returns:
        A matplotlib figure with one panel per :data:`DIAGNOSTICS_PANELS` entry.
    """
    curves = simple_regret(runs, iterations)
    queries = runs[runs.kind == "query"]
    fig, axes = plt.subplots(1, len(DIAGNOSTICS_PANELS), figsize=(3.3 * len(DIAGNOSTICS_PANELS), 3.0))
    for ax, (column, label, log) in zip(axes, DIAGNOSTICS_PANELS):
        for method in sorted(set(runs.method)):
            if column == "simple_regret":
                series = curves[curves.method == method].groupby("iteration").simple_regret.median()
            elif column in queries and queries[queries.method == method][column].notna().any():
                series = queries[queries.method == method].groupby("iteration")[column].median()
            else:
                continue
            ax.plot(series.index, series.to_numpy(dtype=float), label=method, color=COLORS.get(method), linewidth=1.2)
        ax.set_xlabel("answers")
        ax.set_title(label, fontsize=9)
        if log:
            ax.set_yscale("symlog", linthresh=1e-3 if column == "nearest_distance" else 1.0)
    axes[0].legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig

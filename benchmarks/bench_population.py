r"""A study of many passengers, simulated: does each new passenger gain from the earlier ones?

A sequence of simulated passengers, the distinct passengers of the scorecard
(``benchmarks/results/scorecard_distinct``: person ``k`` of a style, noise-free, with the
virtual DM built from the other styles' laps), answers 10 pairs each, one after another.
Three arms, the same passengers:

* ``dm_only_default``: the default method (``pk_pbo_checked``) with the DM alone;
* ``dm_only_rank``: the rank-weighted method (``pk_pbo_rank``) with the DM alone;
* ``population_rank``: ``pk_pbo_rank`` (or ``--method``) with the DM and, as sources, the answers of every
  passenger before it in the sequence (:class:`~botorch_pkpbo.comparisons.ComparisonSet`,
  weighed by the passenger's own held-out answers, as ``pkpbo study new
  --earlier-passengers`` does).

The DM-only arms do not depend on the order (a noise-free passenger, a seeded loop): one
run per passenger. ``population_rank`` runs every passenger of ``--orders`` random orders,
and of the *extreme-after-interior* sequences: the interior passengers (smooth, brisk,
sporty) first, then one extreme passenger (relaxed or racing), for each extreme one.
Regret is the passenger's optimum on this machine (the one the scorecard's runs recorded
in ``passenger.json`` where this machine's passenger is theirs, else searched here;
``yardsticks.json``) minus the utility of the recommendation after 3, 5 and 10 answers;
ratios floor regrets at a thousandth of the passenger's uncomfortable threshold, as the
scorecard does.

Every run is kept as JSON under ``--output`` (a run is made once: an interrupted
benchmark resumes); the summary and the figure are rewritten from them:
``benchmarks/results/bench_population/<course>/summary.json`` and ``population.png``.

Run: ``python benchmarks/bench_population.py --course handling`` (and ``--course polar``);
``--workers 2`` spreads the orders over processes.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from tqdm import tqdm  # noqa: E402

from botorch_pkpbo.comparisons import ComparisonSet  # noqa: E402
from botorch_pkpbo.loop import PBOLoop  # noqa: E402
from botorch_pkpbo.methods import DEFAULT_METHOD  # noqa: E402
from pkpbo.simulation.experiment import cached_setup  # noqa: E402
from pkpbo.simulation.runs import reset_passenger  # noqa: E402
from pkpbo.simulation.scorecard import cases  # noqa: E402
from pkpbo.simulation.scorecard_folder import recorded_optimum, recorded_passenger  # noqa: E402
from pkpbo.simulation.setup import StudyConfig, passenger_fingerprint  # noqa: E402

ROOT = Path(__file__).resolve().parent
#: Per course: the track, the scorecard folder whose passengers are met, the styles and trials.
COURSES: dict[str, dict[str, Any]] = {
    "handling": {"track": None, "styles": ("relaxed", "smooth", "brisk", "sporty", "racing"), "trials": (0, 1)},
    "polar": {
        "track": "benchmarks/tracks/polar_course.csv",
        "styles": ("relaxed", "brisk", "racing"),
        "trials": (0, 1, 2, 3),
    },
}
INTERIOR = ("smooth", "brisk", "sporty")
ANSWERS = 10
REPORTED = (3, 5, 10)
ARMS = {"dm_only_default": DEFAULT_METHOD, "dm_only_rank": "pk_pbo_rank", "population_rank": "pk_pbo_rank"}
REGRET_FLOOR_SHARE = 1e-3


@dataclass(frozen=True)
class Passenger:
    r"""Person ``trial`` of ``style``, met as in the scorecard's case ``loo-<style>-none``."""

    style: str
    trial: int

    @property
    def name(self) -> str:
        return f"{self.style}~{self.trial}"


def population(course: str) -> list[Passenger]:
    r"""The course's passengers, style by style."""
    spec = COURSES[course]
    return [Passenger(style, trial) for style in spec["styles"] for trial in spec["trials"]]


def setup_of(course: str, passenger: Passenger, cache: Path):
    r"""The passenger's study setup: measured against the optimum the scorecard's runs
    recorded where this machine's passenger is theirs (the same grid utilities), else
    against this machine's own searched optimum (another machine can fit another driver
    model from the same person's laps)."""
    case = next(c for c in cases() if c.name == f"loo-{passenger.style}-none")
    base = StudyConfig(track=COURSES[course]["track"], iterations=ANSWERS, individual_passengers=True)
    config = case.config(base).for_trial(passenger.trial)
    recorded = _recorded(course, passenger.style, passenger.trial)
    setup = cached_setup(config, cache, recorded_optimum(recorded))
    if (
        recorded is not None
        and passenger_fingerprint(setup)["grid_utilities_sha256"] != recorded["grid_utilities_sha256"]
    ):
        setup = cached_setup(config, cache)  # this machine's passenger: its own optimum
    return setup


@functools.cache
def _recorded(course: str, style: str, trial: int) -> dict[str, object] | None:
    r"""The passenger of the scorecard's case ``loo-<style>-none`` its runs of ``trial`` recorded."""
    folder = ROOT / "results" / "scorecard_distinct" / course / "runs" / f"loo-{style}-none"
    return recorded_passenger(folder, trial)


def yardsticks(course: str, out: Path, cache: Path) -> dict[str, float]:
    r"""Each passenger's optimum on this machine (:func:`setup_of`), kept in ``yardsticks.json``."""
    path = out / "yardsticks.json"
    known = json.loads(path.read_text()) if path.exists() else {}
    for passenger in population(course):
        if passenger.name not in known:
            known[passenger.name] = float(setup_of(course, passenger, cache).best_utility)
            path.write_text(json.dumps(known, indent=2) + "\n")
    return known


def run(setup, trial: int, method: str, sources: dict[str, ComparisonSet]) -> dict[str, Any]:
    r"""``ANSWERS`` answers of the passenger; the recommendation's regret after each."""
    settings = setup.config.pbo_settings(trial, method)
    loop = PBOLoop(settings, prior=setup.prior, sources=sources or None)
    reset_passenger(setup, trial)
    winners, losers, regret = [], [], [float(setup.regret(setup.passenger.utility(loop.best()[0])))]
    start = time.perf_counter()
    for _ in range(ANSWERS):
        a, b = loop.ask()
        a_wins = bool(setup.passenger.prefer(a, b))
        loop.tell("a" if a_wins else "b")
        winners.append((a if a_wins else b).tolist())
        losers.append((b if a_wins else a).tolist())
        regret.append(float(setup.regret(setup.passenger.utility(loop.best()[0]))))
    return {
        "passenger": setup.config.passenger_name,
        "method": method,
        "sources": list(sources),
        "regret": regret,
        "winners": winners,
        "losers": losers,
        "rank_weights": loop.rank_weights,
        "uncomfortable_threshold": float(setup.uncomfortable_threshold),
        "best_utility": float(setup.best_utility),
        "wall_time_s": time.perf_counter() - start,
    }


def _source(record: dict[str, Any]) -> ComparisonSet:
    d = len(record["winners"][0])
    return ComparisonSet.from_rides(record["winners"], record["losers"], d=d)


def run_sequence(
    course: str,
    arm: str,
    label: str,
    sequence: list[Passenger],
    prefix: int | None,
    out: Path,
    cache: str,
    method: str | None = None,
) -> list[str]:
    r"""The runs of one sequence, each after the ones before it (kept as JSON, made once).

    With ``population_rank`` a passenger's sources are the answers of every run before
    it, or of the first ``prefix`` runs only where ``prefix`` is given (each extreme
    passenger after the same interior ones). ``method`` replaces the arm's method (:data:`ARMS`)."""
    torch.set_num_threads(1)  # PairwiseGP fits were far slower with more threads on 2 cores
    warnings.filterwarnings("ignore")
    done: list[Path] = []
    for position, passenger in enumerate(sequence):
        path = out / "runs" / arm / f"{label}-{position:02d}-{passenger.name}.json"
        if not path.exists():
            before = done if prefix is None else done[: min(position, prefix)]
            earlier = [json.loads(p.read_text()) for p in before] if arm == "population_rank" else []
            sources = {record["passenger"]: _source(record) for record in earlier}
            record = run(setup_of(course, passenger, Path(cache)), passenger.trial, method or ARMS[arm], sources)
            record.update({"order": label, "position": position})
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps(record) + "\n")
            tmp.replace(path)
        done.append(path)
    return [p.name for p in done]


def sequences(course: str, orders: int, seed: int) -> dict[str, tuple[list[Passenger], int | None]]:
    r"""``orders`` random orders of the population, and the interior passengers followed
    by every extreme one, each with the interior ones alone as sources (``prefix``)."""
    people = population(course)
    rng = np.random.default_rng(seed)
    out: dict[str, tuple[list[Passenger], int | None]] = {
        f"order{k}": ([people[i] for i in rng.permutation(len(people))], None) for k in range(orders)
    }
    interior = [p for p in people if p.style in INTERIOR]
    out["after-interior"] = ([*interior, *(p for p in people if p.style not in INTERIOR)], len(interior))
    return out


def _ratio(regret: float, reference: float, floor: float) -> float:
    return max(regret, floor) / max(reference, floor)


def _measured(record: dict[str, Any], course: str, sticks: dict[str, float]) -> dict[str, Any]:
    r"""``record`` with its regrets against the passenger's optimum on this machine
    (``sticks``): a run kept without its ``best_utility`` was measured against the one
    the scorecard's runs recorded."""
    used = record.get("best_utility")
    if used is None:
        style, trial = record["passenger"].split("~")
        used = recorded_optimum(_recorded(course, style, int(trial)))
    shift = sticks[record["passenger"]] - float(used)
    return {**record, "regret": [r + shift for r in record["regret"]]}


def summarize(course: str, out: Path, orders: int, seed: int, sticks: dict[str, float]) -> dict[str, Any]:
    r"""Medians over orders of the k-th passenger's regret and its ratio to the DM-only arms,
    every regret against the passenger's optimum on this machine (``sticks``)."""

    def read(paths: list[Path]) -> list[dict[str, Any]]:
        return [_measured(json.loads(p.read_text()), course, sticks) for p in paths]

    single = {
        arm: {r["passenger"]: r for r in read(sorted((out / "runs" / arm).glob("single-*.json")))}
        for arm in ("dm_only_default", "dm_only_rank")
    }
    population_runs = read(sorted((out / "runs" / "population_rank").glob("*.json")))
    rows = []
    for record in population_runs:
        name = record["passenger"]
        if name not in single["dm_only_default"]:
            continue
        default, rank = single["dm_only_default"][name], single["dm_only_rank"].get(name)
        floor = REGRET_FLOOR_SHARE * max(record["uncomfortable_threshold"], 1e-12)
        for answers in REPORTED:
            rows.append(
                {
                    "order": record["order"],
                    "position": record["position"] + 1,
                    "passenger": name,
                    "answers": answers,
                    "regret": record["regret"][answers],
                    "dm_only_default": default["regret"][answers],
                    "dm_only_rank": math.nan if rank is None else rank["regret"][answers],
                    "ratio_to_default": _ratio(record["regret"][answers], default["regret"][answers], floor),
                    "ratio_to_rank": math.nan
                    if rank is None
                    else _ratio(record["regret"][answers], rank["regret"][answers], floor),
                    "weight_of_earlier": sum(
                        w for n, w in record["rank_weights"].items() if n not in ("prior", "answers")
                    ),
                }
            )
    random_rows = [r for r in rows if r["order"].startswith("order")]
    by_position: dict[str, dict[str, dict[str, float]]] = {}
    for answers in REPORTED:
        at = [r for r in random_rows if r["answers"] == answers]
        by_position[str(answers)] = {
            str(k): {
                key: float(np.median([r[key] for r in at if r["position"] == k]))
                for key in (
                    "regret",
                    "dm_only_default",
                    "dm_only_rank",
                    "ratio_to_default",
                    "ratio_to_rank",
                    "weight_of_earlier",
                )
            }
            for k in sorted({r["position"] for r in at})
        }
    from_fifth = {
        reference: {
            str(answers): _median_and_orders(
                [r[reference] for r in random_rows if r["answers"] == answers and r["position"] >= 5]
            )
            for answers in REPORTED
        }
        for reference in ("ratio_to_default", "ratio_to_rank")
    }
    extreme: dict[str, dict[str, dict[str, float]]] = {}
    for r in rows:
        if r["order"] == "after-interior" and r["passenger"].split("~")[0] not in INTERIOR:
            for reference in ("ratio_to_default", "ratio_to_rank"):
                extreme.setdefault(reference, {}).setdefault(r["passenger"], {})[str(r["answers"])] = r[reference]
    methods = sorted({r["method"] for r in population_runs})
    wall = {arm: float(np.median([r["wall_time_s"] for r in single[arm].values()])) for arm in single}
    wall["population_rank"] = float(np.median([r["wall_time_s"] for r in population_runs]))
    return {
        "course": course,
        "passengers": [p.name for p in population(course)],
        "orders": orders,
        "seed": seed,
        "answers": ANSWERS,
        "runs": {"population_rank": len(population_runs), **{arm: len(single[arm]) for arm in single}},
        "optimum_here": sticks,
        "median_by_position": by_position,
        "from_fifth_passenger": from_fifth,
        "extreme_after_interior": extreme,
        "wall_time_per_run_median_s": wall,
        "population_method": methods[0] if len(methods) == 1 else methods,
        "command": f"python benchmarks/bench_population.py --course {course} --orders {orders} --seed {seed}"
        + ("" if methods == [ARMS["population_rank"]] else f" --method {methods[0]}")
        + ("" if out == ROOT / "results" / "bench_population" / course else f" --output {_relative(out)}"),
    }


def _relative(path: Path) -> str:
    r"""``path`` relative to the repository (as given where it lies outside)."""
    try:
        return str(path.resolve().relative_to(ROOT.parent))
    except ValueError:
        return str(path)


def _median_and_orders(values: list[float]) -> dict[str, float]:
    if not values:
        return {"median": math.nan, "geometric_mean": math.nan, "runs": 0}
    return {
        "median": float(np.median(values)),
        "geometric_mean": float(np.exp(np.mean(np.log(values)))),
        "runs": len(values),
    }


def figure(summary: dict[str, Any], path: Path) -> None:
    r"""The k-th passenger's median regret after 3, 5 and 10 answers against k, per arm
    (top), and the median ratio of ``population_rank``'s to each DM-only arm's (bottom)."""
    fig, axes = plt.subplots(2, len(REPORTED), figsize=(4 * len(REPORTED), 6.4), sharex=True)
    for column, answers in enumerate(REPORTED):
        at = summary["median_by_position"][str(answers)]
        ks = [int(k) for k in at]
        top, bottom = axes[0, column], axes[1, column]
        for key, label, style in (
            ("regret", f"with earlier passengers ({summary['population_method']})", "o-"),
            ("dm_only_default", f"DM only ({DEFAULT_METHOD})", "s--"),
            ("dm_only_rank", "DM only (pk_pbo_rank)", "^:"),
        ):
            top.plot(ks, [max(at[str(k)][key], 1e-3) for k in ks], style, label=label)
        for key, label, style in (
            ("ratio_to_default", f"over DM only ({DEFAULT_METHOD})", "s--"),
            ("ratio_to_rank", "over DM only (pk_pbo_rank)", "^:"),
        ):
            bottom.plot(ks, [at[str(k)][key] for k in ks], style, label=label)
        bottom.axhline(0.5, color="grey", lw=0.8, ls="-.", label="goal from k = 5 (3 and 5 answers)")
        top.set_yscale("log")
        bottom.set_yscale("log")
        top.set_title(f"after {answers} answers")
        bottom.set_xlabel("k (the passenger's place in the study)")
    axes[0, 0].set_ylabel("recommendation regret\n(median over orders)")
    axes[1, 0].set_ylabel("regret with earlier passengers\nover DM only (median ratio)")
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle(f"{summary['course']}: {len(summary['passengers'])} passengers, {summary['orders']} random orders")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--course", choices=sorted(COURSES), default="handling")
    parser.add_argument("--orders", type=int, default=8, help="random orders of the passengers (default 8)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the orders")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", default="pkpbo-cache")
    parser.add_argument(
        "--output", type=Path, default=None, help="default benchmarks/results/bench_population/<course>"
    )
    parser.add_argument(
        "--method", default=ARMS["population_rank"], help="the method of the arm with the earlier passengers"
    )
    parser.add_argument("--summarize-only", action="store_true", help="rewrite the summary from the runs there")
    args = parser.parse_args()
    out = args.output or ROOT / "results" / "bench_population" / args.course
    people = population(args.course)
    jobs = [
        (args.course, arm, f"single-{p.name}", [p], None, out, args.cache)
        for arm in ("dm_only_default", "dm_only_rank")
        for p in people
    ]
    for label, (sequence, prefix) in sequences(args.course, args.orders, args.seed).items():
        jobs.append((args.course, "population_rank", label, sequence, prefix, out, args.cache, args.method))
    if args.summarize_only:
        jobs = []
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(run_sequence, *job) for job in jobs]
        for future in tqdm(futures, desc=f"population {args.course}: sequences"):
            future.result()
    summary = summarize(args.course, out, args.orders, args.seed, yardsticks(args.course, out, Path(args.cache)))
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    figure(summary, out / "population.png")
    print(json.dumps({k: summary[k] for k in ("from_fifth_passenger", "extreme_after_interior")}, indent=2))


if __name__ == "__main__":
    main()

r"""A screen, not a verdict: other first challengers for a study's passenger, on committed runs.

``pk_pbo_population``'s first 3 challengers are the earlier passengers' best rides, the one
of highest EUBO against the incumbent under the rank-weighted model. This screen replays
the first 3 pairs of every counted run of a population benchmark
(``population_ceiling.counted``) with another choice, the noise-free passenger answering,
each pair the incumbent against the challenger (so the recommendation after 3 answers is
the last winner, as in the runs), and reports the ratio to the DM-only default's regret
after 3 answers beside the run's own:

* ``mixture_win`` / ``mixture_ei``: each earlier passenger's answers model is a hypothesis
  of this passenger's utility, weighed by the likelihood of this passenger's answers so
  far (uniform before the first); the challenger maximizes the weighed probability of
  beating the incumbent, or the weighed expected improvement over it;
* ``eubo_best_rides``: the runs' own loop replayed for 3 answers (a check: its ratio is
  the run's); ``eubo_all_rides``: that loop with every ride the earlier passengers rode
  beside their best rides as the challengers to choose from (by EUBO, as the runs);
* ``..._best_rides``: among the earlier passengers' best rides; ``..._all_rides``: among
  their best rides and every ride they rode.

Run: ``python benchmarks/screen_population_challengers.py --folder
benchmarks/results/bench_population_pk_pbo_population_handover/polar --course polar``;
writes ``screen_population_challengers.json`` beside the runs.
"""

from __future__ import annotations

import argparse
import json
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from bench_population import (
    REGRET_FLOOR_SHARE,
    Passenger,
    _measured,
    _median_and_orders,
    _ratio,
    _relative,
    _source,
    setup_of,
)
from population_ceiling import SOURCE_METHOD, counted, earlier_runs, regret_of
from tqdm import tqdm

from botorch_pkpbo.fitting import ModelBuilder
from botorch_pkpbo.loop import PBOLoop
from botorch_pkpbo.methods import POPULATION_METHOD
from pkpbo.simulation.runs import reset_passenger

SCREENED = (
    "mixture_win_best_rides",
    "mixture_ei_best_rides",
    "mixture_win_all_rides",
    "mixture_ei_all_rides",
    "eubo_best_rides",
    "eubo_all_rides",
)
PAIRS = 3
#: The answers' probit noise of a hypothesis' comparison (the answers model's scale).
NOISE_VARIANCE = 2.0


class Hypotheses:
    r"""The earlier passengers' answers models' posterior over a set of rides (``n x d``)."""

    def __init__(self, builder: ModelBuilder, rides: torch.Tensor) -> None:
        self.mean, self.covariance = [], []
        for source in builder.sources.values():
            model = builder.answers_model(source.datapoints, source.comparisons)
            with torch.no_grad():
                posterior = model.posterior(rides)
            self.mean.append(posterior.mean.reshape(-1))
            self.covariance.append(posterior.covariance_matrix.reshape(len(rides), len(rides)))

    def difference(self, j: int, a: int, b: int) -> tuple[float, float]:
        r"""Mean and standard deviation of ``u(a) - u(b)`` under hypothesis ``j``."""
        c = self.covariance[j]
        return float(self.mean[j][a] - self.mean[j][b]), float(
            (c[a, a] + c[b, b] - 2 * c[a, b]).clamp_min(1e-12).sqrt()
        )

    def win(self, j: int, a: int, b: int) -> float:
        mean, sd = self.difference(j, a, b)
        return float(torch.special.ndtr(torch.tensor(mean / math.sqrt(sd**2 + NOISE_VARIANCE))))

    def improvement(self, j: int, a: int, b: int) -> float:
        mean, sd = self.difference(j, a, b)
        z = mean / sd
        return sd * (z * float(torch.special.ndtr(torch.tensor(z))) + math.exp(-z * z / 2) / math.sqrt(2 * math.pi))


def replay(hypotheses: Hypotheses, rides: torch.Tensor, prefer: Any, score: str, pool: int) -> int:
    r"""The index of the last winner after :data:`PAIRS` pairs from ride 0 (the DM's best),
    every challenger one of the first ``pool`` rides."""
    k = len(hypotheses.mean)
    log_weight, incumbent, asked = np.zeros(k), 0, [0]
    for _ in range(PAIRS):
        weight = np.exp(log_weight - log_weight.max())
        weight /= weight.sum()
        distance = torch.cdist(rides, rides[asked], p=float("inf")).min(dim=-1).values
        candidates = [c for c in range(pool) if distance[c] > 1e-6]
        if not candidates:
            break
        value = hypotheses.win if score == "win" else hypotheses.improvement
        challenger = max(candidates, key=lambda c: sum(weight[j] * value(j, c, incumbent) for j in range(k)))
        asked.append(challenger)
        won = bool(prefer(rides[challenger].numpy(), rides[incumbent].numpy()))
        winner, loser = (challenger, incumbent) if won else (incumbent, challenger)
        log_weight += np.log([max(hypotheses.win(j, winner, loser), 1e-12) for j in range(k)])
        incumbent = winner
    return incumbent


def replay_loop(setup: Any, trial: int, sources: dict[str, Any], pool: torch.Tensor | None) -> np.ndarray:
    r"""The recommendation after :data:`PAIRS` answers of the runs' loop
    (:data:`~botorch_pkpbo.methods.POPULATION_METHOD`), its challengers from ``pool``
    instead of the earlier passengers' best rides where given (``None``: the runs' own
    loop, a check that the replay is the run)."""
    loop = PBOLoop(setup.config.pbo_settings(trial, POPULATION_METHOD), prior=setup.prior, sources=sources)
    if pool is not None:
        loop._builder._source_bests = pool  # a screen: PopulationPair draws on the builder's cache
    reset_passenger(setup, trial)
    for _ in range(PAIRS):
        a, b = loop.ask()
        loop.tell("a" if bool(setup.passenger.prefer(a, b)) else "b")
    return loop.best()[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--folder", type=Path, required=True)
    parser.add_argument("--course", required=True, choices=("handling", "polar"))
    parser.add_argument("--cache", default="pkpbo-cache")
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore")
    sticks = json.loads((args.folder / "yardsticks.json").read_text())
    load = lambda arm: [  # noqa: E731
        _measured(json.loads(p.read_text()), args.course, sticks)
        for p in sorted((args.folder / "runs" / arm).glob("*.json"))
    ]
    runs, default = load("population_rank"), {r["passenger"]: r for r in load("dm_only_default")}
    setups: dict[str, Any] = {}
    rows = []
    for record in tqdm([r for r in runs if counted(r)], desc=f"screen {args.course}"):
        name = record["passenger"]
        style, trial = name.split("~")
        if name not in setups:
            setups[name] = setup_of(args.course, Passenger(style, int(trial)), Path(args.cache))
        setup = setups[name]
        earlier = earlier_runs(record, runs)
        builder = ModelBuilder(
            setup.config.pbo_settings(int(trial), SOURCE_METHOD),
            setup.prior,
            {r["passenger"]: _source(r) for r in earlier},
        )  # its answers models and best rides are the runs' builder's
        dm_best = torch.as_tensor(setup.prior.grid[int(np.argmax(setup.prior.utilities))]).reshape(1, -1)
        ridden = torch.tensor(
            sorted({tuple(x) for r in earlier for x in r["winners"] + r["losers"]}), dtype=torch.float64
        )
        regret, floor = regret_of(setup, sticks[name]), REGRET_FLOOR_SHARE * record["uncomfortable_threshold"]
        ratio = {"run": _ratio(record["regret"][3], default[name]["regret"][3], floor)}
        best = torch.cat([dm_best, builder.source_best_rides()])
        rides = torch.cat([best, ridden])
        hypotheses = Hypotheses(builder, rides)
        for pool, size in (("best_rides", len(best)), ("all_rides", len(rides))):
            for score in ("win", "ei"):
                last = replay(hypotheses, rides, setup.passenger.prefer, score, size)
                ratio[f"mixture_{score}_{pool}"] = _ratio(
                    regret(rides[last].numpy()), default[name]["regret"][3], floor
                )
        sources = {r["passenger"]: _source(r) for r in earlier}
        for pool, given in (("best_rides", None), ("all_rides", torch.cat([builder.source_best_rides(), ridden]))):
            recommended = replay_loop(setup, int(trial), sources, given)
            ratio[f"eubo_{pool}"] = _ratio(regret(recommended), default[name]["regret"][3], floor)
        rows.append(
            {"order": record["order"], "position": record["position"], "passenger": name, "ratio_after_3": ratio}
        )
    random = [r for r in rows if r["order"].startswith("order")]
    out = {
        "course": args.course,
        "from_fifth_passenger_after_3": {
            kind: _median_and_orders([r["ratio_after_3"][kind] for r in random]) for kind in ("run", *SCREENED)
        },
        "runs_better_than_the_run": {
            kind: sum(r["ratio_after_3"][kind] < r["ratio_after_3"]["run"] * 0.999 for r in random) for kind in SCREENED
        },
        "runs_worse_than_the_run": {
            kind: sum(r["ratio_after_3"][kind] > r["ratio_after_3"]["run"] * 1.001 for r in random) for kind in SCREENED
        },
        "rows": rows,
        "command": "python benchmarks/screen_population_challengers.py"
        f" --folder {_relative(args.folder)} --course {args.course}",
    }
    (args.folder / "screen_population_challengers.json").write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: out[k] for k in list(out)[1:4]}, indent=2))


if __name__ == "__main__":
    main()

r"""A screen, not a verdict: other recommendations for a study's passenger, on committed runs.

``pk_pbo_population_handover`` recommends the asked ride its model ranks highest. With the
runs' own pairs (every counted run of a population benchmark,
``population_ceiling.counted``), this screen measures, after 3, 5 and 10 answers, the
ratio to the DM-only default's regret of:

* ``run``: the runs' recommendation (the ratio their ``summary.json`` holds);
* ``best_asked``: the best ride asked so far, for this passenger (no rule that
  recommends an asked ride beats it);
* ``mixture_all`` / ``mixture_best``: each earlier passenger's answers model is a
  hypothesis of this passenger's utility, weighed by the likelihood of this passenger's
  answers so far; the ride of highest weighed posterior mean among every ride the earlier
  passengers and this passenger rode (``all``), or among the DM's and the earlier
  passengers' best rides and the rides asked (``best``): rides the passenger need not
  have ridden;
* ``likeliest_all`` / ``likeliest_best``: the same with the likeliest hypothesis alone.

Run: ``python benchmarks/screen_population_recommendations.py --folder
benchmarks/results/bench_population_pk_pbo_population_handover/polar --course polar``;
writes ``screen_population_recommendations.json`` beside the runs.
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
from bench_population import (  # a sibling script
    REGRET_FLOOR_SHARE,
    REPORTED,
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

KINDS = ("run", "best_asked", "mixture_all", "mixture_best", "likeliest_all", "likeliest_best")
#: The answers' probit noise of a hypothesis' comparison (the answers model's scale).
NOISE_VARIANCE = 2.0


def _distinct(rides: list[list[float]]) -> torch.Tensor:
    return torch.tensor(sorted({tuple(r) for r in rides}), dtype=torch.float64)


def hypotheses(builder: ModelBuilder, rides: torch.Tensor) -> tuple[torch.Tensor, list[torch.Tensor]]:
    r"""Each earlier passenger's answers model's posterior mean (``k x n``) and covariance over ``rides``."""
    means, covariances = [], []
    for source in builder.sources.values():
        model = builder.answers_model(source.datapoints, source.comparisons)
        with torch.no_grad():
            posterior = model.posterior(rides)
        means.append(posterior.mean.reshape(-1))
        covariances.append(posterior.covariance_matrix.reshape(len(rides), len(rides)))
    return torch.stack(means), covariances


def answer_weights(mean: torch.Tensor, covariances: list[torch.Tensor], answers: list[tuple[int, int]]) -> np.ndarray:
    r"""Each hypothesis' posterior probability given ``(winner, loser)`` answers (uniform before any)."""
    log_weight = np.zeros(len(mean))
    for winner, loser in answers:
        for h, c in enumerate(covariances):
            difference = float(mean[h, winner] - mean[h, loser])
            variance = float(c[winner, winner] + c[loser, loser] - 2 * c[winner, loser]) + NOISE_VARIANCE
            probability = float(torch.special.ndtr(torch.tensor(difference / math.sqrt(max(variance, 1e-12)))))
            log_weight[h] += math.log(max(probability, 1e-12))
    weight = np.exp(log_weight - log_weight.max())
    return weight / weight.sum()


def screen_run(record: dict[str, Any], earlier: list[dict[str, Any]], setup: Any, optimum: float) -> dict[str, Any]:
    r"""Every kind's regret after 3, 5 and 10 answers of ``record``'s passenger."""
    style, trial = record["passenger"].split("~")
    builder = ModelBuilder(
        setup.config.pbo_settings(int(trial), SOURCE_METHOD), setup.prior, {r["passenger"]: _source(r) for r in earlier}
    )
    dm_best = torch.as_tensor(setup.prior.grid[int(np.argmax(setup.prior.utilities))]).reshape(1, -1)
    bests = torch.cat([dm_best, builder.source_best_rides()])
    ridden = _distinct([x for r in [*earlier, record] for x in r["winners"] + r["losers"]])
    rides = torch.unique(torch.cat([bests, ridden]), dim=0)
    index = {tuple(r.tolist()): i for i, r in enumerate(rides)}
    mean, covariances = hypotheses(builder, rides)
    regret = regret_of(setup, optimum)
    out: dict[str, dict[str, float]] = {}
    for a in REPORTED:
        answers = [(index[tuple(w)], index[tuple(lo)]) for w, lo in zip(record["winners"][:a], record["losers"][:a])]
        asked = sorted({i for pair in answers for i in pair})
        weight = answer_weights(mean, covariances, answers)
        mixture = (torch.as_tensor(weight)[:, None] * mean).sum(0)
        likeliest = mean[int(np.argmax(weight))]
        pools = {"all": list(range(len(rides))), "best": sorted({index[tuple(b.tolist())] for b in bests} | set(asked))}
        found = {"run": float(record["regret"][a]), "best_asked": min(regret(rides[i].numpy()) for i in asked)}
        for name, pool in pools.items():
            found[f"mixture_{name}"] = regret(rides[max(pool, key=lambda i: float(mixture[i]))].numpy())
            found[f"likeliest_{name}"] = regret(rides[max(pool, key=lambda i: float(likeliest[i]))].numpy())
        out[str(a)] = found
    return out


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
        found = screen_run(record, earlier_runs(record, runs), setups[name], sticks[name])
        floor = REGRET_FLOOR_SHARE * record["uncomfortable_threshold"]
        ratio = {
            a: {kind: _ratio(value, default[name]["regret"][int(a)], floor) for kind, value in kinds.items()}
            for a, kinds in found.items()
        }
        rows.append({"order": record["order"], "position": record["position"], "passenger": name, "ratio": ratio})
    random = [r for r in rows if r["order"].startswith("order")]
    extreme = [r for r in rows if r["order"] == "after-interior"]
    geometric = lambda values: float(np.exp(np.mean(np.log(values))))  # noqa: E731
    out = {
        "course": args.course,
        "from_fifth_passenger": {
            kind: {str(a): _median_and_orders([r["ratio"][str(a)][kind] for r in random]) for a in REPORTED}
            for kind in KINDS
        },
        "extreme_after_interior_geometric_mean": {
            kind: {str(a): geometric([r["ratio"][str(a)][kind] for r in extreme]) for a in REPORTED} for kind in KINDS
        },
        "rows": rows,
        "command": "python benchmarks/screen_population_recommendations.py"
        f" --folder {_relative(args.folder)} --course {args.course}",
    }
    (args.folder / "screen_population_recommendations.json").write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: out[k] for k in list(out)[1:3]}, indent=2))


if __name__ == "__main__":
    main()

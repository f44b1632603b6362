r"""Is the swap neutral without prior knowledge? One BoTorch preference loop, run with
BoTorch's ``PairwiseGP`` and with ``PriorInformedPairwiseGP`` (no simulated comparisons,
no utility prior), on the same seeds; and with ``PairwiseGP`` again under another NumPy
seed, which moves only the first point of its MAP search (its own run-to-run spread).

The loop is a BoTorch user's: a tilted Branin utility on ``[0, 1]^2`` (higher is
better), two random first points and one noise-free answer, then ``--answers`` - 1
EUBO pairs (``AnalyticExpectedUtilityOfBestOption``, ``optimize_acqf`` with 4 restarts
x 64 raw samples, seeded), each model fitted by ``fit_gpytorch_mll``. NumPy is seeded
per run too, as ``PairwiseGP`` starts each MAP search from NumPy noise. After every
answer the recommendation is the asked point of highest posterior mean; its regret, the
fitted outputscale and whether the loops still ask the same pairs are recorded per seed.
Writes ``benchmarks/results/bench_no_prior_swap.json``.

Run: ``python benchmarks/bench_no_prior_swap.py`` (about a minute per arm and 10 seeds
on one core).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import warnings
from pathlib import Path

import numpy as np
import torch
from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP, PairwiseLaplaceMarginalLogLikelihood
from botorch.optim import optimize_acqf
from tqdm import tqdm

from botorch_pkpbo.models import PriorInformedPairwiseGP

RESULTS = Path(__file__).resolve().parent / "results" / "bench_no_prior_swap.json"
#: Each arm: the model class and the offset of the NumPy seed of ``PairwiseGP``'s MAP search, whose
#: first point of every fit is the answers' win counts plus NumPy noise (``np.random``, unseeded).
ARMS = {
    "PairwiseGP": (PairwiseGP, 0),
    "PairwiseGP, other NumPy seed": (PairwiseGP, 10_000),
    "PriorInformedPairwiseGP": (PriorInformedPairwiseGP, 0),
}
BOUNDS = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64)
#: Final regrets closer than this (relative) count as equal: the fits' own tolerance.
REGRET_TOLERANCE = 1e-6
#: Bootstrap replicates (over seeds) of the geometric-mean ratio's interval.
BOOTSTRAP_REPLICATES = 2000


def tilted_branin(x: torch.Tensor) -> torch.Tensor:
    r"""The negated Branin function with a linear tilt (one global optimum), on ``[0, 1]^2``:
    ``batch x 2 -> batch``."""
    x1, x2 = 15.0 * x[..., 0] - 5.0, 15.0 * x[..., 1]
    b, c, t = 5.1 / (4 * math.pi**2), 5.0 / math.pi, 1.0 / (8 * math.pi)
    value = (x2 - b * x1**2 + c * x1 - 6.0) ** 2 + 10.0 * (1 - t) * torch.cos(x1) + 10.0
    return -(value + 5.0 * x[..., 0])


def optimum() -> float:
    r"""The utility's maximum on a dense grid, refined by L-BFGS-B from its best point."""
    axis = torch.linspace(0.0, 1.0, 401, dtype=torch.float64)
    grid = torch.cartesian_prod(axis, axis)
    start = grid[tilted_branin(grid).argmax()].clone().requires_grad_(True)
    opt = torch.optim.LBFGS([start], max_iter=200, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = -tilted_branin(start.clamp(0.0, 1.0))
        loss.backward()
        return loss

    opt.step(closure)
    return float(max(tilted_branin(start.detach().clamp(0.0, 1.0)), tilted_branin(grid).max()))


def answer(X: torch.Tensor, i: int, j: int) -> list[int]:
    r"""The noise-free comparison of points ``i`` and ``j``: ``[winner, loser]``."""
    u = tilted_branin(X)
    return [i, j] if u[i] >= u[j] else [j, i]


def fitted(model_class, X: torch.Tensor, C: torch.Tensor):
    model = model_class(X, C)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    return model


def run(model_class, seed: int, answers: int, best: float, numpy_offset: int = 0) -> dict[str, list[float]]:
    r"""One loop: regret of the recommendation and the outputscale after every answer."""
    torch.manual_seed(seed)
    np.random.seed(seed + numpy_offset)
    X = torch.rand(2, 2, dtype=torch.float64)
    C = torch.tensor([answer(X, 0, 1)])
    regrets, scales, pairs = [], [], []
    for step in range(answers):
        model = fitted(model_class, X, C)
        with torch.no_grad():
            mean = model.posterior(X).mean.reshape(-1)
        recommended = X[mean.argmax()]
        regrets.append(best - float(tilted_branin(recommended)))
        scales.append(float(model.covar_module.outputscale.detach()))
        if step == answers - 1:
            break
        torch.manual_seed(1000 * seed + step)
        pair, _ = optimize_acqf(
            AnalyticExpectedUtilityOfBestOption(pref_model=model), bounds=BOUNDS, q=2, num_restarts=4, raw_samples=64
        )
        pairs.append(pair.reshape(-1).tolist())
        n = len(X)
        X = torch.cat([X, pair.detach()])
        C = torch.cat([C, torch.tensor([answer(X, n, n + 1)])])
    return {"regret": regrets, "outputscale": scales, "pairs": pairs}


def first_parting(a: list[list[float]], b: list[list[float]], tolerance: float = 1e-4) -> int | None:
    r"""The first answer after which the two loops ask different pairs (``None``: never)."""
    for step, (pa, pb) in enumerate(zip(a, b), start=1):
        if max(abs(x - y) for x, y in zip(pa, pb)) > tolerance:
            return step
    return None


def compared(runs: list[dict], reference: list[dict], seeds: int) -> dict[str, object]:
    r"""Final regrets of ``runs`` against ``reference`` over the first ``seeds`` seeds: how many
    are worse, better (relative difference beyond :data:`REGRET_TOLERANCE`) and their
    geometric-mean ratio with a bootstrap 90% interval over seeds, and after which answer
    each seed's loops part."""
    final = [(o["regret"][-1], t["regret"][-1]) for o, t in zip(runs[:seeds], reference[:seeds])]
    log_ratios = np.log([o / t for o, t in final])
    replicates = np.random.default_rng(0).choice(log_ratios, size=(BOOTSTRAP_REPLICATES, len(final)))
    return {
        "seeds": seeds,
        "seeds_worse": sum(o > t + REGRET_TOLERANCE * (1.0 + t) for o, t in final),
        "seeds_better": sum(o < t - REGRET_TOLERANCE * (1.0 + t) for o, t in final),
        "geometric_mean_ratio": math.exp(sum(math.log(o / t) for o, t in final) / len(final)),
        "geometric_mean_ratio_90ci": np.exp(np.quantile(replicates.mean(axis=1), [0.05, 0.95])).tolist(),
        "largest_ratio": max(o / t for o, t in final),
        "first_parting_answer": [first_parting(o["pairs"], t["pairs"]) for o, t in zip(runs, reference)][:seeds],
    }


def main() -> None:
    warnings.filterwarnings("ignore", module="linear_operator")  # jitter notices of both models' fits
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--answers", type=int, default=15)
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(1)  # PairwiseGP fits are far slower with more threads on 2 cores
    best = optimum()
    runs = {
        name: [run(cls, seed, args.answers, best, offset) for seed in tqdm(range(args.seeds), desc=name)]
        for name, (cls, offset) in ARMS.items()
    }
    reference, firsts = runs["PairwiseGP"], sorted({min(10, args.seeds), args.seeds})
    against_pairwise_gp = {
        name: {f"first {n} seeds": compared(runs[name], reference, n) for n in firsts}
        for name in ARMS
        if name != "PairwiseGP"
    }
    result = {
        "utility": "tilted Branin on [0, 1]^2, noise-free answers",
        "answers": args.answers,
        "seeds": args.seeds,
        "optimum": best,
        "load_average_1min_at_start": os.getloadavg()[0],
        "final_regret": {name: [r["regret"][-1] for r in rs] for name, rs in runs.items()},
        "against_PairwiseGP": against_pairwise_gp,
        "last_outputscale": {name: [r["outputscale"][-1] for r in rs] for name, rs in runs.items()},
        "runs": runs,
    }
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    summary = {k: v for k, v in result.items() if k not in ("runs", "final_regret", "last_outputscale")}
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()

r"""Per-iteration time of prior-informed PBO vs BoTorch's PairwiseGP on the same data.

One PBO iteration = model build + ``fit_gpytorch_mll`` + EUBO ``optimize_acqf``
(``q=2, num_restarts=8, raw_samples=256``). Data: 243 simulated comparisons on a 5^5
grid (largest utility difference) plus ``P`` primary comparisons of random pairs, in
5-D. For each ``P`` in ``--primary`` and each repeat, the model of the previous
iteration (``P - 1`` primary comparisons) is fitted first, untimed; then the timed
iteration adds one comparison:

* ``pairwisegp``: a new ``PairwiseGP`` on all data, fitted from its defaults (the
  usual BoTorch loop);
* ``ours``: ``condition_on_observations`` on the previous ``PriorInformedPairwiseGP``
  (warm-started MAP utilities and hyperparameters), then fit and EUBO;
* ``ours_from_scratch``: a new ``PriorInformedPairwiseGP`` on all data.

Also one large case, 600 points / 300 comparisons. ``torch.set_num_threads(1)``: on a
2-core machine the default thread count made PairwiseGP fits about 50x slower.
Medians over repeats; ratios are against PairwiseGP measured in the same run.

Run: ``python benchmarks/bench_model.py`` (``--quick`` for a smoke run).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood
from botorch.models.transforms.input import Normalize
from tqdm import tqdm

from botorch_pkpbo import PriorInformedPairwiseGP
from botorch_pkpbo.acquisition import next_pair
from botorch_pkpbo.prior_data import PriorData, grid, select_pairs

D = 5
BOUNDS = torch.tensor([[0.0] * D, [1.0] * D], dtype=torch.float64)
RESULTS = Path(__file__).resolve().parent / "results" / "bench_model.json"


def utility(X: torch.Tensor) -> torch.Tensor:
    return -((X - 0.4) ** 2).sum(-1) + 0.3 * torch.sin(6 * X).sum(-1)


def simulated_data() -> tuple[torch.Tensor, torch.Tensor]:
    points = grid(BOUNDS.numpy(), 5)
    utilities = utility(torch.from_numpy(points) + 0.1).numpy()
    prior = PriorData.from_pairs(points, utilities, select_pairs(utilities, 3**D))
    return prior.datapoints, prior.comparisons


def primary_data(n_pairs: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(2 * n_pairs, D, generator=g, dtype=torch.float64)
    u = utility(X).view(-1, 2)
    first_wins = (u[:, 0] >= u[:, 1]).long()
    base = 2 * torch.arange(n_pairs)
    C = torch.stack([base + 1 - first_wins, base + first_wins], dim=-1)
    return X, C


def fit(model: PairwiseGP) -> PairwiseGP:
    fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
    return model


def combined(n_primary: int, seed: int):
    X_sim, C_sim = simulated_data()
    X, C = primary_data(n_primary, seed)
    X_all = torch.cat([X_sim, X])
    C_all = torch.cat([C_sim, C + len(X_sim)])
    mask = torch.arange(len(C_all)) < len(C_sim)
    return X_all, C_all, mask


def timed(step: Callable[[], PairwiseGP]) -> float:
    start = time.perf_counter()
    model = step()
    next_pair(model, BOUNDS, num_restarts=8, raw_samples=256)
    return time.perf_counter() - start


def one_iteration(n_primary: int, seed: int) -> dict[str, float]:
    X, C, mask = combined(n_primary, seed)
    transform = lambda: Normalize(D, bounds=BOUNDS)  # noqa: E731
    previous = fit(PriorInformedPairwiseGP(X[:-2], C[:-1], simulated=mask[:-1], input_transform=transform()))
    times = {}
    times["pairwisegp"] = timed(lambda: fit(PairwiseGP(X, C, input_transform=transform())))
    times["ours"] = timed(lambda: fit(previous.condition_on_observations(X[-2:], C[-1:] - (len(X) - 2))))
    times["ours_from_scratch"] = timed(
        lambda: fit(PriorInformedPairwiseGP(X, C, simulated=mask, input_transform=transform()))
    )
    return times


def large_case(seed: int, with_pairwisegp: bool) -> dict[str, float]:
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(600, D, generator=g, dtype=torch.float64)
    u = utility(X).view(-1, 2)
    first_wins = (u[:, 0] >= u[:, 1]).long()
    base = 2 * torch.arange(300)
    C = torch.stack([base + 1 - first_wins, base + first_wins], dim=-1)  # pairs (2k, 2k+1)
    mask = torch.arange(300) < 243
    transform = lambda: Normalize(D, bounds=BOUNDS)  # noqa: E731
    previous = fit(
        PriorInformedPairwiseGP(X[:-2], C[:-1], simulated=mask[:-1], input_transform=transform())
    )
    result = {
        "ours": timed(lambda: fit(previous.condition_on_observations(X[-2:], C[-1:] - 598))),
        "ours_from_scratch": timed(
            lambda: fit(PriorInformedPairwiseGP(X, C, simulated=mask, input_transform=transform()))
        ),
    }
    if with_pairwisegp:
        result["pairwisegp"] = timed(lambda: fit(PairwiseGP(X, C, input_transform=transform())))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--primary", type=int, nargs="+", default=[2, 50, 100])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="2 repeats, no large case")
    parser.add_argument("--skip-large-pairwisegp", action="store_true")
    parser.add_argument("--output", type=Path, default=RESULTS)
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.filterwarnings("ignore")
    repeats = 2 if args.quick else args.repeats
    rows = {"pairwisegp": [], "ours": [], "ours_from_scratch": []}
    per_case = {}
    cases = [(p, r) for p in args.primary for r in range(repeats)]
    for n_primary, rep in tqdm(cases, desc="iterations"):
        times = one_iteration(n_primary, seed=100 * n_primary + rep)
        for key, value in times.items():
            rows[key].append(value)
            per_case.setdefault(str(n_primary), {}).setdefault(key, []).append(value)
    medians = {key: statistics.median(values) for key, values in rows.items()}
    result = {
        "pairwisegp_median_s": medians["pairwisegp"],
        "ours_median_s": medians["ours"],
        "ours_from_scratch_median_s": medians["ours_from_scratch"],
        "ratio": medians["ours"] / medians["pairwisegp"],
        "from_scratch_ratio": medians["ours_from_scratch"] / medians["pairwisegp"],
        "per_primary_count_median_s": {
            p: {k: statistics.median(v) for k, v in d.items()} for p, d in per_case.items()
        },
        "settings": {
            "dim": D, "simulated_comparisons": 3**D, "primary_comparisons": args.primary,
            "repeats": repeats, "num_restarts": 8, "raw_samples": 256, "torch_threads": 1,
            "torch": torch.__version__,
        },
    }
    if not args.quick:
        result["large_case_600_points_300_comparisons_s"] = large_case(
            seed=0, with_pairwisegp=not args.skip_large_pairwisegp
        )
    print(json.dumps(result, indent=2))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()

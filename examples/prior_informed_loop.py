r"""
A plain BoTorch loop with the prior
===================================

Prior-informed vs standard PBO in a plain BoTorch loop on a synthetic 5-D utility.

A simulated passenger has a quadratic utility with its optimum at ``X_STAR``; a
virtual decision maker believes the optimum lies at ``X_STAR + SHIFT``. The virtual
DM contributes 243 comparisons (a 5^5 grid, the 3^5 pairs with the largest utility
difference, as in the paper); then both loops query the passenger ``--iterations``
times with EUBO. Prints the simple regret per iteration and writes it as CSV.

Run: ``python examples/prior_informed_loop.py --iterations 15 --seed 0``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd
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
X_STAR = torch.tensor([0.30, 0.65, 0.45, 0.20, 0.75], dtype=torch.float64)
SHIFT = 0.12
WEIGHTS = torch.tensor([4.0, 2.0, 3.0, 1.0, 2.5], dtype=torch.float64)


def utility(X: torch.Tensor, optimum: torch.Tensor = X_STAR) -> torch.Tensor:
    """Quadratic utility, maximal (0) at ``optimum``; ``X`` is ``n x d``."""
    return -(WEIGHTS * (X - optimum) ** 2).sum(-1)


def simulated_prior() -> tuple[torch.Tensor, torch.Tensor]:
    """The virtual DM's 243 comparisons on a 5^5 grid (largest utility difference)."""
    points = grid(BOUNDS.numpy(), points_per_dim=5)
    utilities = utility(torch.from_numpy(points), X_STAR + SHIFT).numpy()
    prior = PriorData.from_pairs(points, utilities, select_pairs(utilities, n_pairs=3**D))
    return prior.datapoints, prior.comparisons


def answer(pair: torch.Tensor) -> torch.Tensor:
    """The passenger prefers the higher utility; returns ``1 x 2`` winner-first indices."""
    u = utility(pair)
    return torch.tensor([[0, 1]]) if u[0] >= u[1] else torch.tensor([[1, 0]])


def build_model(method: str, X: torch.Tensor, C: torch.Tensor, prior) -> PairwiseGP:
    transform = Normalize(D, bounds=BOUNDS)
    if method == "standard":
        return PairwiseGP(X, C, input_transform=transform)
    X_sim, C_sim = prior
    return PriorInformedPairwiseGP.from_comparison_sets(X, C, X_sim, C_sim, beta=10.0, input_transform=transform)


def run(method: str, iterations: int, seed: int, prior) -> list[dict]:
    torch.manual_seed(seed)
    np.random.seed(seed)
    generator = torch.Generator().manual_seed(seed)
    if method == "standard":
        X = torch.rand(2, D, generator=generator, dtype=torch.float64)
        C = answer(X)
    else:
        X, C = torch.empty(0, D, dtype=torch.float64), torch.empty(0, 2, dtype=torch.long)
    rows = []
    for it in tqdm(range(1, iterations + 1), desc=f"{method} PBO", leave=False):
        if method == "standard" and it == 1:
            pair = X  # the random initial pair is the first query
        else:
            model = build_model(method, X, C, prior)
            fit_gpytorch_mll(PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model))
            pair = next_pair(model, BOUNDS, generator=generator)
            C = torch.cat([C, answer(pair) + len(X)])
            X = torch.cat([X, pair])
        best = utility(X).max().item()
        rows.append({"method": method, "iteration": it, "simple_regret": -best})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0] if __doc__ else None)
    parser.add_argument("--iterations", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("results/prior_informed_loop.csv"))
    args = parser.parse_args()
    torch.set_num_threads(1)  # 2-core machines: more threads make PairwiseGP fits far slower
    prior = simulated_prior()
    start = time.perf_counter()
    rows = run("prior_informed", args.iterations, args.seed, prior)
    rows += run("standard", args.iterations, args.seed, prior)
    table = pd.DataFrame(rows).pivot(index="iteration", columns="method", values="simple_regret")
    print(f"simple regret per iteration (seed {args.seed}, 243 simulated comparisons):")
    print(table.to_string(float_format=lambda v: f"{v:.4f}"))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(args.output, index=False)
    regret_figure(table).savefig(args.output.with_suffix(".png"), dpi=110)
    print(f"wrote {args.output} and its figure in {time.perf_counter() - start:.0f} s")


def regret_figure(table: pd.DataFrame):
    r"""Simple regret per iteration of both loops (from the CSV's table)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    for method in table.columns:
        ax.plot(table.index, table[method], marker="o", label=method.replace("_", "-"))
    ax.set(xlabel="passenger answers", ylabel="simple regret", yscale="log")
    ax.legend()
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()

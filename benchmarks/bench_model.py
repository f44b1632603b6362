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

Scale cases (``--scale``, default 600 points / 300 comparisons and 2000 / 3000): random
pairs, half of them simulated for ours (``ours_from_scratch``) and, like for like, none
(``ours_all_primary``), each model built and fitted from scratch with
``fit_gpytorch_mll``; construction and fit timed apart, with the fit's evaluation
count, and the posterior's quality: the Laplace evidence per comparison and the
Kendall tau of the MAP utilities against the true utility and against PairwiseGP's. ``torch.set_num_threads(1)``: on a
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
from collections.abc import Callable
from pathlib import Path

import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import PairwiseGP
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood
from botorch.models.transforms.input import Normalize
from scipy.stats import kendalltau
from tqdm import tqdm

from botorch_pkpbo import PriorInformedPairwiseGP
from botorch_pkpbo.acquisition import next_pair
from botorch_pkpbo.prior_data import PriorData, grid, select_pairs

D = 5
BOUNDS = torch.tensor([[0.0] * D, [1.0] * D], dtype=torch.float64)
RESULTS = Path(__file__).resolve().parent / "results" / "bench_model.json"


def counting_calls(function: Callable, calls: list[int]) -> Callable:
    r"""``function``, appending to ``calls`` at every call (the fit's evaluations)."""

    def counted(*args, **kwargs):
        calls.append(1)
        return function(*args, **kwargs)

    return counted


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


def random_comparisons(n_points: int, n_comparisons: int, seed: int):
    r"""``n_points`` uniform points and ``n_comparisons`` random distinct pairs, winner by ``utility``."""
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(n_points, D, generator=g, dtype=torch.float64)
    i = torch.randint(n_points, (n_comparisons,), generator=g)
    j = (i + 1 + torch.randint(n_points - 1, (n_comparisons,), generator=g)) % n_points
    u = utility(X)
    C = torch.where((u[i] >= u[j]).unsqueeze(-1), torch.stack([i, j], -1), torch.stack([j, i], -1))
    return X, C


def scale_case(n_points: int, n_comparisons: int, seed: int) -> dict[str, dict[str, float]]:
    r"""Construction and ``fit_gpytorch_mll`` from scratch, ours (half the comparisons
    simulated) against ``PairwiseGP`` on the same data, with the fit's evaluation count.

    The evaluations are counted on the marginal likelihood's ``forward``, not with an
    optimizer callback: BoTorch's ``scipy_minimize`` evaluates the closure once more
    for every callback, which would add an evaluation per iteration to the timing."""
    X, C = random_comparisons(n_points, n_comparisons, seed)
    simulated = torch.arange(n_comparisons) < n_comparisons // 2
    builders = {
        "pairwisegp": lambda: PairwiseGP(X, C, input_transform=Normalize(D, bounds=BOUNDS)),
        "ours_from_scratch": lambda: PriorInformedPairwiseGP(
            X, C, simulated=simulated, input_transform=Normalize(D, bounds=BOUNDS)
        ),
        # the same data and likelihood as PairwiseGP's: the like-for-like quality check
        "ours_all_primary": lambda: PriorInformedPairwiseGP(X, C, input_transform=Normalize(D, bounds=BOUNDS)),
    }
    out: dict = {}
    utilities = {}
    for name, build in builders.items():
        start = time.perf_counter()
        model = build()
        built = time.perf_counter()
        mll = PairwiseLaplaceMarginalLogLikelihood(model.likelihood, model)
        evaluations: list[int] = []
        mll.forward = counting_calls(mll.forward, evaluations)
        fit_gpytorch_mll(mll)
        fitted = time.perf_counter()
        out[name] = {
            "construct_s": built - start,
            "fit_s": fitted - built,
            "fit_evaluations": len(evaluations),
            "outputscale": float(model.covar_module.outputscale),
            **posterior_quality(model, mll, X, C),
        }
        utilities[name] = model.utility.detach().numpy()
    for name in ("ours_from_scratch", "ours_all_primary"):
        out[name]["kendall_tau_vs_pairwisegp"] = float(kendalltau(utilities[name], utilities["pairwisegp"]).statistic)
    out["ratio_construct"] = out["ours_from_scratch"]["construct_s"] / out["pairwisegp"]["construct_s"]
    total = {name: out[name]["construct_s"] + out[name]["fit_s"] for name in builders}
    out["ratio_construct_plus_fit"] = total["ours_from_scratch"] / total["pairwisegp"]
    out["ratio_construct_plus_fit_all_primary"] = total["ours_all_primary"] / total["pairwisegp"]
    return out


def posterior_quality(
    model: PairwiseGP, mll: PairwiseLaplaceMarginalLogLikelihood, X: torch.Tensor, C: torch.Tensor
) -> dict[str, float]:
    r"""The fitted model's Laplace evidence per comparison, and the Kendall tau of its MAP
    utilities against the true utility of the (consolidated) datapoints."""
    model.train()
    with torch.no_grad():
        evidence = float(mll(model(model.datapoints), model.comparisons)) / C.shape[-2]
    truth = utility(model.datapoints).numpy()
    model.eval()
    return {
        "evidence_per_comparison": evidence,
        "kendall_tau_vs_truth": float(kendalltau(model.utility.detach().numpy(), truth).statistic),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--primary", type=int, nargs="+", default=[2, 50, 100])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="2 repeats, no scale cases")
    parser.add_argument(
        "--scale", default="600x300,2000x3000", help="scale cases POINTSxCOMPARISONS, comma-separated ('' for none)"
    )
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
        "per_primary_count_median_s": {p: {k: statistics.median(v) for k, v in d.items()} for p, d in per_case.items()},
        "settings": {
            "dim": D,
            "simulated_comparisons": 3**D,
            "primary_comparisons": args.primary,
            "repeats": repeats,
            "num_restarts": 8,
            "raw_samples": 256,
            "torch_threads": 1,
            "torch": torch.__version__,
        },
    }
    scale = [] if args.quick or not args.scale else [tuple(map(int, c.split("x"))) for c in args.scale.split(",")]
    result["scale_cases"] = {f"{n}x{m}": scale_case(n, m, seed=0) for n, m in tqdm(scale, desc="scale cases")}
    print(json.dumps(result, indent=2))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()

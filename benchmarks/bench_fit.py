r"""Fit time of ``PriorInformedPairwiseGP`` against BoTorch's ``PairwiseGP`` on the same data.

For each size ``n / m`` (points / comparisons: 30 / 20, 100 / 150, 300 / 400 by default)
random pairs of random points in 5-D are answered noise-free by a smooth utility. Timed,
each from a fresh model (construction and ``fit_gpytorch_mll``):

* ``pairwisegp``: BoTorch's ``PairwiseGP(X, C)``;
* ``ours``: ``PriorInformedPairwiseGP(X, C)``, no prior knowledge (the drop-in case);
* ``pairwisegp_with_simulated_rows``: ``PairwiseGP`` on the same points plus 300
  comparisons more (the size ``ours_with_simulated`` fits);
* ``ours_with_simulated``: ``PriorInformedPairwiseGP`` with those 300 comparisons
  flagged as simulated (``beta = 10``).

Medians over ``--repeats`` runs (seeds 0, 1, ..., NumPy's seeded alike before every fit,
as ``PairwiseGP`` starts its first MAP search from NumPy noise); the ratios divide ours by
``PairwiseGP``'s median at the same data, measured in the same run, with
``torch.set_num_threads(1)`` (more threads made ``PairwiseGP`` fits far slower on a
2-core machine). Writes ``benchmarks/results/bench_fit.json`` and ``bench_fit.png``.

Run: ``python benchmarks/bench_fit.py`` (``--quick``: one small size, 2 repeats).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from bench_model import D, fit, utility  # noqa: E402
from botorch.models import PairwiseGP  # noqa: E402
from tqdm import tqdm  # noqa: E402

from botorch_pkpbo import PriorInformedPairwiseGP  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "bench_fit.json"
SIZES = ((30, 20), (100, 150), (300, 400))
SIMULATED = 300


def random_comparisons(n: int, m: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    r"""``n x D`` random points and ``m x 2`` noise-free comparisons among them (winner first)."""
    g = torch.Generator().manual_seed(seed)
    X = torch.rand(n, D, generator=g, dtype=torch.float64)
    pairs = torch.stack([torch.randperm(n, generator=g)[:2] for _ in range(m)])
    u = utility(X)
    first_wins = u[pairs[:, 0]] >= u[pairs[:, 1]]
    return X, torch.where(first_wins.unsqueeze(-1), pairs, pairs.flip(-1))


def with_simulated(X: torch.Tensor, C: torch.Tensor, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    r"""The data plus :data:`SIMULATED` comparisons among as many new points, and their mask."""
    X_sim, C_sim = random_comparisons(SIMULATED, SIMULATED, 10_000 + seed)
    X_all, C_all = torch.cat([X, X_sim]), torch.cat([C, C_sim + len(X)])
    return X_all, C_all, torch.arange(len(C_all)) >= len(C)


def seconds(build, seed: int) -> float:
    np.random.seed(seed)  # PairwiseGP's first MAP search starts from NumPy noise: the same in every arm
    start = time.perf_counter()
    fit(build())
    return time.perf_counter() - start


def one_repeat(n: int, m: int, seed: int) -> dict[str, float]:
    X, C = random_comparisons(n, m, seed)
    X_all, C_all, mask = with_simulated(X, C, seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # optimizer warnings at the outputscale's bound, alike for both
        return {
            "pairwisegp": seconds(lambda: PairwiseGP(X, C), seed),
            "ours": seconds(lambda: PriorInformedPairwiseGP(X, C), seed),
            "pairwisegp_with_simulated_rows": seconds(lambda: PairwiseGP(X_all, C_all), seed),
            "ours_with_simulated": seconds(
                lambda: PriorInformedPairwiseGP(X_all, C_all, simulated=mask, beta=10.0), seed
            ),
        }


def summarize(times: list[dict[str, float]]) -> dict[str, float]:
    medians = {k: statistics.median(t[k] for t in times) for k in times[0]}
    return {
        **{f"{k}_median_s": v for k, v in medians.items()},
        "ratio_without_simulated": medians["ours"] / medians["pairwisegp"],
        "ratio_with_simulated": medians["ours_with_simulated"] / medians["pairwisegp_with_simulated_rows"],
    }


def figure(results: dict) -> plt.Figure:
    sizes = list(results["sizes"])
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    width = 0.38
    for offset, key, label in (
        (-width / 2, "ratio_without_simulated", "no simulated comparisons"),
        (width / 2, "ratio_with_simulated", f"{SIMULATED} simulated comparisons"),
    ):
        ax.bar([i + offset for i in range(len(sizes))], [results["sizes"][s][key] for s in sizes], width, label=label)
    ax.axhline(1.0, color="0.3", linewidth=0.8)
    ax.set_xticks(range(len(sizes)), [s.replace("/", " / ") for s in sizes])
    ax.set_xlabel("points / comparisons")
    ax.set_ylabel("fit time / PairwiseGP's (median)")
    ax.set_title(f"{results['settings']['repeats']} repeats, 1 thread, same run")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--replot", action="store_true", help="redraw the figure from --out's JSON")
    args = parser.parse_args()
    if args.replot:
        figure(json.loads(args.out.read_text())).savefig(args.out.with_suffix(".png"), dpi=110)
        return
    torch.set_num_threads(1)
    sizes, repeats = (((30, 20),), 2) if args.quick else (SIZES, args.repeats)
    results: dict = {
        "sizes": {},
        "settings": {
            "dim": D,
            "simulated": SIMULATED,
            "repeats": repeats,
            "torch_threads": 1,
            "torch": torch.__version__,
            "load_average_at_start": os.getloadavg()[0],
        },
    }
    for n, m in tqdm(sizes, desc="sizes"):
        times = [one_repeat(n, m, seed) for seed in range(repeats)]
        results["sizes"][f"{n}/{m}"] = summarize(times)
    results["settings"]["load_average_at_end"] = os.getloadavg()[0]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    figure(results).savefig(args.out.with_suffix(".png"), dpi=110)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()

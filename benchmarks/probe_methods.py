r"""Single-trial probes of PBO settings on one scorecard case (how the default was chosen).

Prints, per method, the simple regret after 1, 2, 5, 10, 20, 50 answers and the
recommendation regret after 0, 1, 5, 10, 20, 50 answers. Methods are separated by
``;``: ``pk_pbo``, ``pk_pbo_paper``, ``standard_pbo``, ``glisp``, or
``pk_pbo:{JSON}`` with :class:`~botorch_pkpbo.settings.PBOSettings` overrides of the
``pk_pbo`` preset. Example::

    python benchmarks/probe_methods.py brisk none 20 \
        'pk_pbo_paper;pk_pbo:{"model_selection": "none"}' --cache pkpbo-cache

The passenger ``misleading`` means the racing passenger with a virtual DM of the
comfortable styles; any other style is a leave-one-out case.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from pkpbo.pipeline import DEFAULT_CACHE
from pkpbo.study.runs import run_glisp, run_pbo
from pkpbo.study.scorecard import MISLEADING_DM, STYLES
from pkpbo.study.setup import StudyConfig, build_setup


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("passenger")
    parser.add_argument("noise", choices=["none", "noisy"])
    parser.add_argument("iterations", type=int)
    parser.add_argument("methods")
    parser.add_argument("--trial", type=int, default=0)
    parser.add_argument("--cache", type=Path, default=DEFAULT_CACHE)
    args = parser.parse_args()
    torch.set_num_threads(1)  # more threads made PairwiseGP fits far slower on 2 cores
    passenger = "racing" if args.passenger == "misleading" else args.passenger
    dm = list(MISLEADING_DM) if args.passenger == "misleading" else [s for s in STYLES if s != passenger]
    config = StudyConfig(passenger_style=passenger, dm_styles=dm, iterations=args.iterations, noise=args.noise)
    setup = build_setup(config, workers=2, cache=args.cache)
    dm_best = setup.prior.grid[int(np.argmax(setup.prior.utilities))]
    print(
        f"noise std {setup.passenger.noise_std:.4g}; the DM's best grid theta has regret "
        f"{setup.best_utility - setup.passenger.utility(dm_best):.1f}"
    )
    for method in args.methods.split(";"):
        start = time.perf_counter()
        name, _, extra = method.partition(":")
        if name == "glisp":
            rows = run_glisp(setup, args.trial, progress=False)
        else:
            preset = {"standard_pbo": None}.get(name, name)
            rows = run_pbo(setup, method, args.trial, preset, progress=False, **(json.loads(extra) if extra else {}))
        regret = setup.best_utility - rows.utility
        queries = rows.kind == "query"
        simple = [
            regret[queries & (rows.evaluation <= 2 * i)].min() for i in (1, 2, 5, 10, 20, 50) if i <= args.iterations
        ]
        recs = regret[rows.kind == "recommendation"].groupby(rows.iteration).first().reindex([0, 1, 5, 10, 20, 50])
        print(
            f"{method}: {time.perf_counter() - start:.0f} s; simple regret {np.round(simple, 1).tolist()}; "
            f"recommendation regret {np.round(recs.to_numpy(), 1).tolist()}",
            flush=True,
        )


if __name__ == "__main__":
    main()

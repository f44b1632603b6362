r"""
The full pipeline, laps to learned theta
========================================

The full pipeline: laps -> driver model -> virtual DM -> prior -> PK-PBO.

1. Demonstration laps (here the synthetic ones; use ``planner.drivers.laps.load_laps``
   for recordings).
2. A heteroscedastic GP driver model of four styles (the virtual DM's) and one of the
   fifth (the simulated passenger's).
3. A trajectory bank over a theta grid and the virtual DM's utilities of it.
4. The prior comparisons (the pairs with the largest utility difference).
5. Prior-informed PBO querying the simulated passenger.

Run: ``python examples/full_pipeline.py`` (``--fast`` for a small grid, 10 m steps and
three iterations).
"""

from __future__ import annotations

import argparse
import tempfile
import warnings
from pathlib import Path

import numpy as np

from botorch_pkpbo import PBOLoop, PBOSettings
from pkpbo import PlannerSpec, ThetaSpace, demonstration_laps, grid_bank, prior_from_laps
from planner import DEFAULT_THETA_BOUNDS, PlannerSettings
from planner.drivers.decision_makers import SimulatedPassenger
from planner.drivers.driver_model import DriverModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0] if __doc__ else None)
    parser.add_argument("--fast", action="store_true")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", module="linear_operator")
    points_per_dim, step_m, iterations = (2, 10.0, 3) if args.fast else (4, 5.0, 15)

    spec = PlannerSpec(track=None, settings=PlannerSettings(step_m=step_m))
    space = ThetaSpace(range(5), fixed_value=0.0)
    track = spec.load_track()
    laps = demonstration_laps(track, seed=0)  # 1. laps (synthetic!)
    passenger_model = DriverModel.fit(laps, styles=["brisk"])

    with tempfile.TemporaryDirectory() as cache:
        bank, _ = grid_bank(spec, space, points_per_dim, Path(cache), workers=2, track=track)  # 3. bank
        prior, _ = prior_from_laps(
            laps,
            ["relaxed", "smooth", "sporty", "racing"],
            bank,
            space,  # 2. + 4.
            points_per_dim,
            n_pairs=min(243, 3 * points_per_dim**5),
        )
        print(f"prior: {len(prior.comparisons)} comparisons among {len(prior.datapoints)} grid points")

        passenger = SimulatedPassenger(passenger_model, bank.trajectory)
        settings = PBOSettings(bounds=DEFAULT_THETA_BOUNDS.tolist(), beta=10.0, seed=0, num_restarts=4, raw_samples=64)
        loop = PBOLoop(settings, prior=prior)
        for iteration in range(1, iterations + 1):  # 5. PK-PBO
            theta_a, theta_b = loop.ask()
            loop.tell("a" if passenger.prefer(theta_a, theta_b) else "b")
            best = max(passenger.utility(theta_a), passenger.utility(theta_b))
            print(f"iteration {iteration:2d}: passenger utility of the better ride {best:10.1f}")
        theta, _ = loop.best()
        print(f"learned theta: {np.round(theta, 3).tolist()}, passenger utility {passenger.utility(theta):.1f}")


if __name__ == "__main__":
    main()

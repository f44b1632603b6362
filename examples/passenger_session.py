r"""
A durable passenger session
===========================

A durable passenger session in Python: ask, tell, close, reopen, export.

The answers come from a simulated passenger (a synthetic driving style); with a real
passenger the engineer calls ``session.tell("a" | "b" | "none")`` after both rides.
Closing and reopening the file stands in for a crash: nothing committed is lost and
the next pair is the one the session would have asked anyway.

Run: ``python examples/passenger_session.py`` (``--fast``: 10 m steps, two answers).
"""

from __future__ import annotations

import argparse
import tempfile
import warnings
from pathlib import Path

import numpy as np

from botorch_pkpbo.session import PreferenceSession
from planner import DEFAULT_THETA_BOUNDS, LapPlanner, PlannerSettings, Track
from planner.drivers.decision_makers import SimulatedPassenger
from planner.drivers.demonstrations import synthetic_laps
from planner.drivers.driver_model import DriverModel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0] if __doc__ else None)
    parser.add_argument("--fast", action="store_true")
    args = parser.parse_args()
    warnings.filterwarnings("ignore", module="linear_operator")
    step_m, answers = (10.0, 2) if args.fast else (5.0, 6)
    track = Track.handling_course()
    planner = LapPlanner(track, PlannerSettings(step_m=step_m))
    passenger = SimulatedPassenger(DriverModel.fit(synthetic_laps(track, styles=["brisk"])), planner.solve)

    folder = Path(tempfile.mkdtemp())
    path = folder / "passenger.pkpbo"
    session = PreferenceSession.create(path, DEFAULT_THETA_BOUNDS, seed=0, num_restarts=4, raw_samples=64)
    for _ in range(answers):
        theta_a, theta_b = session.ask()  # committed before it returns
        winner = "a" if passenger.prefer(theta_a, theta_b) else "b"
        session.tell(winner)  # committed before it returns
        print(f"answer {session.n_answers}: ride {winner}")
    pending = session.ask()
    session.close()  # ... the laptop battery dies here ...

    session = PreferenceSession.open(path)  # ... and the session goes on
    assert np.allclose(session.ask()[0], pending[0])
    print(f"reopened with {session.n_answers} answers; the pending pair is unchanged")
    theta, value = session.best()
    print(f"learned theta {np.round(theta, 3).tolist()} (posterior mean {value:.2f})")
    session.history().to_csv(folder / "history.csv", index=False)
    print(f"history written to {folder / 'history.csv'}")


if __name__ == "__main__":
    main()

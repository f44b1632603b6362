import time

import numpy as np
import pytest

from botorch_pkpbo.prior_data import PriorData, grid, select_pairs
from botorch_pkpbo.session import PreferenceSession
from pkpbo import participant_study
from pkpbo.pipeline import PlannerSpec
from planner import DEFAULT_THETA_BOUNDS, PlannerSettings

LOCAL = "http://127.0.0.1:8000"


def make_session(path, step_m: float = 10.0) -> None:
    r"""A standard-PBO session file on the built-in course (10 m steps: fast rides)."""
    PreferenceSession.create(
        path,
        DEFAULT_THETA_BOUNDS,
        seed=0,
        num_restarts=2,
        raw_samples=32,
        metadata={"planner": PlannerSpec(None, PlannerSettings(step_m=step_m)).asdict()},
    ).close()


def wait_for(predicate, timeout: float = 120.0, every: float = 0.1):
    r"""Poll ``predicate`` until it returns a truthy value (returned) or fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"not reached within {timeout} s")


@pytest.fixture
def session_file(tmp_path):
    path = tmp_path / "alice.pkpbo"
    make_session(path)
    return path


@pytest.fixture
def served(session_file):
    r"""``(owner, client)``: the session served in-process (starlette's test client)."""
    from starlette.testclient import TestClient

    from pkpbo.web.app import create_app
    from pkpbo.web.owner import SessionOwner

    owner = SessionOwner(session_file)
    with TestClient(create_app(owner), base_url=LOCAL) as client:
        yield owner, client
    owner.close()


@pytest.fixture
def study(tmp_path):
    r"""A study of two standard-PBO passengers on the built-in course (10 m steps)."""
    points = grid(DEFAULT_THETA_BOUNDS, 2)
    utilities = -np.abs(points + 1.5).sum(1)
    prior = tmp_path / "prior.npz"
    PriorData.from_pairs(points, utilities, select_pairs(utilities, 12)).save(prior)
    folder = tmp_path / "drivers"
    planner = PlannerSpec(None, PlannerSettings(step_m=10.0)).asdict()
    participant_study.create_study(folder, prior, "standard_pbo", 0, planner)
    participant_study.add_passenger(folder)
    participant_study.add_passenger(folder)
    return folder


@pytest.fixture
def population_study(study, tmp_path):
    r"""``(folder, weights)``: a study with earlier passengers (``study``'s prior and planner):
    P001 answered twice (``weights``, their model's rank weights), P002 not yet."""
    folder = tmp_path / "population"
    planner = participant_study.study_config(study)["planner"]
    participant_study.create_study(folder, study / "prior.npz", "pk_pbo_population_handover", 0, planner, True)
    participant_study.add_passenger(folder)
    with PreferenceSession.open(participant_study.passenger_files(folder)[0]) as session:
        for winner in ("a", "b"):
            session.ask()
            session.tell(winner)
        session.ask()
        weights = dict(session._loop.rank_weights)
    participant_study.add_passenger(folder)
    return folder, weights

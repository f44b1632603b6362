import numpy as np
import pytest
import torch

from botorch_pkpbo import utility_prior
from botorch_pkpbo.loop import PBOLoop
from botorch_pkpbo.methods import DEFAULT_METHOD
from botorch_pkpbo.prior_data import PriorData
from botorch_pkpbo.session import PreferenceSession, SessionError, cache
from botorch_pkpbo.settings import PBOSettings
from botorch_pkpbo.utility_prior import UtilityPrior
from pkpbo.status import status_lines
from tests.botorch_pkpbo.session.helpers import BOUNDS, utility


def answered_session(tmp_path, prior_file, answers=2):
    settings = PBOSettings.for_method(DEFAULT_METHOD, BOUNDS, seed=1, num_restarts=2, raw_samples=32)
    session = PreferenceSession.create(tmp_path / "s.pkpbo", prior=prior_file, settings=settings)
    for _ in range(answers):
        a, b = session.ask()
        session.tell("a" if utility(a) >= utility(b) else "b")
    session.ask()  # keeps the recommendation for these answers
    return session


def no_solve(*args, **kwargs):
    raise AssertionError("the interpolation was solved again")


def test_an_interpolation_given_back_skips_the_solve_and_interpolates_alike(monkeypatch):
    points = torch.rand(30, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    scores = torch.as_tensor(utility_prior.rank_normal_scores(-points.sum(-1).numpy()))
    solved = UtilityPrior(points, scores)
    state = solved.interpolation_state()
    monkeypatch.setattr(utility_prior, "_loo_error", no_solve)
    monkeypatch.setattr(torch.linalg, "cholesky", no_solve)
    again = UtilityPrior(
        points, scores, lengthscale=state["lengthscale"], weights=torch.tensor(state["weights"], dtype=torch.float64)
    )
    X = torch.rand(5, 2, dtype=torch.float64)
    assert torch.equal(again(X), solved(X)) and again.lengthscale == solved.lengthscale
    with pytest.raises(ValueError, match="weights need the lengthscale"):
        UtilityPrior(points, scores, weights=torch.tensor(state["weights"], dtype=torch.float64))
    with pytest.raises(ValueError, match="one weight per point"):
        UtilityPrior(points, scores, lengthscale=0.2, weights=torch.zeros(3))


def test_a_loop_takes_an_interpolation_of_its_own_prior_only(prior_file):
    prior = PriorData.load(prior_file)
    settings = PBOSettings.for_method(DEFAULT_METHOD, BOUNDS, seed=1)
    first = PBOLoop(settings, prior)
    assert first.prior_interpolation() is None  # nothing solved before it is needed
    first.theta_prior()
    state = first.prior_interpolation()
    second = PBOLoop(settings, prior)
    second.use_prior_interpolation(state)
    assert second.prior_interpolation() is None  # taken, built when first needed
    second.theta_prior()
    assert second.prior_interpolation() == state
    with pytest.raises(ValueError, match="an interpolation of 2 points for 16"):
        second.use_prior_interpolation({"lengthscale": 0.2, "weights": [0.0, 1.0]})


def test_a_reopened_session_reads_the_recommendation_and_the_interpolation_it_kept(tmp_path, prior_file, monkeypatch):
    session = answered_session(tmp_path, prior_file)
    expected = session.best()
    session.close()
    monkeypatch.setattr(PBOLoop, "best", lambda self: no_solve())
    monkeypatch.setattr(utility_prior, "_loo_error", no_solve)
    with PreferenceSession.open(tmp_path / "s.pkpbo") as again:
        theta, value = again.best()
        assert np.array_equal(theta, expected[0]) and value == expected[1]
        again._loop.theta_prior()  # built from the kept interpolation: no leave-one-out solve


def test_an_undone_answer_is_not_answered_from_the_cache(tmp_path, prior_file):
    session = answered_session(tmp_path, prior_file, answers=3)
    before = cache.cached_recommendation(session._store, session.config)
    assert before is not None
    session.undo()  # withdraws the pending pair and the third answer
    assert cache.cached_recommendation(session._store, session.config) is None
    recomputed = session.best()
    fresh = PBOLoop(session.settings, session.prior)
    fresh.restore(
        [(np.array(a), np.array(b), str(w)) for _, a, b, w in session._store.active_rows(answered=True)], None
    )
    assert np.allclose(recomputed[0], fresh.best()[0])
    session.close()


def test_status_answers_from_the_cache_without_opening_the_model(tmp_path, prior_file, monkeypatch):
    session = answered_session(tmp_path, prior_file)
    theta, value = session.best()
    session.close()
    monkeypatch.setattr(PreferenceSession, "open", classmethod(lambda cls, path: no_solve()))
    lines = status_lines(tmp_path / "s.pkpbo")
    assert lines[0].startswith(f"{tmp_path / 's.pkpbo'}: 2 answer(s), 0 undone, prior ")
    assert f"method {DEFAULT_METHOD}" not in lines[0]  # created without the CLI's metadata
    assert lines[1].startswith("  answer 1: a = [") and lines[3].startswith("pending pair: a = [")
    assert lines[-1] == f"recommended theta: {[round(float(v), 3) for v in theta]} (posterior mean utility {value:.3g})"


def test_status_computes_and_keeps_a_recommendation_the_cache_lacks(tmp_path, prior_file):
    session = answered_session(tmp_path, prior_file)
    session._store.write_meta("cache:recommendation", '{"key": "another", "value": null}')
    session.close()
    assert status_lines(tmp_path / "s.pkpbo")[-1].startswith("recommended theta: [")
    with PreferenceSession.open(tmp_path / "s.pkpbo") as again:
        assert cache.cached_recommendation(again._store, again.config) is not None


def test_the_store_keeps_its_own_meta_keys(tmp_path, prior_file):
    session = answered_session(tmp_path, prior_file, answers=0)
    with pytest.raises(ValueError, match="belongs to the store"):
        session._store.write_meta("config", "{}")
    session.close()


def test_a_standard_session_keeps_why_it_has_no_recommendation_yet(tmp_path, monkeypatch):
    with PreferenceSession.create(tmp_path / "plain.pkpbo", BOUNDS, seed=0, num_restarts=2, raw_samples=32) as s:
        s.ask()
        with pytest.raises(SessionError, match="no model before the first answer"):
            s.best()
    monkeypatch.setattr(PreferenceSession, "open", classmethod(lambda cls, path: no_solve()))
    assert status_lines(tmp_path / "plain.pkpbo")[-1].startswith("no recommendation yet (standard PBO has no model")


def test_an_answer_told_in_process_is_not_answered_by_the_recommendation_kept_before_it(tmp_path, prior_file):
    session = answered_session(tmp_path, prior_file, answers=2)  # the 3rd pair pending, the 2-answer rec kept
    kept = cache.cached_recommendation(session._store, session.config)
    a, b = session.pending
    session.tell("a" if utility(a) >= utility(b) else "b")
    after = session.best()
    with PreferenceSession.open(tmp_path / "s.pkpbo") as again:  # the file's three answers, replayed
        assert again._fingerprint == session._fingerprint
        assert np.array_equal(again.best()[0], after[0])
    fresh = PBOLoop(session.settings, session.prior)
    fresh.restore([(np.array(x), np.array(y), str(w)) for _, x, y, w in session._store.active_rows(True)], None)
    assert np.allclose(after[0], fresh.best()[0])
    assert kept is not None and cache.cached_recommendation(session._store, session.config)[0] == after[0].tolist()
    session.close()


def test_each_asks_recommendation_is_kept_as_the_learning_curve(tmp_path, prior_file):
    session = answered_session(tmp_path, prior_file, answers=3)  # an ask after every answer
    store, config = session._store, session.config
    curve = [cache.recommendation_after(store, config, k) for k in (1, 2, 3)]
    assert all(theta is not None for theta in curve)
    assert curve[-1] == cache.cached_recommendation(store, config)[0]  # the current one
    fresh = PBOLoop(session.settings, session.prior)  # the first answer's, recomputed by hand
    fresh.restore([(np.array(a), np.array(b), str(w)) for _, a, b, w in store.active_rows(answered=True)[:1]], None)
    assert np.allclose(curve[0], fresh.best()[0])
    assert cache.recommendation_after(store, config, 4) is None  # no fourth answer
    session.undo()  # the third answer withdrawn, answered otherwise: its entry no longer matches
    session.ask()
    rows = store.active_rows(answered=True)
    assert len(rows) == 2 and cache.recommendation_after(store, config, 2) == curve[1]
    session.tell("none")
    assert cache.recommendation_after(store, config, 3) is None
    session.close()


def test_the_weights_of_the_model_are_kept_with_its_recommendation_for_those_answers(tmp_path, prior_file):
    settings = PBOSettings.for_method("pk_pbo_rank", BOUNDS, seed=1, num_restarts=2, raw_samples=32)
    session = PreferenceSession.create(tmp_path / "rank.pkpbo", prior=prior_file, settings=settings)
    assert cache.cached_weights(session._store, session.config) is None  # nothing kept yet
    for _ in range(2):
        a, b = session.ask()
        session.tell("a" if utility(a) >= utility(b) else "b")
    session.ask()
    kept = cache.cached_weights(session._store, session.config)
    assert kept == session._loop.rank_weights and set(kept) == {"prior", "answers"}
    assert sum(kept.values()) == pytest.approx(1.0)
    session.undo()  # another set of answers: those weights are not theirs
    assert cache.cached_weights(session._store, session.config) is None
    session.close()
    default = answered_session(tmp_path, prior_file)  # a model that weighs no sources
    assert cache.cached_weights(default._store, default.config) == {}
    default.close()

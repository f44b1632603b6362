import numpy as np
import pytest
import torch
from botorch.exceptions.warnings import OptimizationWarning
from botorch.models import PairwiseGP

from botorch_pkpbo import (
    OUTPUTSCALE_PRIORS,
    PBOLoop,
    PBOSettings,
    PriorData,
    PriorInformedPairwiseGP,
    SettingsError,
    find_map_utility,
    grid,
    next_pair,
    select_pairs,
)
from botorch_pkpbo.loop import LoopError

BOUNDS = ((0.0, 0.0), (1.0, 1.0))


def utility(theta):
    return -float(((np.asarray(theta) - 0.3) ** 2).sum())


def small_prior():
    points = grid(np.array(BOUNDS), 4)
    u = np.array([utility(p) for p in points])
    return PriorData.from_pairs(points, u, select_pairs(u, 9))


def settings(**kwargs):
    return PBOSettings(bounds=BOUNDS, num_restarts=2, raw_samples=32, **kwargs)


def answer(pair):
    return "a" if utility(pair[0]) >= utility(pair[1]) else "b"


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"bounds": ((0.0,), (0.0,))}, "lower < upper"),
        ({"bounds": ((0.0, float("nan")), (1.0, 1.0))}, "finite"),
        ({"bounds": ((0.0, 0.0, 0.0),)}, "2 x d"),
        ({"beta": 0.0}, "beta"),
        ({"beta": float("nan")}, "beta"),
        ({"num_restarts": 0}, "num_restarts"),
        ({"seed": -1}, "seed"),
        ({"outputscale_prior": "narrow"}, "outputscale_prior"),
        ({"link": "cauchit"}, "link"),
        ({"hedge_from": 0}, "hedge_from"),
        ({"keep_from": 0}, "keep_from"),
        ({"agreement_lapse": 1.0}, "agreement_lapse"),
        ({"agreement_lapse": float("nan")}, "agreement_lapse"),
    ],
)
def test_settings_reject_bad_values(bad, match):
    with pytest.raises(SettingsError, match=match):
        PBOSettings(**{"bounds": BOUNDS, **bad})


def test_settings_round_trip_and_unknown_keys():
    s = settings(beta=3.0, seed=4)
    assert PBOSettings.from_dict(s.asdict()) == s
    with pytest.raises(SettingsError, match="unknown PBO setting"):
        PBOSettings.from_dict({**s.asdict(), "betta": 2.0})


def test_loop_is_deterministic_and_leaves_global_rng_alone():
    torch.manual_seed(123)
    np.random.seed(123)
    expected_torch, expected_numpy = torch.rand(3), np.random.rand(3)
    torch.manual_seed(123)
    np.random.seed(123)
    pairs = []
    for _ in range(2):
        loop = PBOLoop(settings(seed=5), small_prior())
        for _ in range(2):
            loop.tell(answer(loop.ask()))
        pairs.append(loop.ask())
    np.testing.assert_array_equal(pairs[0][0], pairs[1][0])
    # the caller's generators are where they were: the loop seeds only inside its own blocks
    assert torch.equal(torch.rand(3), expected_torch)
    np.testing.assert_array_equal(np.random.rand(3), expected_numpy)


def test_restore_equals_continue():
    loop = PBOLoop(settings(seed=1), small_prior())
    answers = []
    for winner in ("a", "none", "b"):
        a, b = loop.ask()
        loop.tell(winner)
        answers.append((a, b, winner))
    pending = loop.ask()
    other = PBOLoop(settings(seed=1), small_prior())
    other.restore(answers, pending)
    assert other.n_answers == 3 and len(other.C) == 2
    np.testing.assert_array_equal(other.ask()[0], pending[0])
    fresh = PBOLoop(settings(seed=1), small_prior())
    fresh.restore(answers)
    np.testing.assert_allclose(fresh.ask()[0], pending[0])
    with pytest.raises(LoopError, match="winner"):
        fresh.restore([(a, b, "left")])


def test_standard_loop_has_no_model_before_an_answer_and_random_first_pair():
    loop = PBOLoop(settings(seed=3))
    with pytest.raises(LoopError, match="no model"):
        loop.model()
    a, b = loop.ask()
    assert np.all((a >= 0) & (a <= 1)) and not np.allclose(a, b)
    with pytest.raises(LoopError, match="winner"):
        loop.tell("c")


def test_next_pair_replaces_a_collapsed_pair(monkeypatch):
    X = torch.rand(4, 2, dtype=torch.float64)
    model = PriorInformedPairwiseGP(X, torch.tensor([[0, 1], [2, 3]]))
    bounds = torch.tensor(BOUNDS, dtype=torch.float64)
    same = torch.tensor([[0.4, 0.4], [0.4, 0.4]], dtype=torch.float64)
    monkeypatch.setattr("botorch_pkpbo.acquisition.optimize_acqf", lambda *a, **k: (same, torch.tensor(0.0)))
    pair = next_pair(model, bounds, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(pair[0], same[0])
    assert (pair[0] - pair[1]).abs().max() > 1e-3
    assert ((pair[1] >= 0) & (pair[1] <= 1)).all()
    again = next_pair(model, bounds, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(again, pair)  # the fallback draw comes from the generator


def test_map_search_warns_when_it_does_not_converge():
    X = torch.rand(6, 2, dtype=torch.float64)
    C = torch.tensor([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5]])
    model = PriorInformedPairwiseGP(X, C)
    prior_mean = torch.zeros(model.n, dtype=torch.float64)
    with pytest.warns(OptimizationWarning, match="MAP search stopped after 1 Newton steps"):
        find_map_utility(
            x0=prior_mean,
            prior_mean=prior_mean,
            covar=model.covar.detach(),
            covar_chol=model.covar_chol.detach(),
            D=model.D,
            likelihood=model.likelihood,
            xtol=1e-30,
            max_iter=1,
        )


def quadratic_prior(sign: float = 1.0, optimum: float = 0.3) -> PriorData:
    points = grid(np.array(BOUNDS), 5)
    u = sign * -((points - optimum) ** 2).sum(1)
    return PriorData.from_pairs(points, u, select_pairs(u, 9))


@pytest.mark.parametrize("acquisition", ["eubo_incumbent", "incumbent_first", "answers_challenger", "eubo_hedge"])
def test_first_pair_contains_the_virtual_dms_best_grid_point(acquisition):
    prior = quadratic_prior()
    loop = PBOLoop(settings(acquisition=acquisition, prior_mean=False, simulated_comparisons=True), prior)
    dm_best = prior.grid[np.argmax(prior.utilities)]
    np.testing.assert_array_equal(loop.best()[0], dm_best)
    first = loop.ask()
    np.testing.assert_array_equal(first[0], dm_best)
    loop.tell(answer(first))
    second = loop.ask()
    if acquisition in ("eubo_incumbent", "answers_challenger"):  # the posterior-mean argmax and a challenger
        np.testing.assert_allclose(second[0], loop.best()[0])
    else:
        assert not np.allclose(second[0], loop.best()[0])  # later pairs are EUBO's q = 2 pair


def spy_on(monkeypatch, name):
    import botorch_pkpbo.pair_context as loop_module

    calls = []
    original = getattr(loop_module, name)

    def spy(model, *args, **kwargs):
        calls.append(model)
        return original(model, *args, **kwargs)

    monkeypatch.setattr(loop_module, name, spy)
    return calls


def test_answers_challenger_challenges_the_prior_models_incumbent_with_the_answers_models_eubo(monkeypatch):
    loop = PBOLoop(settings(acquisition="answers_challenger", model_selection="none"), quadratic_prior())
    loop.tell(answer(loop.ask()))
    calls = spy_on(monkeypatch, "next_pair_against_incumbent")
    pair = loop.ask()
    assert calls == [loop.answers_model()] and loop.answers_model() is not loop.model()
    np.testing.assert_allclose(pair[0], loop.best()[0])  # the prior-informed model's recommendation


@pytest.mark.parametrize("hedge_from, expected", [(1, [True, False, True, False]), (3, [False, False, True, False])])
def test_eubo_hedge_asks_every_second_pair_from_the_answers_model(monkeypatch, hedge_from, expected):
    loop = PBOLoop(settings(acquisition="eubo_hedge", model_selection="none", hedge_from=hedge_from), quadratic_prior())
    loop.tell(answer(loop.ask()))  # the first pair: the incumbent and a challenger, no next_pair
    calls = spy_on(monkeypatch, "next_pair")
    hedged = []
    for _ in range(4):
        pair = loop.ask()
        hedged.append(loop.n_answers >= hedge_from and loop.n_answers % 2 == 1)
        assert calls[-1] is (loop.answers_model() if hedged[-1] else loop.model())
        assert loop.diagnostics()["pair_model"] == ("answers" if hedged[-1] else "selected")
        loop.tell(answer(pair))
    assert hedged == expected and loop.answers_model() is not loop.model()


def test_paper_settings_ask_both_rides_by_eubo():
    paper = PBOSettings.for_method("pk_pbo_paper", np.array(BOUNDS), num_restarts=2, raw_samples=32)
    assert paper.acquisition == "eubo" and paper.simulated_comparisons and not paper.prior_mean and paper.beta == 10
    assert paper.outputscale_prior == "wide"
    prior = quadratic_prior()
    a, b = PBOLoop(paper, prior).ask()
    dm_best = prior.grid[np.argmax(prior.utilities)]
    assert not (np.allclose(a, dm_best) or np.allclose(b, dm_best))


def fitted_outputscale(outputscale_prior: str, model_selection: str) -> tuple[float, PriorInformedPairwiseGP]:
    loop = PBOLoop(
        settings(simulated_comparisons=True, model_selection=model_selection, outputscale_prior=outputscale_prior),
        quadratic_prior(),
    )
    rng = np.random.default_rng(3)
    for _ in range(12):  # consistent answers keep rewarding a larger outputscale
        a, b = rng.random(2), rng.random(2)
        loop.add_comparison(a, b, "a" if utility(a) >= utility(b) else "b")
    model = loop.model()
    return model.covar_module.outputscale.item(), model


@pytest.mark.parametrize("model_selection", ["none", "evidence"])
def test_outputscale_prior_setting_reaches_every_fitted_model(model_selection):
    moderate, model = fitted_outputscale("moderate", model_selection)
    median, log_sd, upper = OUTPUTSCALE_PRIORS["moderate"]
    prior = model.covar_module.outputscale_prior
    assert prior.loc.item() == pytest.approx(np.log(median)) and prior.scale.item() == pytest.approx(log_sd)
    assert model.covar_module.raw_outputscale_constraint.upper_bound.item() == pytest.approx(upper)
    wide, _ = fitted_outputscale("wide", model_selection)
    assert moderate < upper and moderate < wide


def test_beta_grows_with_the_passengers_comparisons():
    loop = PBOLoop(
        settings(prior_mean=False, simulated_comparisons=True, beta=4.0, beta_doubling_answers=2.0), quadratic_prior()
    )
    assert loop.beta == 4.0
    for _ in range(3):
        loop.tell(answer(loop.ask()))
    assert loop.beta == pytest.approx(4.0 * (1 + 3 / 2.0))
    assert loop.model().likelihood.beta.item() == pytest.approx(loop.beta)


def test_learned_beta_gets_the_prior_scale_asked_for():
    loop = PBOLoop(
        settings(prior_mean=False, simulated_comparisons=True, learn_beta=True, beta_prior_scale=2.5), quadratic_prior()
    )
    loop.tell(answer(loop.ask()))
    prior = loop.model().likelihood.beta_prior
    assert prior.scale.item() == pytest.approx(2.5) and prior.loc.item() == pytest.approx(np.log(10.0))


@pytest.mark.parametrize("sign, expected", [(1.0, "prior"), (-1.0, "plain")])
def test_evidence_selection_drops_a_misleading_prior(sign, expected):
    loop = PBOLoop(
        settings(prior_mean=False, simulated_comparisons=True, model_selection="evidence", seed=1),
        quadratic_prior(sign),
    )
    rng = np.random.default_rng(0)
    for _ in range(10):  # answers about random pairs, from the true utility
        a, b = rng.random(2), rng.random(2)
        loop.add_comparison(a, b, "a" if utility(a) >= utility(b) else "b")
    loop.model()
    assert loop.selected_model == expected


def test_prior_mean_option_puts_the_dm_utilities_in_the_model():
    # Evidence selection after one answer is a near tie between the two models; it
    # is tested on its own above.
    loop = PBOLoop(settings(prior_mean=True, simulated_comparisons=False, model_selection="none"), quadratic_prior())
    model = loop.model()
    assert model.utility_prior is not None and len(model.likelihood.simulated or []) == 0
    loop.tell(answer(loop.ask()))
    assert loop.model().utility_prior is not None


def test_prior_that_is_not_used_is_refused():
    with pytest.raises(LoopError, match="neither"):
        PBOLoop(settings(prior_mean=False, simulated_comparisons=False), quadratic_prior())


@pytest.mark.parametrize("winner", ["a", "b", "none"])
@pytest.mark.parametrize("with_prior", [True, False])
def test_speculated_pair_is_the_pair_asked_after_that_answer(monkeypatch, winner, with_prior):
    prior = quadratic_prior() if with_prior else None  # without: BoTorch's PairwiseGP
    first = PBOLoop(settings(), prior).ask()
    answers = [(*first, answer(first))]
    reference = PBOLoop(settings(), prior)
    reference.restore(answers)
    pending = reference.ask()
    reference.restore(answers + [(*pending, winner)])  # as a session replays its file after the answer
    expected = reference.ask()

    loop = PBOLoop(settings(), prior)
    loop.restore(answers)
    loop.ask()
    speculated = loop.speculate(winner)
    assert loop.n_answers == 1 and loop.pending is not None  # the loop itself is unchanged
    np.testing.assert_array_equal(np.stack(speculated), np.stack(expected))
    acquired = []
    monkeypatch.setattr(loop, "_acquire", lambda: acquired.append(1))
    np.testing.assert_array_equal(np.stack(loop.speculate(winner)), np.stack(expected))  # asked again: memo
    loop.restore(answers + [(*pending, winner)])  # as a session replays its file
    np.testing.assert_array_equal(np.stack(loop.ask()), np.stack(expected))
    assert acquired == []  # taken from the memo: no fit, no acquisition


def test_speculation_is_not_used_for_other_answers():
    loop = PBOLoop(settings(), quadratic_prior())
    loop.ask()
    speculated = loop.speculate("a")
    loop.tell("b")
    fresh = PBOLoop(settings(), quadratic_prior())
    fresh.ask()
    fresh.tell("b")
    np.testing.assert_array_equal(np.stack(loop.ask()), np.stack(fresh.ask()))
    assert not np.allclose(np.stack(speculated), np.stack(loop.pending))
    with pytest.raises(LoopError, match="no pending pair"):
        PBOLoop(settings(), quadratic_prior()).speculate("a")


@pytest.mark.parametrize("with_prior", [True, False])
def test_a_pair_answered_none_is_not_asked_again(monkeypatch, with_prior):
    # "none" adds no comparison, so a deterministic acquisition on the unchanged model
    # proposes the same pair again; the loop must move on (issue: a passenger without
    # a preference stalled the session).
    loop = PBOLoop(settings(), quadratic_prior() if with_prior else None)
    loop.tell(answer(loop.ask()))
    same = torch.tensor([[0.2, 0.3], [0.7, 0.6]], dtype=torch.float64)
    monkeypatch.setattr(PBOLoop, "_acquire", lambda self: same.clone())
    first = loop.ask()
    loop.tell("none")
    second = loop.ask()
    assert not (np.allclose(first[0], second[0]) and np.allclose(first[1], second[1]))
    assert not (np.allclose(first[0], second[1]) and np.allclose(first[1], second[0]))


def test_pibo_pbo_uses_botorchs_pairwise_gp_and_starts_from_the_belief():
    prior = quadratic_prior()
    loop = PBOLoop(PBOSettings.for_method("pibo_pbo", BOUNDS, num_restarts=2, raw_samples=32, seed=3), prior)
    dm_best = prior.grid[np.argmax(prior.utilities)]
    first = loop.ask()
    np.testing.assert_array_equal(first[0], dm_best)
    assert any(np.array_equal(first[1], p) for p in prior.grid) and not np.array_equal(first[1], dm_best)
    assert np.isnan(loop.diagnostics()["outputscale"])  # no model chose the first pair
    np.testing.assert_array_equal(loop.best()[0], dm_best)
    loop.tell(answer(first))
    second = loop.ask()
    assert type(loop.model()) is PairwiseGP  # BoTorch's own model: no simulated comparisons
    np.testing.assert_array_equal(second[0], loop.best()[0])  # the incumbent is challenged
    diagnostics = loop.diagnostics()
    assert diagnostics["selected_model"] == "plain" and np.isnan(diagnostics["beta"])
    assert np.isfinite(diagnostics["acquisition_value"]) and diagnostics["outputscale"] > 0


def test_asked_recommendation_is_the_judged_ride_of_largest_posterior_mean():
    loop = PBOLoop(PBOSettings.for_method("pk_pbo_refine", BOUNDS, num_restarts=2, raw_samples=32), quadratic_prior())
    for _ in range(3):
        loop.tell(answer(loop.ask()))
    best, value = loop.best()
    rides = torch.unique(loop.X, dim=0)
    assert any(np.array_equal(best, r.numpy()) for r in rides)
    with torch.no_grad():
        means = loop.model().posterior(rides).mean.reshape(-1)
    assert value == pytest.approx(float(means.max()))


def test_diagnostics_report_the_kernel_and_beta_of_the_model_that_chose_the_pair():
    loop = PBOLoop(PBOSettings.for_method("pk_pbo_paper", BOUNDS, num_restarts=2, raw_samples=32), quadratic_prior())
    pair = loop.ask()
    d = loop.diagnostics()
    kernel = loop.model().covar_module
    assert d["outputscale"] == pytest.approx(float(kernel.outputscale))
    assert [d["lengthscale_0"], d["lengthscale_1"]] == pytest.approx(
        kernel.base_kernel.lengthscale.reshape(-1).tolist()
    )
    assert d["beta"] == pytest.approx(10.0) and d["selected_model"] == "prior"
    from botorch.acquisition.preference import AnalyticExpectedUtilityOfBestOption

    expected = AnalyticExpectedUtilityOfBestOption(pref_model=loop.model())(
        torch.as_tensor(np.stack(pair)).unsqueeze(0)
    )
    assert d["acquisition_value"] == pytest.approx(float(expected))


def test_prior_exponent_needs_a_single_challenger_and_recommendation_a_known_rule():
    with pytest.raises(SettingsError, match="eubo_incumbent"):
        settings(prior_exponent=2.0, acquisition="eubo")
    with pytest.raises(SettingsError, match="recommendation"):
        settings(recommendation="anywhere")
    with pytest.raises(SettingsError, match="prior_exponent"):
        settings(prior_exponent=-1.0, acquisition="eubo_incumbent")
    assert PBOSettings.for_method("pk_pbo_incumbent_first", BOUNDS) == PBOSettings(bounds=BOUNDS)


def test_eubo_refine_challenges_the_incumbent_nearby_every_second_pair():
    from botorch_pkpbo.acquisition import refine_half_width

    loop = PBOLoop(settings(acquisition="eubo_refine", recommendation="asked"), quadratic_prior())
    dm_best = loop.prior.grid[np.argmax(loop.prior.utilities)]
    first = loop.ask()
    np.testing.assert_array_equal(first[0], dm_best)
    for n in range(1, 5):
        loop.tell(answer(loop.ask()))
        incumbent = loop.best()[0]
        pair = loop.ask()
        if n % 2 == 0:  # a refinement pair: the incumbent and a challenger near it
            np.testing.assert_array_equal(pair[0], incumbent)
            width = refine_half_width(len(loop.C)) * (np.array(BOUNDS[1]) - np.array(BOUNDS[0]))
            assert (np.abs(pair[1] - incumbent) <= width + 1e-9).all()


def test_answers_recommendation_ranks_by_the_passengers_comparisons_alone():
    loop = PBOLoop(settings(recommendation="answers", model_selection="none"), quadratic_prior(sign=-1.0))
    for _ in range(3):
        loop.tell(answer(loop.ask()))
    plain = loop.answers_model()
    assert plain.simulated is None or not bool(plain.simulated.any())
    assert len(plain.comparisons) == len(loop.C)  # no simulated comparisons in it
    best, value = loop.best()
    rides = torch.unique(loop.X, dim=0)
    with torch.no_grad():
        means = plain.posterior(rides).mean.reshape(-1)
    assert value == pytest.approx(float(means.max()))
    np.testing.assert_array_equal(best, rides[int(torch.argmax(means))].numpy())


@pytest.mark.parametrize("with_prior", [True, False])
def test_logit_link_reaches_every_model_of_the_loop(with_prior):
    from botorch.models.likelihoods.pairwise import PairwiseLogitLikelihood

    from botorch_pkpbo import SplitLogitLikelihood

    loop = PBOLoop(settings(link="logit", seed=1), prior=small_prior() if with_prior else None)
    for _ in range(3):
        pair = loop.ask()
        loop.tell(answer(pair))
    model = loop.model()
    assert isinstance(model.likelihood, PairwiseLogitLikelihood)
    if with_prior and loop.selected_model == "prior":
        assert isinstance(model.likelihood, SplitLogitLikelihood) and bool(model.simulated.any())
    if with_prior:
        assert isinstance(loop.answers_model().likelihood, SplitLogitLikelihood)
    theta, _ = loop.best()
    assert theta.shape == (2,)


def test_old_settings_without_a_link_read_as_probit():
    values = settings().asdict()
    del values["link"]
    assert PBOSettings.from_dict(values).link == "probit"


@pytest.mark.parametrize("method", ["pk_pbo_keep", "pk_pbo_keep_latest", "pk_pbo_challenge_latest"])
def test_keep_asks_the_recommended_ride_against_a_challenger_every_time(method):
    loop = PBOLoop(PBOSettings.for_method(method, BOUNDS, num_restarts=2, raw_samples=32), quadratic_prior(optimum=0.6))
    for _ in range(5):
        recommended = loop.best()[0]
        pair = loop.ask()
        np.testing.assert_array_equal(pair[0], recommended)
        assert not np.allclose(pair[1], recommended)
        loop.tell(answer(pair))
    rides = np.unique(loop.X.numpy(), axis=0)
    recommended = loop.best()[0]
    assert any(np.array_equal(recommended, ride) for ride in rides)


@pytest.mark.parametrize("method", ["pk_pbo_keep", "pk_pbo_keep_latest", "pk_pbo_challenge_latest"])
def test_keep_recommends_the_best_ride_asked_when_the_answers_are_noise_free(method):
    loop = PBOLoop(PBOSettings.for_method(method, BOUNDS, num_restarts=2, raw_samples=32), quadratic_prior(optimum=0.6))
    for _ in range(8):
        loop.tell(answer(loop.ask()))
    rides = np.unique(loop.X.numpy(), axis=0)
    best_asked = rides[np.argmax([utility(ride) for ride in rides])]
    np.testing.assert_array_equal(loop.best()[0], best_asked)


def test_keep_hedge_holds_the_recommended_ride_except_in_the_answers_pairs():
    loop = PBOLoop(
        PBOSettings.for_method("pk_pbo_keep_hedge", BOUNDS, num_restarts=2, raw_samples=32, hedge_from=3),
        quadratic_prior(optimum=0.6),
    )
    for n in range(6):
        recommended = loop.best()[0]
        pair = loop.ask()
        hedged = n >= 3 and n % 2 == 1
        assert loop.diagnostics()["pair_model"] == ("answers" if hedged else "selected")
        if not hedged:
            np.testing.assert_array_equal(pair[0], recommended)
        loop.tell(answer(pair))


def agree_loop(prior):
    return PBOLoop(PBOSettings.for_method("pk_pbo_agree", BOUNDS, num_restarts=2, raw_samples=32), prior)


def test_agreement_keeps_the_recommended_ride_while_a_right_prior_agrees():
    loop = agree_loop(quadratic_prior())
    for _ in range(6):
        assert loop.prior_agrees()
        recommended = loop.best()[0]
        pair = loop.ask()
        np.testing.assert_array_equal(pair[0], recommended)
        loop.tell(answer(pair))
        winner = loop.X[loop.C[-1, 0]].numpy()
        np.testing.assert_array_equal(loop.best()[0], winner)
        np.testing.assert_array_equal(loop.best()[0], loop.recommend("latest_winner")[0])


def test_agreement_explores_and_recommends_by_the_box_once_a_reversed_prior_disagrees():
    loop = agree_loop(quadratic_prior(sign=-1.0))
    for _ in range(8):
        loop.tell(answer(loop.ask()))
    assert not loop.prior_agrees()
    np.testing.assert_array_equal(loop.best()[0], loop.recommend("box")[0])
    recommended, pair = loop.best()[0], loop.ask()
    assert not any(np.array_equal(ride, recommended) for ride in pair)  # EUBO's two rides, not the incumbent's


def test_a_lapse_lets_a_right_prior_hold_through_a_wrong_answer():
    def with_wrong_answers(lapse):
        loop = PBOLoop(
            PBOSettings.for_method("pk_pbo_agree", BOUNDS, num_restarts=2, raw_samples=32, agreement_lapse=lapse),
            quadratic_prior(),
        )
        for n in range(6):
            pair = loop.ask()
            right = answer(pair)
            loop.tell(right if n % 3 else ("b" if right == "a" else "a"))  # every third answer wrong
        return loop

    strict, lapsed = with_wrong_answers(0.0), with_wrong_answers(0.2)
    assert not strict.prior_agrees()
    assert lapsed.prior_agrees()


def test_agreement_selection_drops_a_reversed_prior_for_the_answers_model():
    settings_ = PBOSettings.for_method("pk_pbo_agree_drop", BOUNDS, num_restarts=2, raw_samples=32)
    right, reversed_ = PBOLoop(settings_, quadratic_prior()), PBOLoop(settings_, quadratic_prior(sign=-1.0))
    for loop in (right, reversed_):
        for _ in range(8):
            loop.tell(answer(loop.ask()))
    assert right.prior_agrees() and right.selected_model == "prior"
    assert right.model() is not right.answers_model()
    assert not reversed_.prior_agrees() and reversed_.selected_model == "plain"
    assert reversed_.model() is reversed_.answers_model()
    np.testing.assert_array_equal(reversed_.best()[0], reversed_.recommend("box")[0])
    recommended, pair = reversed_.best()[0], reversed_.ask()
    assert reversed_.diagnostics()["selected_model"] == "plain"
    assert not any(np.array_equal(ride, recommended) for ride in pair)  # EUBO's two rides under the answers


def test_a_loop_without_prior_never_agrees():
    loop = PBOLoop(settings())
    assert not loop.prior_agrees()
    loop.tell(answer(loop.ask()))
    assert not loop.prior_agrees()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_agree_pibo_is_agree_drop_lapse_until_its_first_challenger(sign):
    def loop_of(method):
        return PBOLoop(PBOSettings.for_method(method, BOUNDS, num_restarts=2, raw_samples=32), quadratic_prior(sign))

    pibo, drop = loop_of("pk_pbo_agree_pibo"), loop_of("pk_pbo_checked")
    first = pibo.ask()
    np.testing.assert_array_equal(first, drop.ask())  # the same opening: DM's best against EUBO's challenger
    for loop in (pibo, drop):
        loop.tell(answer(first))
    if sign > 0:
        assert pibo.prior_agrees()
        np.testing.assert_array_equal(pibo.ask()[0], pibo.X[pibo.C[-1, 0]].numpy())  # it keeps the latest winner
        assert pibo.diagnostics()["pair_model"] == "answers"  # piBO's challenger: the answers, steered by the belief


def test_agree_exploit_asks_the_box_maximizer_against_the_latest_winner_after_an_odd_answer():
    loop = PBOLoop(
        PBOSettings.for_method("pk_pbo_agree_exploit", BOUNDS, num_restarts=2, raw_samples=32), quadratic_prior()
    )
    loop.tell(answer(loop.ask()))
    assert loop.prior_agrees()
    box = loop.recommend("box")[0]
    pair = loop.ask()
    np.testing.assert_array_equal(pair[0], loop.X[loop.C[-1, 0]].numpy())
    assert np.abs(box - pair[0]).max() >= 0.05  # the best guess is not the kept ride (a box of width 1) ...
    np.testing.assert_array_equal(pair[1], box)  # ... so it is the challenger


def test_a_disagreement_beta_weakens_the_prior_instead_of_dropping_it():
    settings_ = PBOSettings.for_method("pk_pbo_agree_soft", BOUNDS, num_restarts=2, raw_samples=32)
    assert settings_.disagreement_beta == 100.0
    loop = PBOLoop(settings_, quadratic_prior(sign=-1.0))
    for _ in range(8):
        loop.tell(answer(loop.ask()))
    assert not loop.prior_agrees()
    assert loop.selected_model == "weakened"
    model = loop.model()
    assert model is not loop.answers_model()
    assert float(model.likelihood.beta) == pytest.approx(100.0)
    assert int(model.simulated.sum()) == len(quadratic_prior().comparisons)  # the simulated comparisons stay
    loop.ask()
    assert loop.diagnostics()["beta"] == pytest.approx(100.0)
    with pytest.raises(SettingsError, match="disagreement_beta"):
        PBOSettings(bounds=BOUNDS, disagreement_beta=-1.0)


def test_a_loop_weighs_earlier_passengers_beside_the_dm():
    from botorch_pkpbo.comparisons import ComparisonSet

    rng = np.random.default_rng(3)
    rides = [(rng.random(2), rng.random(2)) for _ in range(8)]
    weights = {}
    for sign in (1.0, -1.0):  # an earlier passenger like this one, and one opposite
        ordered = [(a, b) if sign * utility(a) >= sign * utility(b) else (b, a) for a, b in rides]
        earlier = ComparisonSet.from_rides([w for w, _ in ordered], [lo for _, lo in ordered], d=2)
        loop = PBOLoop(
            PBOSettings.for_method("pk_pbo_rank", BOUNDS, num_restarts=2, raw_samples=32),
            quadratic_prior(sign=-1.0),
            sources={"P001": earlier},
        )
        assert loop.rank_weights == {}  # nothing fitted yet
        for _ in range(6):
            loop.tell(answer(loop.ask()))
        loop.model()
        assert list(loop.rank_weights) == ["prior", "P001", "answers"]
        assert sum(loop.rank_weights.values()) == pytest.approx(1.0)
        weights[sign] = loop.rank_weights["P001"]
    assert weights[1.0] > weights[-1.0]
    with pytest.raises(LoopError, match="model_selection='rank'"):
        PBOLoop(settings(), small_prior(), sources={"P001": earlier})


def test_a_population_loop_first_challenges_with_the_earlier_passengers_best_rides():
    from botorch_pkpbo.comparisons import ComparisonSet
    from botorch_pkpbo.policies import POPULATION_PAIRS

    rng = np.random.default_rng(5)
    rides = [(rng.random(2), rng.random(2)) for _ in range(8)]
    ordered = [(a, b) if utility(a) >= utility(b) else (b, a) for a, b in rides]  # a passenger like this one
    earlier = ComparisonSet.from_rides([w for w, _ in ordered], [lo for _, lo in ordered], d=2)
    never_beaten = {tuple(w) for w, _ in ordered} - {tuple(lo) for _, lo in ordered}
    loop = PBOLoop(
        PBOSettings.for_method("pk_pbo_population", BOUNDS, num_restarts=2, raw_samples=32),
        quadratic_prior(sign=-1.0),  # a DM opposite to both
        sources={"P001": earlier},
    )
    best = loop._builder.source_best_rides()
    assert best.shape == (1, 2) and tuple(best[0].tolist()) in never_beaten
    a, b = loop.ask()
    np.testing.assert_allclose(b, best[0].numpy())  # the DM's best ride against the earlier passenger's
    loop.tell(answer((a, b)))
    for _ in range(POPULATION_PAIRS):
        pair = loop.ask()
        assert not np.allclose(pair[1], best[0].numpy())  # asked once only
        loop.tell(answer(pair))
    assert utility(loop.best()[0]) >= utility(best[0].numpy())

import numpy as np
import pytest
import torch
from botorch.models import PairwiseGP

from botorch_pkpbo import PBOSettings, PriorData, PriorInformedPairwiseGP, grid, laplace_log_evidence, select_pairs
from botorch_pkpbo.fitting import FittedModels, ModelBuilder

BOUNDS = ((0.0, 0.0), (1.0, 1.0))


def utility(theta):
    return -float(((np.asarray(theta) - 0.3) ** 2).sum())


def prior(sign: float = 1.0) -> PriorData:
    points = grid(np.array(BOUNDS), 4)
    u = np.array([sign * utility(p) for p in points])
    return PriorData.from_pairs(points, u, select_pairs(u, 9))


def answers(n: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(seed)
    X, C = [], []
    for i in range(n):
        a, b = rng.random(2), rng.random(2)
        X += [a, b]
        C.append([2 * i, 2 * i + 1] if utility(a) >= utility(b) else [2 * i + 1, 2 * i])
    return torch.tensor(np.array(X)), torch.tensor(C)


def settings(**kwargs):
    return PBOSettings(bounds=BOUNDS, num_restarts=2, raw_samples=32, **kwargs)


def test_without_a_prior_it_is_botorchs_pairwise_gp():
    X, C = answers(4)
    fitted = ModelBuilder(settings(simulated_comparisons=False), None).select(X, C, beta=10.0)
    assert type(fitted.model) is PairwiseGP and fitted.name == "plain" and fitted.answers_model is None


def test_a_prior_gives_the_prior_model_and_selection_keeps_the_answers_model():
    X, C = answers(4)
    none = ModelBuilder(settings(model_selection="none"), prior()).select(X, C, beta=10.0)
    assert isinstance(none.model, PriorInformedPairwiseGP) and none.name == "prior" and none.answers_model is None
    assert int(none.model.simulated.sum()) == 9
    chosen = ModelBuilder(settings(model_selection="evidence"), prior()).select(X, C, beta=10.0)
    assert chosen.answers_model is not None and not bool(chosen.answers_model.simulated.any())
    assert chosen.model is (chosen.answers_model if chosen.name == "plain" else chosen.model)


def test_evidence_selection_follows_the_conditional_evidence():
    X, C = answers(8)
    for sign in (1.0, -1.0):  # a prior that agrees with the answers, and one that contradicts them
        builder = ModelBuilder(settings(model_selection="evidence"), prior(sign))
        fitted = builder.select(X, C, beta=1.5)
        model = builder.prior_model(X, C, beta=1.5)
        gain = builder.evidence_given_prior(model) - float(laplace_log_evidence(builder.answers_model(X, C)))
        assert fitted.name == ("prior" if gain >= 0 else "plain")
    assert ModelBuilder(settings(), prior(-1.0)).select(X, C, beta=1.5).name == "plain"


def test_the_conditional_evidence_of_no_simulation_is_the_evidence():
    X, C = answers(5)
    builder = ModelBuilder(settings(simulated_comparisons=False, prior_mean=True), prior())
    model = builder.prior_model(X, C, beta=10.0)
    assert builder.evidence_given_prior(model) == pytest.approx(float(laplace_log_evidence(model)))


def test_selection_is_a_value_with_no_state_behind_it():
    X, C = answers(4)
    builder = ModelBuilder(settings(), prior())
    torch.manual_seed(0)
    first = builder.select(X, C, beta=10.0)
    torch.manual_seed(0)
    second = builder.select(X, C, beta=10.0)
    assert isinstance(first, FittedModels) and first.model is not second.model
    torch.testing.assert_close(first.model.utility, second.model.utility)
    answer_independent = {"_utility_prior_template", "_interpolation", "_source_bests"}  # of the prior and sources
    assert vars(builder).keys() == {"settings", "prior", "sources", "bounds", "d", *answer_independent}


def test_the_prior_mean_alone_needs_no_answer():
    model = ModelBuilder(settings(prior_mean=True, simulated_comparisons=False), prior()).prior_model(
        torch.empty(0, 2, dtype=torch.float64), torch.empty(0, 2, dtype=torch.long), beta=10.0
    )
    assert model.utility_prior is not None


def test_prior_steps_need_prior_data():
    with pytest.raises(ValueError, match="needs prior data"):
        ModelBuilder(settings(), None).utility_prior_template()


def test_agreement_selection_is_the_evidence_selection_until_the_answers_disagree():
    X, C = answers(8)
    evidence, agreement = (ModelBuilder(settings(model_selection=s), prior()) for s in ("evidence", "agreement"))
    torch.manual_seed(0)
    by_evidence = evidence.select(X, C, beta=1.5)
    assert by_evidence.name == "prior"  # a prior that agrees with the answers: the evidence keeps it
    torch.manual_seed(0)
    agreeing = agreement.select(X, C, beta=1.5, prior_agrees=True)
    assert agreeing.name == "prior" and agreeing.log_evidence_gain == pytest.approx(by_evidence.log_evidence_gain)
    torch.testing.assert_close(agreeing.model.utility, by_evidence.model.utility)
    disagreeing = agreement.select(X, C, beta=1.5, prior_agrees=False)
    assert disagreeing.name == "plain" and disagreeing.model is disagreeing.answers_model
    assert isinstance(disagreeing.prior_model, PriorInformedPairwiseGP)


def test_other_selections_ignore_the_agreement():
    X, C = answers(4)
    for selection in ("none", "evidence"):
        builder = ModelBuilder(settings(model_selection=selection), prior())
        torch.manual_seed(0)
        agreeing = builder.select(X, C, beta=10.0, prior_agrees=True)
        torch.manual_seed(0)
        disagreeing = builder.select(X, C, beta=10.0, prior_agrees=False)
        assert agreeing.name == disagreeing.name
        torch.testing.assert_close(agreeing.model.utility, disagreeing.model.utility)


def source_of(n: int, seed: int, sign: float = 1.0):
    from botorch_pkpbo.comparisons import ComparisonSet

    rng = np.random.default_rng(seed)
    pairs = [(rng.random(2), rng.random(2)) for _ in range(n)]
    ordered = [(a, b) if sign * utility(a) >= sign * utility(b) else (b, a) for a, b in pairs]
    return ComparisonSet.from_rides([w for w, _ in ordered], [lo for _, lo in ordered], d=2)


def test_sources_are_weighed_beside_the_dm_by_the_passengers_answers():
    X, C = answers(8)
    sources = {"unlike": source_of(12, seed=5, sign=-1.0), "like": source_of(12, seed=6)}
    builder = ModelBuilder(settings(model_selection="rank"), prior(-1.0), sources)
    fitted = builder.select(X, C, beta=10.0)
    assert list(fitted.weights) == ["prior", "unlike", "like", "answers"]
    assert sum(fitted.weights.values()) == pytest.approx(1.0)
    assert fitted.weights["like"] > max(fitted.weights["prior"], fitted.weights["unlike"])
    kept = [name for name, w in fitted.weights.items() if w > 0]
    assert len(fitted.model.components) == len(kept)
    assert fitted.model.model_weights.tolist() == pytest.approx([fitted.weights[name] for name in kept])
    alone = ModelBuilder(settings(model_selection="rank"), prior(-1.0)).select(X, C, beta=10.0)
    assert list(alone.weights) == ["prior", "answers"]  # no source: the two models of before


def test_a_source_model_holds_its_comparisons_at_the_dms_beta_with_the_answers():
    X, C = answers(3)
    source = source_of(5, seed=1)
    builder = ModelBuilder(settings(model_selection="rank"), prior(), {"P001": source})
    template = builder.prior_model(X, C, beta=10.0)
    model = builder._source_builder(template, source, X, beta=10.0)(C)
    assert int(model.simulated.sum()) == 5 and int((~model.simulated).sum()) == 3
    assert model.likelihood.beta.item() == pytest.approx(10.0) and model.utility_prior is None


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"model_selection": "evidence"}, "model_selection='rank'"),
        ({"prior": None}, "a prior"),
        ({"name": "prior"}, "are the DM's and the answers model's"),
        ({"source": "not comparisons"}, "must be a ComparisonSet"),
        ({"d": 3}, "has d=3 but the bounds have d=2"),
    ],
)
def test_sources_the_builder_cannot_weigh_are_refused_by_name(changes, match):
    from botorch_pkpbo.comparisons import ComparisonSet

    source = changes.get("source", source_of(3, seed=0))
    if "d" in changes:
        source = ComparisonSet(torch.rand(4, changes["d"], dtype=torch.float64), torch.tensor([[0, 1], [2, 3]]))
    with pytest.raises(ValueError, match=match):
        ModelBuilder(
            settings(model_selection=changes.get("model_selection", "rank")),
            changes.get("prior", prior()),
            {changes.get("name", "P001"): source},
        )


def test_a_comparison_set_of_rides_puts_each_winner_first():
    from botorch_pkpbo.comparisons import ComparisonSet

    rides = ComparisonSet.from_rides([[0.1, 0.2], [0.5, 0.5]], [[0.9, 0.9], [0.0, 1.0]], d=2)
    assert rides.datapoints[rides.comparisons[:, 0]].tolist() == [[0.1, 0.2], [0.5, 0.5]]
    assert rides.datapoints[rides.comparisons[:, 1]].tolist() == [[0.9, 0.9], [0.0, 1.0]]
    assert ComparisonSet.from_rides([], [], d=3).datapoints.shape == (0, 3)
    with pytest.raises(ValueError, match="2 winners for 1 losers"):
        ComparisonSet.from_rides([[0.1, 0.2], [0.5, 0.5]], [[0.9, 0.9]], d=2)
    with pytest.raises(ValueError, match="n x d"):
        ComparisonSet(torch.rand(2, 2, 2, dtype=torch.float64), torch.tensor([[0, 1]]))
    with pytest.raises(IndexError, match="indices must lie in"):
        ComparisonSet(torch.rand(2, 2, dtype=torch.float64), torch.tensor([[0, 5]]))

import math

import pytest
import torch
from scipy.stats import norm

from botorch_pkpbo.prior_agreement import AGREEMENT_THRESHOLD, agreement_log_ratios, prior_agrees

RIDES = torch.tensor([[0.0], [1.0], [2.0], [3.0]], dtype=torch.float64)


def g(rides):
    return rides[:, 0].clone()  # the DM ranks larger rides higher


def test_log_ratios_are_the_probit_of_the_dms_difference_against_a_coin():
    comparisons = torch.tensor([[1, 0], [0, 2], [3, 3], [3, 0]])
    for scale in (0.5, 1.0, 2.0):
        ratios = agreement_log_ratios(g, RIDES, comparisons, scale=scale)
        expected = [math.log(2) + norm.logcdf(d / scale) for d in (1.0, -2.0, 0.0, 3.0)]
        torch.testing.assert_close(ratios, torch.tensor(expected, dtype=torch.float64))
    assert float(ratios[2]) == pytest.approx(0.0)  # an indifferent DM says nothing
    assert bool((ratios <= math.log(2)).all())


@pytest.mark.parametrize("lapse", [0.05, 0.2, 0.5])
def test_a_lapse_mixes_a_coin_into_the_dms_probit(lapse):
    comparisons = torch.tensor([[1, 0], [0, 3], [3, 3]])
    ratios = agreement_log_ratios(g, RIDES, comparisons, scale=0.5, lapse=lapse)
    expected = [math.log(2 * (lapse / 2 + (1 - lapse) * norm.cdf(d / 0.5))) for d in (1.0, -3.0, 0.0)]
    torch.testing.assert_close(ratios, torch.tensor(expected, dtype=torch.float64))
    sure = agreement_log_ratios(g, RIDES, torch.tensor([[0, 3]]), scale=0.01, lapse=lapse)
    assert float(sure[0]) == pytest.approx(math.log(lapse))  # a contradiction costs at most log(1 / lapse)


def test_a_sure_contradiction_is_not_clamped():
    ratio = agreement_log_ratios(g, RIDES, torch.tensor([[0, 3]]), scale=0.1)
    assert float(ratio[0]) == pytest.approx(math.log(2) + norm.logcdf(-30.0))
    assert float(ratio[0]) < -400


def test_the_prior_holds_until_the_answers_speak_against_it():
    agreeing = torch.tensor([[1, 0], [2, 1], [3, 2]])
    assert prior_agrees(g, RIDES, agreeing)
    assert prior_agrees(g, RIDES, torch.empty(0, 2, dtype=torch.long))
    contradicting = agreeing.flip(-1)
    total = float(agreement_log_ratios(g, RIDES, contradicting).sum())
    assert total < AGREEMENT_THRESHOLD
    assert not prior_agrees(g, RIDES, contradicting)
    assert prior_agrees(g, RIDES, contradicting, threshold=total)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"scale": 0.0}, "scale"),
        ({"lapse": 1.0}, "lapse"),
        ({"lapse": -0.1}, "lapse"),
        ({"comparisons": torch.tensor([0, 1])}, "m x 2"),
        ({"utility": lambda rides: rides[:2, 0]}, "2 values for 4 rides"),
    ],
)
def test_bad_input_is_named(kwargs, match):
    args = {"utility": g, "rides": RIDES, "comparisons": torch.tensor([[1, 0]]), **kwargs}
    with pytest.raises(ValueError, match=match):
        agreement_log_ratios(**args)

r"""The virtual DM's data through Ax's transforms, and the recommendation back."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch

pytest.importorskip("ax")

from ax.adapter.registry import Cont_X_trans  # noqa: E402
from ax.adapter.torch import TorchAdapter  # noqa: E402
from ax.adapter.transforms.standardize_y import StandardizeY  # noqa: E402
from ax.core import Arm, GeneratorRun  # noqa: E402
from ax.core.experiment import Experiment  # noqa: E402
from ax.core.metric import Metric  # noqa: E402
from ax.core.objective import Objective  # noqa: E402
from ax.core.optimization_config import OptimizationConfig  # noqa: E402
from ax.core.parameter import ParameterType, RangeParameter  # noqa: E402
from ax.core.search_space import SearchSpace  # noqa: E402
from ax.utils.common.constants import Keys  # noqa: E402

from botorch_pkpbo import PriorInformedPairwiseGP  # noqa: E402
from botorch_pkpbo.ax_space import (  # noqa: E402
    adapter_model,
    best_asked_arm,
    best_predicted_parameters,
    from_model_space,
    preference_adapter,
    simulated_model_options,
    to_model_space,
    transforms_on_space,
)

PREFERENCE = Keys.PAIRWISE_PREFERENCE_QUERY.value
NAMES = ("a", "b", "c")
OPTIMUM = np.array([-1.0, 0.3, 6.0])  # in (log10 a, b, c)


def search_space() -> SearchSpace:
    r"""Three parameters, none in the unit cube, the first on a log scale."""
    return SearchSpace(
        [
            RangeParameter("a", ParameterType.FLOAT, 1e-3, 10.0, log_scale=True),
            RangeParameter("b", ParameterType.FLOAT, -3.0, 1.0),
            RangeParameter("c", ParameterType.FLOAT, 0.0, 10.0),
        ]
    )


def utility(points: np.ndarray) -> np.ndarray:
    z = np.stack([np.log10(points[:, 0]), points[:, 1], points[:, 2] / 4], -1)
    return -np.square(z - OPTIMUM * [1, 1, 0.25]).sum(-1)


def experiment_with(pairs: list[np.ndarray]) -> Experiment:
    metric = Metric(name=PREFERENCE)
    objective = Objective(expression=PREFERENCE, metric_name_to_signature={PREFERENCE: metric.signature})
    experiment = Experiment(
        search_space=search_space(),
        optimization_config=OptimizationConfig(objective=objective),
        tracking_metrics=[metric],
        is_test=True,
    )
    for pair in pairs:
        trial = experiment.new_batch_trial(
            generator_run=GeneratorRun([Arm(parameters=dict(zip(NAMES, map(float, p)))) for p in pair])
        )
        first_wins = int(utility(pair)[0] > utility(pair)[1])
        trial.attach_batch_trial_data(
            raw_data={trial.arms[0].name: {PREFERENCE: first_wins}, trial.arms[1].name: {PREFERENCE: 1 - first_wins}}
        )
        trial.mark_running(no_runner_required=True)
        trial.mark_completed()
    return experiment


def dm_points() -> list[dict[str, float]]:
    rng = np.random.default_rng(3)
    raw = np.stack([10 ** rng.uniform(-3, 1, 40), rng.uniform(-3, 1, 40), rng.uniform(0, 10, 40)], -1)
    return [dict(zip(NAMES, map(float, p))) for p in raw]


def dm_comparisons(points: list[dict[str, float]]) -> torch.Tensor:
    values = utility(np.array([[p[n] for n in NAMES] for p in points]))
    pairs = [(i, i + 1) if values[i] > values[i + 1] else (i + 1, i) for i in range(0, len(points) - 1, 2)]
    return torch.tensor(pairs)


def fitted_adapter(experiment: Experiment, options: dict, bounds: torch.Tensor | None = None) -> TorchAdapter:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return preference_adapter(experiment, options, transforms=Cont_X_trans, normalize_bounds=bounds)


@pytest.fixture(scope="module")
def experiment() -> Experiment:
    rng = np.random.default_rng(0)
    pairs = [
        np.stack([10 ** rng.uniform(-3, 1, 2), rng.uniform(-3, 1, 2), rng.uniform(0, 10, 2)], -1) for _ in range(4)
    ]
    return experiment_with(pairs)


@pytest.fixture(scope="module")
def adapter(experiment: Experiment) -> TorchAdapter:
    points = dm_points()
    options = simulated_model_options(experiment, points, dm_comparisons(points), transforms=Cont_X_trans, beta=10.0)
    return fitted_adapter(experiment, options)


def test_log_then_unit_x_by_the_closed_form():
    built, space = transforms_on_space(search_space(), Cont_X_trans)
    point = {"a": 0.05, "b": -0.5, "c": 2.5}
    mapped = to_model_space([point], built, list(space.parameters))[0]
    expected = [(math.log10(0.05) + 3) / 4, (-0.5 + 3) / 4, 0.25]
    torch.testing.assert_close(mapped, torch.tensor(expected, dtype=torch.double))
    back = from_model_space(mapped, built, list(space.parameters))
    assert back == pytest.approx(point)


def test_y_transforms_are_skipped_and_change_nothing():
    point = {"a": 0.05, "b": -0.5, "c": 2.5}
    plain, space = transforms_on_space(search_space(), Cont_X_trans)
    with_y, _ = transforms_on_space(search_space(), [*Cont_X_trans, StandardizeY])
    names = list(space.parameters)
    torch.testing.assert_close(to_model_space([point], with_y, names), to_model_space([point], plain, names))


def test_the_simulated_points_match_the_adapters_own_transforms(adapter, experiment):
    points = dm_points()
    model = adapter_model(adapter)
    assert isinstance(model, PriorInformedPairwiseGP)
    by_adapter = to_model_space(points, list(adapter.transforms.values()), adapter.parameters)
    options = simulated_model_options(experiment, points, dm_comparisons(points), transforms=Cont_X_trans)
    torch.testing.assert_close(options["simulated_datapoints"], by_adapter)
    used = torch.unique(model.comparisons[model.simulated].flatten())
    inside = model.datapoints[used]
    assert bool(((inside >= 0) & (inside <= 1)).all())  # Log then UnitX: the unit cube
    assert int(model.simulated.sum()) == len(dm_comparisons(points))


def test_raw_simulated_points_are_refused_naming_the_helper(experiment):
    points = dm_points()
    raw = torch.tensor([[p[n] for n in NAMES] for p in points], dtype=torch.double)
    options = {"simulated_datapoints": raw, "simulated_comparisons": dm_comparisons(points)}
    unit_cube = torch.tensor([[0.0] * len(NAMES), [1.0] * len(NAMES)], dtype=torch.double)
    with pytest.raises(Exception, match="simulated_model_options"):  # fixed bounds: the model can check
        fitted_adapter(experiment, options, bounds=unit_cube)


def test_best_asked_arm_is_the_arm_of_largest_posterior_mean(adapter, experiment):
    arm = best_asked_arm(adapter, experiment)
    arms = list(experiment.arms_by_name.values())
    inputs = to_model_space([a.parameters for a in arms], list(adapter.transforms.values()), adapter.parameters)
    with torch.no_grad():
        mean = adapter_model(adapter).posterior(inputs).mean.reshape(-1)
    assert arm is arms[int(torch.argmax(mean))]
    assert set(arm.parameters) == set(NAMES) and 1e-3 <= arm.parameters["a"] <= 10.0


def test_best_predicted_parameters_are_in_the_users_space_and_beat_every_arm(adapter, experiment):
    best = best_predicted_parameters(adapter, num_restarts=4, raw_samples=64)
    assert 1e-3 <= best["a"] <= 10.0 and -3.0 <= best["b"] <= 1.0 and 0.0 <= best["c"] <= 10.0
    transforms = list(adapter.transforms.values())
    arms = [a.parameters for a in experiment.arms_by_name.values()]
    with torch.no_grad():
        model = adapter_model(adapter)
        at_best = model.posterior(to_model_space([best], transforms, adapter.parameters)).mean.item()
        at_arms = model.posterior(to_model_space(arms, transforms, adapter.parameters)).mean.max().item()
    assert at_best >= at_arms - 1e-6


def test_an_arm_outside_the_space_is_refused_naming_the_fix():
    outside = np.array([[0.01, 0.0, 5.0], [0.1, 2.5, 5.0]])  # b = 2.5 > 1
    experiment = experiment_with([outside])
    points = dm_points()
    with pytest.raises(ValueError, match="expand_model_space=False"):
        simulated_model_options(experiment, points, dm_comparisons(points), transforms=Cont_X_trans)

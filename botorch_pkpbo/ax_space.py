r"""The virtual decision maker's data in the space Ax's model sees, and the
recommendation back in the user's space.

Ax's adapter hands its generator the parameters after its transforms (``Log``,
``UnitX``, ``OneHot``, ... of ``Cont_X_trans``); the simulated comparisons travel in
the model's options, past the adapter, so they must be mapped by the same transforms,
and the model's recommendation, found in that space, must be mapped back. These
helpers do both with Ax's own transform classes, so a user keeps Ax's default
transforms and log-scale parameters. They need the ``ax`` extra
(``pip install 'botorch-pkpbo[ax]'``).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any, cast

import torch
from ax.adapter.torch import TorchAdapter
from ax.adapter.transforms.base import Transform
from ax.adapter.transforms.cast import Cast
from ax.adapter.transforms.fill_missing_parameters import FillMissingParameters
from ax.core.arm import Arm
from ax.core.experiment import Experiment
from ax.core.observation import ObservationFeatures
from ax.core.parameter import RangeParameter
from ax.core.search_space import SearchSpace
from ax.core.types import TParameterization
from ax.generators.torch.botorch_modular.generator import BoTorchGenerator
from ax.generators.torch.botorch_modular.surrogate import ModelConfig, SurrogateSpec
from ax.utils.common.constants import Keys
from botorch.acquisition.analytic import PosteriorMean
from botorch.models.model import Model, ModelList
from botorch.models.pairwise_gp import PairwiseLaplaceMarginalLogLikelihood
from botorch.models.transforms.input import Normalize
from botorch.optim import optimize_acqf
from botorch.posteriors.gpytorch import GPyTorchPosterior
from torch import Tensor

from botorch_pkpbo.models import PriorInformedPairwiseGP

#: what every Ax adapter applies before the transforms it is given
ADAPTER_PREFIX: tuple[type[Transform], ...] = (FillMissingParameters, Cast)


def changes_parameters(transform: type[Transform]) -> bool:
    r"""Whether ``transform`` touches parameters (the ``Y`` transforms do not)."""
    return (
        transform.transform_observation_features is not Transform.transform_observation_features
        or transform.transform_search_space is not Transform.transform_search_space
    )


def transforms_on_space(
    search_space: SearchSpace,
    transforms: Sequence[type[Transform]],
    transform_configs: Mapping[str, Any] | None = None,
) -> tuple[list[Transform], SearchSpace]:
    r"""Ax's parameter transforms built on ``search_space`` as an adapter builds them.

    Args:
        search_space: The experiment's search space (the user's parameters).
        transforms: The adapter's ``transforms`` argument.
        transform_configs: The adapter's ``transform_configs`` argument.

    Returns:
        ``(transform instances in order, the transformed search space)``.
    """
    configs = transform_configs or {}
    space, built = search_space.clone(), []
    for transform in (*ADAPTER_PREFIX, *transforms):
        if not changes_parameters(transform):
            continue
        instance = transform(search_space=space.clone(), config=configs.get(transform.__name__))
        space = instance.transform_search_space(space)
        built.append(instance)
    return built, space


def to_model_space(
    parameterizations: Sequence[TParameterization], transforms: Sequence[Transform], feature_names: Sequence[str]
) -> Tensor:
    r"""Parameter dicts in the user's space as the model's inputs.

    Args:
        parameterizations: ``n`` dicts ``name -> value`` in the user's space.
        transforms: Built transforms in order (``adapter.transforms.values()`` or
            :func:`transforms_on_space`'s).
        feature_names: The model's input names in order (``adapter.parameters``).

    Returns:
        An ``n x d`` double tensor.
    """
    features = [ObservationFeatures(parameters=dict(p)) for p in parameterizations]
    for transform in transforms:
        features = transform.transform_observation_features(features)
    return torch.tensor(
        [[float(cast(float, f.parameters[name])) for name in feature_names] for f in features], dtype=torch.double
    )


def from_model_space(point: Tensor, transforms: Sequence[Transform], feature_names: Sequence[str]) -> TParameterization:
    r"""A model input (``d``) as a parameter dict in the user's space."""
    features = [ObservationFeatures(parameters=dict(zip(feature_names, map(float, point))))]
    for transform in reversed(list(transforms)):
        features = transform.untransform_observation_features(features)
    return dict(features[0].parameters)


def check_arms_inside(experiment: Experiment) -> None:
    r"""Refuse arms outside the search space's ranges: Ax would widen its model space
    to cover them (``expand_model_space``), and ``UnitX`` would then scale by other bounds."""
    ranges = {n: p for n, p in experiment.search_space.parameters.items() if isinstance(p, RangeParameter)}
    for arm in experiment.arms_by_name.values():
        for name, parameter in ranges.items():
            value = arm.parameters.get(name)
            if isinstance(value, (int, float)) and not parameter.lower <= value <= parameter.upper:
                raise ValueError(
                    f"arm {arm.name} has {name}={value}, outside its range [{parameter.lower}, {parameter.upper}]: "
                    "Ax widens the model space to cover it, so the simulated datapoints would be scaled by other "
                    "bounds. Keep the arms inside the search space, or build the adapter with expand_model_space=False."
                )


def simulated_model_options(
    experiment: Experiment,
    simulated_parameterizations: Sequence[TParameterization],
    simulated_comparisons: Tensor,
    transforms: Sequence[type[Transform]] = (),
    transform_configs: Mapping[str, Any] | None = None,
    **model_options: Any,
) -> dict[str, Any]:
    r"""``model_options`` for ``PriorInformedPairwiseGP`` in an Ax ``ModelConfig``.

    The virtual decision maker's datapoints, given in the user's space, are mapped by
    the adapter's own transforms into the space the model sees Ax's data in.

    Args:
        experiment: The Ax experiment (its search space; its arms must lie inside it).
        simulated_parameterizations: ``n_sim`` dicts ``name -> value``, the DM's
            datapoints in the user's space.
        simulated_comparisons: ``m_sim x 2`` comparisons into those, winner first.
        transforms: The transforms the adapter is built with (e.g. ``Cont_X_trans``).
        transform_configs: The adapter's ``transform_configs``.
        **model_options: Other model options (``beta``, ``learn_beta``, ...).

    Returns:
        ``{"simulated_datapoints": n_sim x d, "simulated_comparisons": m_sim x 2, **model_options}``.
    """
    check_arms_inside(experiment)
    built, space = transforms_on_space(experiment.search_space, transforms, transform_configs)
    datapoints = to_model_space(simulated_parameterizations, built, list(space.parameters))
    return {"simulated_datapoints": datapoints, "simulated_comparisons": simulated_comparisons, **model_options}


def preference_adapter(
    experiment: Experiment,
    model_options: dict[str, Any],
    transforms: Sequence[type[Transform]] = (),
    model_class: type[Model] | None = None,
    normalize_bounds: Tensor | None = None,
) -> TorchAdapter:
    r"""Ax's ``TorchAdapter`` fitted with a preference GP for the experiment's pairwise
    preference metric (qEUBO generates its pairs).

    The model's config is given for that metric by name: for a preference dataset
    without a per-metric config, Ax 1.3.1 falls back to ``PairwiseGP`` silently.

    Args:
        experiment: An experiment whose objective is ``Keys.PAIRWISE_PREFERENCE_QUERY``.
        model_options: The model's options (:func:`simulated_model_options` for ours;
            ``{}`` for ``PairwiseGP``).
        transforms: The adapter's transforms (those given to :func:`simulated_model_options`).
        model_class: ``PriorInformedPairwiseGP`` by default; ``PairwiseGP`` for a loop without prior.
        normalize_bounds: Fixed bounds of the model's ``Normalize`` (``2 x d``), or
            ``None`` to learn them from the data.

    Returns:
        The fitted adapter (``adapter.gen(n=2)`` gives the next pair).
    """
    metric = Keys.PAIRWISE_PREFERENCE_QUERY.value
    dims = len(transforms_on_space(experiment.search_space, transforms)[1].parameters)
    config = ModelConfig(
        botorch_model_class=model_class or PriorInformedPairwiseGP,
        mll_class=PairwiseLaplaceMarginalLogLikelihood,
        model_options=model_options,
        input_transform_classes=[Normalize],
        input_transform_options={"Normalize": {"d": dims, "bounds": normalize_bounds, "indices": None}},
    )
    return TorchAdapter(
        experiment=experiment,
        search_space=experiment.search_space,
        data=experiment.lookup_data(),
        optimization_config=experiment.optimization_config,
        fit_tracking_metrics=False,
        generator=BoTorchGenerator(
            surrogate_spec=SurrogateSpec(model_configs=[config], metric_to_model_configs={metric: [config]})
        ),
        transforms=list(transforms),
    )


def adapter_model(adapter: TorchAdapter) -> Model:
    r"""The BoTorch model inside a fitted Ax adapter (Ax wraps it in a one-model list)."""
    model = cast(BoTorchGenerator, adapter.generator).surrogate.model
    return cast(Model, model.models[0] if isinstance(model, ModelList) else model)


def best_asked_arm(adapter: TorchAdapter, experiment: Experiment) -> Arm:
    r"""The asked arm of largest posterior mean: the recommendation among the rides the
    passenger knows, as an Ax arm in the user's space.

    Args:
        adapter: A fitted ``TorchAdapter`` whose model is a preference GP.
        experiment: Its experiment (the arms asked).

    Returns:
        The experiment's arm (the first of equals, in the order asked).
    """
    arms = list(experiment.arms_by_name.values())
    inputs = to_model_space([arm.parameters for arm in arms], list(adapter.transforms.values()), adapter.parameters)
    with torch.no_grad():
        mean = cast(GPyTorchPosterior, adapter_model(adapter).posterior(inputs)).mean.reshape(-1)
    return arms[int(torch.argmax(mean))]


def best_predicted_parameters(
    adapter: TorchAdapter, num_restarts: int = 8, raw_samples: int = 256
) -> TParameterization:
    r"""The posterior-mean argmax over the model's box, in the user's space.

    Args:
        adapter: A fitted ``TorchAdapter`` whose model is a preference GP.
        num_restarts: Restarts of the posterior-mean optimization.
        raw_samples: Raw samples for its initial conditions.

    Returns:
        A dict ``name -> value`` in the user's space (log-scale parameters back on
        their scale).
    """
    space = copy.deepcopy(adapter.model_space)
    for transform in adapter.transforms.values():
        space = transform.transform_search_space(space)
    ranges = [cast(RangeParameter, space.parameters[name]) for name in adapter.parameters]
    bounds = torch.tensor([[p.lower for p in ranges], [p.upper for p in ranges]], dtype=torch.double)
    point, _ = optimize_acqf(
        PosteriorMean(adapter_model(adapter)), bounds, q=1, num_restarts=num_restarts, raw_samples=raw_samples
    )
    return from_model_space(point[0].detach(), list(adapter.transforms.values()), adapter.parameters)

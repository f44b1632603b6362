r"""
Inside an Ax experiment
=======================

Prior-informed preference learning inside an Ax experiment.

An Ax ``Experiment`` whose single metric is Ax's pairwise preference query
(``Keys.PAIRWISE_PREFERENCE_QUERY``): every trial is a batch of two arms, the preferred
one's metric is 1 and the other's 0, as Ax's own preference-exploration tools record
it. Ax's ``TorchAdapter`` with a ``BoTorchGenerator`` turns the trials into a BoTorch
``RankingDataset``, builds the model through ``construct_inputs`` and, for this metric,
chooses ``qExpectedUtilityOfBestOption`` to generate the next pair.

``PriorInformedPairwiseGP`` enters through the ``ModelConfig``: the virtual decision
maker's comparisons are not Ax trials (they are no answers of the passenger, and Ax
would count, plot and recommend from them), so they travel in ``model_options``
(``simulated_datapoints``, ``simulated_comparisons``, ``beta``) and
:meth:`PriorInformedPairwiseGP.construct_inputs
<botorch_pkpbo.models.PriorInformedPairwiseGP.construct_inputs>` merges them with
Ax's data and builds the mask. The adapter keeps Ax's parameter transforms
(``Cont_X_trans``: ``Log``, ``UnitX``, ...);
:func:`~botorch_pkpbo.ax_space.simulated_model_options` maps the DM's datapoints,
given in the user's space, by the same transforms, and
:func:`~botorch_pkpbo.ax_space.best_asked_arm` reads the recommendation back as an
arm in the user's space.

The same loop runs with BoTorch's ``PairwiseGP`` (no prior) for comparison, on a
synthetic 3-D quadratic utility whose virtual DM believes the optimum is shifted.
Prints the simple regret per answer of both, and the regret of the arm each model
recommends (read from the model's predictions, not from Ax's trace), and writes them as
CSV.

Run: ``pip install 'botorch-pkpbo[ax]'`` then ``python examples/ax_preference.py --answers 8``
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from ax.adapter.registry import Cont_X_trans
from ax.adapter.torch import TorchAdapter
from ax.core import Arm, GeneratorRun
from ax.core.experiment import Experiment
from ax.core.metric import Metric
from ax.core.objective import Objective
from ax.core.optimization_config import OptimizationConfig
from ax.core.parameter import ParameterType, RangeParameter
from ax.core.search_space import SearchSpace
from ax.utils.common.constants import Keys
from botorch.models import PairwiseGP

from botorch_pkpbo.ax_space import best_asked_arm, preference_adapter, simulated_model_options
from botorch_pkpbo.prior_data import PriorData, grid, select_pairs

NAMES = ("theta0", "theta1", "theta2")
LOWER, UPPER = -3.0, 1.0
OPTIMUM = np.array([-1.2, 0.3, -2.1])
SHIFT = np.array([0.5, -0.4, 0.4])  # the virtual DM's optimum is OPTIMUM + SHIFT
PREFERENCE = Keys.PAIRWISE_PREFERENCE_QUERY.value


def utility(theta: np.ndarray, optimum: np.ndarray = OPTIMUM) -> np.ndarray:
    r"""Quadratic utility, 0 at ``optimum``; ``theta`` is ``... x 3``."""
    return -np.square(np.asarray(theta) - optimum).sum(-1)


def virtual_dm_prior(points_per_dim: int = 5) -> PriorData:
    r"""The virtual DM's comparisons on a grid (largest utility difference)."""
    points = grid(np.array([[LOWER] * len(NAMES), [UPPER] * len(NAMES)]), points_per_dim)
    utilities = utility(points, OPTIMUM + SHIFT)
    return PriorData.from_pairs(points, utilities, select_pairs(utilities, n_pairs=points_per_dim ** len(NAMES)))


def preference_experiment() -> Experiment:
    r"""An Ax experiment over theta whose only metric is the pairwise preference."""
    space = SearchSpace([RangeParameter(n, ParameterType.FLOAT, LOWER, UPPER) for n in NAMES])
    metric = Metric(name=PREFERENCE)
    objective = Objective(expression=PREFERENCE, metric_name_to_signature={PREFERENCE: metric.signature})
    return Experiment(
        search_space=space,
        optimization_config=OptimizationConfig(objective=objective),
        tracking_metrics=[metric],
        name="passenger",
        is_test=True,
    )


def ask_passenger(experiment: Experiment, thetas: np.ndarray) -> None:
    r"""Add the pair ``thetas`` (``2 x 3``) as a batch trial with the passenger's answer."""
    arms = [Arm(parameters=dict(zip(NAMES, map(float, t)))) for t in thetas]
    trial = experiment.new_batch_trial(generator_run=GeneratorRun(arms))
    first_wins = int(utility(thetas[0]) > utility(thetas[1]))
    trial.attach_batch_trial_data(
        raw_data={trial.arms[0].name: {PREFERENCE: first_wins}, trial.arms[1].name: {PREFERENCE: 1 - first_wins}}
    )
    trial.mark_running(no_runner_required=True)
    trial.mark_completed()


def adapter(experiment: Experiment, prior: PriorData | None) -> TorchAdapter:
    r"""Ax's adapter with ``PriorInformedPairwiseGP`` (``prior`` given) or ``PairwiseGP``."""
    if prior is None:
        return preference_adapter(experiment, {}, transforms=Cont_X_trans, model_class=PairwiseGP)
    options = simulated_model_options(
        experiment,
        [dict(zip(NAMES, map(float, theta))) for theta in prior.datapoints],
        prior.comparisons,
        transforms=Cont_X_trans,
        beta=10.0,
    )
    return preference_adapter(experiment, options, transforms=Cont_X_trans)


def next_thetas(model_adapter: TorchAdapter) -> np.ndarray:
    r"""The pair Ax generates (qEUBO), as a ``2 x 3`` array."""
    run = model_adapter.gen(n=2)
    return np.array([[arm.parameters[n] for n in NAMES] for arm in run.arms])


def recommended_theta(model_adapter: TorchAdapter, experiment: Experiment) -> np.ndarray:
    r"""The asked arm the model ranks highest (its posterior mean): the style to keep.

    Ax's trace and raw best point read the preference metric (1 for every pair's
    preferred arm), not the passenger's utility, so the recommendation comes from the
    model Ax fitted, mapped back to the user's space.
    """
    arm = best_asked_arm(model_adapter, experiment)
    return np.array([arm.parameters[n] for n in NAMES])


def run(prior: PriorData | None, answers: int, seed: int) -> list[dict]:
    r"""One session of ``answers`` answers; a row per answer with the simple regret and
    the regret of the recommended arm."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    experiment = preference_experiment()
    ask_passenger(experiment, rng.uniform(LOWER, UPPER, size=(2, len(NAMES))))
    rows = []
    for answer in range(1, answers + 1):
        if answer > 1:
            ask_passenger(experiment, next_thetas(adapter(experiment, prior)))
        asked = np.array([[arm.parameters[n] for n in NAMES] for arm in experiment.arms_by_name.values()])
        recommended = recommended_theta(adapter(experiment, prior), experiment)
        rows.append(
            {
                "method": "pk_pbo" if prior is not None else "standard_pbo",
                "answer": answer,
                "simple_regret": float(-utility(asked).max()),
                "recommendation_regret": float(-utility(recommended)),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0] if __doc__ else None)
    parser.add_argument("--answers", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=Path("results") / "ax_preference.csv")
    args = parser.parse_args()
    torch.set_num_threads(1)  # more threads made preference-GP fits far slower on 2 cores
    prior = virtual_dm_prior()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Ax's and GPyTorch's advice on fits a user cannot act on
        rows = run(prior, args.answers, args.seed) + run(None, args.answers, args.seed)
    table = pd.DataFrame(rows)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.output, index=False)
    print(f"prior: {len(prior.comparisons)} simulated comparisons on {len(prior.datapoints)} grid points")
    print("simple regret and the recommended arm's regret per answer (Ax + qEUBO):")
    curves = table.pivot(index="answer", columns="method", values="simple_regret")
    recommended = table.pivot(index="answer", columns="method", values="recommendation_regret")
    print(pd.concat([curves, recommended.add_suffix(" (recommended)")], axis=1).round(3).to_string())
    regret_figure(curves).savefig(args.output.with_suffix(".png"), dpi=110)


def regret_figure(curves: pd.DataFrame):
    r"""Simple regret per answer of both Ax loops."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2))
    for method in curves.columns:
        ax.plot(curves.index, curves[method], marker="o", label=method)
    ax.set(xlabel="passenger answers", ylabel="simple regret", yscale="log", title="Ax + qEUBO")
    ax.legend()
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    main()

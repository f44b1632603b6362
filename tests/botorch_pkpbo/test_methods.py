import numpy as np
import pytest

from botorch_pkpbo import METHODS, PBOSettings, SettingsError, methods
from botorch_pkpbo.methods import DEFAULT_METHOD, METHOD_ALIASES, METHOD_SUMMARIES, canonical_method

BOUNDS = np.array([[0.0, 0.0], [1.0, 1.0]])


def test_every_method_builds_and_is_summarized():
    for name in METHODS:
        PBOSettings.for_method(name, BOUNDS)
    assert set(METHOD_SUMMARIES) == {*METHODS, "standard_pbo", "glisp"}


@pytest.mark.parametrize("alias, name", sorted(METHOD_ALIASES.items()))
def test_earlier_names_give_the_same_settings(alias, name):
    assert canonical_method(alias) == name and name in METHODS
    assert PBOSettings.for_method(alias, BOUNDS) == PBOSettings.for_method(name, BOUNDS)


def test_only_the_default_method_is_summarized_as_the_default():
    said_default = [name for name, line in METHOD_SUMMARIES.items() if line.startswith("the default")]
    assert said_default == [DEFAULT_METHOD] and DEFAULT_METHOD in METHODS


def test_the_module_names_every_method_that_does_not_recommend_by_the_box():
    for name, values in METHODS.items():
        if values.get("recommendation", "box") != "box":
            assert f"``{name}``" in methods.__doc__, name


def test_pk_pbo_hedges_from_answer_ten():
    assert PBOSettings.for_method("pk_pbo", BOUNDS) == PBOSettings(
        bounds=BOUNDS.tolist(), acquisition="eubo_hedge", hedge_from=10
    )
    assert PBOSettings.for_method("pk_pbo_incumbent_first", BOUNDS) == PBOSettings(bounds=BOUNDS.tolist())


def test_an_unknown_method_lists_the_known_ones():
    with pytest.raises(SettingsError, match="pk_pbo_paper"):
        PBOSettings.for_method("pk_pbo_r9", BOUNDS)


def test_standard_pbo_by_name_is_the_studies_standard_pbo_and_glisp_says_where_it_runs():
    import numpy as np

    from botorch_pkpbo.loop import LoopError, PBOLoop
    from botorch_pkpbo.prior_data import PriorData, grid, select_pairs
    from botorch_pkpbo.settings import PBOSettings, SettingsError

    bounds = np.array([[0.0, 0.0], [1.0, 1.0]])
    by_name = PBOLoop(PBOSettings.for_method("standard_pbo", bounds, seed=3, num_restarts=2, raw_samples=16))
    # the studies' standard PBO: the paper's settings in a loop without a prior
    study = PBOLoop(PBOSettings.for_method("pk_pbo_paper", bounds, seed=3, num_restarts=2, raw_samples=16), None)
    for _ in range(3):
        pairs = [loop.ask() for loop in (by_name, study)]
        assert all(np.array_equal(x, y) for x, y in zip(*pairs))
        for loop in (by_name, study):
            a, b = loop.ask()
            loop.tell("a" if a.sum() >= b.sum() else "b")
    points = grid(bounds, 3)
    prior = PriorData.from_pairs(points, -points.sum(1), select_pairs(-points.sum(1), 4))
    with pytest.raises(LoopError, match="pass prior=None for standard PBO"):
        PBOLoop(PBOSettings.for_method("standard_pbo", bounds), prior)
    with pytest.raises(SettingsError, match="'glisp' is no PBOLoop method: .*run_glisp"):
        PBOSettings.for_method("glisp", bounds)

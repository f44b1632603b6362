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


def test_the_module_names_every_public_method_that_does_not_recommend_by_the_box():
    for name, values in METHODS.items():
        if name in methods.PUBLIC_METHODS and values.get("recommendation", "box") != "box":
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


def test_the_public_list_is_short_starts_with_the_default_and_every_one_runs_by_name():
    from botorch_pkpbo.methods import LOOP_FREE, PUBLIC_METHODS
    from pkpbo.simulation.options import scorecard_parser
    from pkpbo.simulation.runs import PBO_METHODS

    assert len(PUBLIC_METHODS) <= 6 and PUBLIC_METHODS[0] == DEFAULT_METHOD
    for name in PUBLIC_METHODS:
        if name in LOOP_FREE:
            with pytest.raises(SettingsError, match="run_glisp"):
                PBOSettings.for_method(name, BOUNDS)
        else:
            PBOSettings.for_method(name, BOUNDS)
            assert name in PBO_METHODS  # the studies run it by name
    assert scorecard_parser().parse_args([]).methods.split(",") == list(PUBLIC_METHODS)
    help_text = scorecard_parser().format_help()
    assert "pk_pbo_agree_sobol1" not in help_text and "pk_pbo_rank " not in help_text  # candidates leave the help


def test_a_session_takes_the_public_names_and_the_earlier_ones():
    from pkpbo.cli import parser

    for name in ("pk_pbo_checked", "pk_pbo_paper", "pibo_pbo", "pk_pbo_agree_drop_lapse"):
        assert parser().parse_args(["session", "new", "a.pkpbo", "--method", name]).method == name
    with pytest.raises(SystemExit):
        parser().parse_args(["session", "new", "a.pkpbo", "--method", "pk_pbo_r9"])

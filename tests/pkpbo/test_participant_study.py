import numpy as np
import pandas as pd
import pytest

from botorch_pkpbo.prior_data import PriorData, grid, select_pairs
from botorch_pkpbo.session import PreferenceSession
from pkpbo import participant_study
from pkpbo.cli import main
from planner import DEFAULT_THETA_BOUNDS


@pytest.fixture
def prior(tmp_path):
    points = grid(DEFAULT_THETA_BOUNDS, 2)
    utilities = -np.abs(points + 1.5).sum(1)
    path = tmp_path / "prior.npz"
    PriorData.from_pairs(points, utilities, select_pairs(utilities, 12)).save(path)
    return path


def answer(path, *winners):
    with PreferenceSession.open(path) as session:
        for winner in winners:
            session.ask()
            session.tell(winner)


def test_a_study_adds_passengers_lists_them_and_exports_one_table(tmp_path, prior, capsys):
    folder = tmp_path / "drivers"
    assert main(["study", "new", str(folder), "--prior", str(prior), "--seed", "7"]) == 0
    assert (folder / "prior.npz").read_bytes() == prior.read_bytes()  # the study holds its prior
    assert participant_study.study_config(folder)["method"] == "pk_pbo_checked"
    assert main(["study", "add", str(folder)]) == 0 and main(["study", "add", str(folder)]) == 0
    assert "passenger P002: session" in capsys.readouterr().out
    first, second = participant_study.passenger_files(folder)
    answer(first, "a", "b")
    answer(second, "none")
    with PreferenceSession.open(second) as session:
        session.ask()  # left pending
    assert main(["study", "status", str(folder)]) == 0
    status = capsys.readouterr().out
    assert "2 passenger(s), method pk_pbo_checked" in status
    assert "P001: 2 answer(s), no pair pending, recommended theta [" in status
    assert "P002: 1 answer(s), a pair pending, recommended theta" in status
    assert main(["study", "export", str(folder), "--out", str(tmp_path / "answers")]) == 0
    table = participant_study.answers_table(folder)
    assert table.passenger.tolist() == ["P001", "P001", "P002"] and table.answer.tolist() == [1, 2, 1]
    assert table.winner.tolist() == ["a", "b", "none"]
    assert {f"theta_a_{i}" for i in range(5)} | {f"recommended_{i}" for i in range(5)} <= set(table.columns)
    # after each answer: P001's first from the ask that followed it, its second computed by status
    assert table.filter(like="recommended_").notna().all().all()
    assert not np.allclose(table.filter(like="recommended_").iloc[0], table.filter(like="recommended_").iloc[1])
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "answers.parquet"), table)
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "answers.csv"), table)
    with PreferenceSession.open(first) as session:  # each passenger's own seed: the study's plus their number
        assert session.settings.seed == 8


def test_an_id_taken_meanwhile_is_skipped_and_a_study_is_never_overwritten(tmp_path, prior, capsys):
    folder = tmp_path / "drivers"
    participant_study.create_study(folder, prior, "pk_pbo_checked", 0, {})
    participant_study.add_passenger(folder)
    (folder / "passengers" / "P002.pkpbo").write_bytes((folder / "passengers" / "P001.pkpbo").read_bytes())
    (folder / "passengers" / "P001.pkpbo").rename(folder / "passengers" / "P003.pkpbo")  # 2 files; P002, P003 taken
    passenger, _ = participant_study.add_passenger(folder)
    assert passenger == "P004"
    (folder / "passengers" / "P004.pkpbo").unlink()
    (folder / "passengers" / "P003.pkpbo").unlink()
    assert participant_study.add_passenger(folder)[0] == "P003"  # the next after the highest id there
    (folder / "passengers" / "P002.pkpbo").rename(folder / "passengers" / "P009.pkpbo")
    assert participant_study.add_passenger(folder)[0] == "P010"  # never one below the highest
    assert main(["study", "new", str(folder), "--prior", str(prior)]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["study", "status", str(tmp_path)]) == 2
    assert "is no study" in capsys.readouterr().err
    (folder / "prior.npz").write_bytes(prior.read_bytes() + b"changed")
    assert main(["study", "status", str(folder)]) == 2
    assert "changed since session" in capsys.readouterr().err


def test_study_add_prints_the_page_with_its_token(tmp_path, prior, capsys):
    folder = tmp_path / "drivers"
    participant_study.create_study(folder, prior, "pk_pbo_checked", 0, {})
    assert main(["study", "add", str(folder), "--host", "127.0.0.1", "--port", "8123"]) == 0
    token = participant_study.study_tokens(folder)["P001"]
    assert f"page: http://127.0.0.1:8123/p/P001/?token={token} once `pkpbo serve" in capsys.readouterr().out
    assert main(["study", "add", str(folder)]) == 0
    assert f"page: /p/P002/?token={participant_study.study_tokens(folder)['P002']} on" in capsys.readouterr().out
    assert main(["study", "add", str(folder), "--host", "0.0.0.0"]) == 0  # beyond loopback: a QR code too
    printed = capsys.readouterr().out
    assert f"/p/P003/?token={participant_study.study_tokens(folder)['P003']}" in printed
    assert len(printed.splitlines()) > 10


def test_a_study_with_earlier_passengers_gives_each_new_one_the_answers_before(tmp_path, prior, capsys):
    folder = tmp_path / "drivers"
    assert main(["study", "new", str(folder), "--prior", str(prior), "--earlier-passengers"]) == 0
    config = participant_study.study_config(folder)
    assert config["earlier_passengers"] is True and config["method"] == "pk_pbo_population_handover"
    main(["study", "add", str(folder)])
    first = participant_study.passenger_files(folder)[0]
    with PreferenceSession.open(first) as session:
        assert session._loop.sources == {}  # nobody before the first
        pairs = []
        for winner in ("a", "b", "none"):
            pairs.append(session.ask())
            session.tell(winner)
    main(["study", "add", str(folder)])
    second = participant_study.passenger_files(folder)[1]
    with PreferenceSession.open(second) as session:  # stored in the session: reopening keeps them
        source = session._loop.sources["P001"]
        assert list(session._loop.sources) == ["P001"] and len(source.comparisons) == 2  # the tie left out
        np.testing.assert_allclose(source.datapoints[source.comparisons[0]].numpy(), np.stack(pairs[0]))
        np.testing.assert_allclose(source.datapoints[source.comparisons[1]].numpy(), np.stack(pairs[1][::-1]))
        first_pair = session.ask()  # the DM's best ride against P001's best one
        np.testing.assert_allclose(first_pair[1], session._loop._builder.source_best_rides()[0].numpy())
        session.tell("a")
        session.ask()
        assert list(session._loop.rank_weights) == ["prior", "P001", "answers"]
        weights = dict(session._loop.rank_weights)
    assert main(["study", "status", str(folder)]) == 0
    status = capsys.readouterr().out
    rows = {row["passenger"]: row for row in participant_study.overview_rows(folder)}
    assert rows["P002"]["weights"] == pytest.approx(weights)  # kept with the recommendation, read without a fit
    assert sum(weights.values()) == pytest.approx(1.0)
    assert f"P002: 1 answer(s), a pair pending, recommended theta {rounded(rows['P002'])}; weighs " in status
    assert participant_study.weights_text(weights, 1) in status
    assert "P001: 3 answer(s), no pair pending, recommended theta" in status
    with PreferenceSession.open(second) as session:  # past the handover: the default's model, no sources
        for winner in ("a", "b", "a", "b", "a"):
            session.tell(winner)
            session.ask()
    assert participant_study.overview_rows(folder)[1]["weights"] == {}
    assert main(["study", "status", str(folder)]) == 0
    assert "P002: 6 answer(s), a pair pending, recommended theta" in (status := capsys.readouterr().out)
    assert status.splitlines()[-1].endswith("; weighs no sources")


def rounded(row):
    return str([round(v, 3) for v in row["recommended"]])


def test_weights_text_names_whom_a_model_follows_largest_first():
    weights = {"prior": 0.25, "P001": 0.7, "P002": 0.001, "answers": 0.049}
    assert participant_study.weights_text(weights, 2) == "P001 0.70, DM 0.25, own answers 0.05"
    assert participant_study.weights_text({}, 6) == "no sources"  # e.g. handed over to the default
    assert participant_study.weights_text(weights, 0) == ""  # before the first answer: the DM's best ride
    assert participant_study.weights_text(None, 2) == ""  # not known: no recommendation kept


def test_a_study_without_earlier_passengers_shows_no_weights(tmp_path, prior, capsys):
    folder = tmp_path / "drivers"
    participant_study.create_study(folder, prior, "pk_pbo_checked", 0, {})
    participant_study.add_passenger(folder)
    answer(participant_study.passenger_files(folder)[0], "a")
    assert main(["study", "status", str(folder)]) == 0
    assert "weighs" not in capsys.readouterr().out
    assert participant_study.overview_rows(folder)[0]["weights"] == {}  # the default weighs no sources


def test_earlier_passengers_need_a_method_that_weighs_sources(tmp_path, prior):
    folder = tmp_path / "drivers"
    with pytest.raises(participant_study.StudyError, match="pk_pbo_checked does not weigh sources"):
        participant_study.create_study(folder, prior, "pk_pbo_checked", 0, {}, earlier_passengers=True)
    assert not folder.exists()

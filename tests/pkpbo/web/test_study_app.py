import json

import pytest

from pkpbo import participant_study
from tests.pkpbo.web.conftest import LOCAL, wait_for


@pytest.fixture
def served_study(study):
    r"""``(app, client, tokens)``: the study served in-process."""
    from starlette.testclient import TestClient

    from pkpbo.web.study_app import StudyApp

    app = StudyApp(study)
    with TestClient(app, base_url=LOCAL) as client:
        yield app, client, participant_study.study_tokens(study)
    app.close()


def bearer(token):
    return {"Authorization": f"Bearer {token}"}


def test_every_page_has_its_own_token_kept_private(study):
    tokens = participant_study.study_tokens(study)
    assert set(tokens) == {"engineer", "P001", "P002"} and len(set(tokens.values())) == 3
    assert (study / "tokens.json").stat().st_mode & 0o777 == 0o600
    assert participant_study.study_tokens(study) == tokens  # kept, not made anew
    assert participant_study.passenger_page(study, "P002") == f"/p/P002/?token={tokens['P002']}"


def test_a_passengers_token_opens_their_pages_only(served_study):
    app, client, tokens = served_study
    for path in ("/p/P002/api/state", "/p/P002/api/history", "/p/P002/engineer", "/p/P002/api/export"):
        assert client.get(path, headers=bearer(tokens["P001"])).status_code == 401
    refused = client.post("/p/P002/api/answer", json={"pair_id": 1, "winner": "a"}, headers=bearer(tokens["P001"]))
    assert refused.status_code == 401
    assert client.get("/api/study", headers=bearer(tokens["P001"])).status_code == 401  # nor the overview
    assert client.get("/p/P001/api/state", headers=bearer(tokens["engineer"])).status_code == 401
    assert client.get("/p/P001/api/state").status_code == 401  # no token at all
    assert "P002" not in app.passengers.owners  # a refused request opens no session
    assert client.get("/p/P001/api/state", headers=bearer(tokens["P001"])).status_code == 200
    assert set(app.passengers.owners) == {"P001"}


def test_a_passenger_answers_through_the_study_server_and_the_file_keeps_it(served_study, study):
    app, client, tokens = served_study
    own = bearer(tokens["P002"])
    pair = wait_for(lambda: client.get("/p/P002/api/state", headers=own).json()["pending"])
    reply = client.post("/p/P002/api/answer", json={"pair_id": pair["pair_id"], "winner": "b"}, headers=own)
    assert reply.status_code == 200
    rows = {row["passenger"]: row for row in participant_study.overview_rows(study)}
    assert rows["P002"]["answers"] == 1 and rows["P001"]["answers"] == 0


def test_the_overview_lists_every_passenger_with_their_links(served_study):
    _, client, tokens = served_study
    reply = client.get("/api/study", headers=bearer(tokens["engineer"]))
    assert reply.status_code == 200
    passengers = reply.json()["passengers"]
    assert [p["passenger"] for p in passengers] == ["P001", "P002"]
    assert passengers[1]["page"] == f"/p/P002/?token={tokens['P002']}"
    assert all(p["answers"] == 0 and p["recommended"] is None for p in passengers)
    assert reply.json()["earlier_passengers"] is False  # the page shows no "weighs" column
    page = client.get("/", headers=bearer(tokens["engineer"]))
    assert page.status_code == 200 and 'src="study.js"' in page.text
    assert "content-security-policy" in page.headers


def test_the_overview_plots_the_recommendations_for_the_engineer_only(served_study):
    _, client, tokens = served_study
    reply = client.get("/plots/recommendations.svg", headers=bearer(tokens["engineer"]))
    assert reply.status_code == 200 and reply.headers["content-type"].startswith("image/svg+xml")
    assert "no recommendation yet" in reply.text  # nobody has answered
    assert client.get("/plots/recommendations.svg", headers=bearer(tokens["P001"])).status_code == 401
    page = client.get("/", headers=bearer(tokens["engineer"]))
    assert 'id="recommendations"' in page.text


def test_the_link_sets_a_cookie_for_that_passengers_path_only(served_study):
    _, client, tokens = served_study
    opened = client.get(f"/p/P001/?token={tokens['P001']}", follow_redirects=False)
    assert opened.status_code == 303 and opened.headers["location"] == "/p/P001/"
    cookie = opened.headers["set-cookie"]
    assert "Path=/p/P001/" in cookie and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    moved = client.get(f"/p/P001?token={tokens['P001']}", follow_redirects=False)
    assert moved.status_code == 308 and moved.headers["location"] == f"/p/P001/?token={tokens['P001']}"


def test_an_unknown_passenger_and_another_host_are_refused(served_study):
    _, client, tokens = served_study
    assert client.get("/p/P009/api/state", headers=bearer(tokens["engineer"])).status_code == 404
    rebound = client.get("/api/study", headers={**bearer(tokens["engineer"]), "Host": "evil.example"})
    assert rebound.status_code == 421


def test_a_passenger_added_while_serving_is_served(served_study, study):
    _, client, _ = served_study
    passenger, _ = participant_study.add_passenger(study)
    token = json.loads((study / "tokens.json").read_text())[passenger]  # made by study add
    assert client.get(f"/p/{passenger}/api/state", headers=bearer(token)).status_code == 200


def test_the_passengers_share_the_compute_slots(study):
    import threading
    import time

    from pkpbo.rides import session_planner
    from pkpbo.web.compute_slots import ComputeSlots
    from pkpbo.web.owner import SessionOwner

    lock, running, most = threading.Lock(), [0], [0]

    def watched_planner(session):
        track, planner = session_planner(session)
        solve = planner.solve

        def counted(theta, **kw):
            with lock:
                running[0] += 1
                most[0] = max(most[0], running[0])
            try:
                time.sleep(0.05)  # long enough for two owners' plans to overlap without the slot
                return solve(theta, **kw)
            finally:
                with lock:
                    running[0] -= 1

        planner.solve = counted
        return track, planner

    slot = ComputeSlots(1)
    owners = [
        SessionOwner(path, planner_factory=watched_planner, compute_slots=slot)
        for path in participant_study.passenger_files(study)
    ]
    try:
        wait_for(lambda: all(owner.state()["pending"] for owner in owners))
        wait_for(lambda: running[0] == 0 and most[0] > 0)
    finally:
        for owner in owners:
            owner.close()
    assert most[0] == 1


def test_a_name_the_server_answers_to_reaches_the_passengers_pages_too(study):
    from starlette.testclient import TestClient

    from pkpbo.web.study_app import StudyApp

    app = StudyApp(study, allowed_hosts=["127.0.0.1", "studyhost"])
    tokens = participant_study.study_tokens(study)
    try:
        with TestClient(app, base_url="http://studyhost:8000") as client:
            assert client.get("/p/P001/api/state", headers=bearer(tokens["P001"])).status_code == 200
            assert client.get("/api/study", headers=bearer(tokens["engineer"])).status_code == 200
    finally:
        app.close()


def test_a_path_is_no_passenger_id(served_study):
    _, client, tokens = served_study
    for name in ("..", "engineer", "P001.pkpbo", "p001"):
        assert client.get(f"/p/{name}/api/state", headers=bearer(tokens["engineer"])).status_code == 404


def test_a_session_served_elsewhere_answers_503_and_the_server_goes_on(served_study, study):
    from pkpbo.web.owner import SessionOwner

    _, client, tokens = served_study
    elsewhere = SessionOwner(study / "passengers" / "P002.pkpbo", precompute=False)  # holds the file's lock
    try:
        refused = client.get("/p/P002/api/state", headers=bearer(tokens["P002"]))
        assert refused.status_code == 503 and "cannot be opened" in refused.text
        assert client.get("/p/P001/api/state", headers=bearer(tokens["P001"])).status_code == 200
    finally:
        elsewhere.close()
    assert client.get("/p/P002/api/state", headers=bearer(tokens["P002"])).status_code == 200  # opened now


def test_the_overview_shows_whom_each_passengers_model_weighs_in_a_study_with_earlier_passengers(population_study):
    from starlette.testclient import TestClient

    from pkpbo.web.study_app import StudyApp

    folder, weights = population_study
    app = StudyApp(folder)
    try:
        with TestClient(app, base_url=LOCAL) as client:
            engineer = bearer(participant_study.study_tokens(folder)["engineer"])
            reply = client.get("/api/study", headers=engineer).json()
    finally:
        app.close()
    assert reply["earlier_passengers"] is True
    first, second = reply["passengers"]
    assert first["weights"] == weights and set(weights) == {"prior", "answers"}  # nobody before P001
    assert first["weighs"] == participant_study.weights_text(weights, 2) and "DM" in first["weighs"]
    assert second["weighs"] == ""  # before their first answer

import json
import sqlite3

import pytest

from botorch_pkpbo.session.store import (
    SCHEMA_VERSION,
    UPGRADES,
    SessionStore,
    StoreBusyError,
    StoreError,
)

CONFIG = {"settings": {"bounds": [[0.0], [1.0]], "seed": 3}, "prior_file": None}


@pytest.fixture
def store(tmp_path):
    store = SessionStore.create(tmp_path / "s.pkpbo", CONFIG)
    yield store
    store.close()


def read_only(store: SessionStore) -> None:
    r"""Swap the store's connection for a read-only one (permissions do not stop root)."""
    store.db.close()
    store.db = sqlite3.connect(f"file:{store.path}?mode=ro", uri=True, isolation_level=None)


def test_create_then_open_gives_the_config_and_the_schema(tmp_path, store):
    reopened, config = SessionStore.open(store.path, "0.0")
    assert config == CONFIG
    assert dict(reopened.db.execute("SELECT key, value FROM meta").fetchall())["schema_version"] == str(SCHEMA_VERSION)
    reopened.close()


def test_create_never_overwrites_and_needs_the_folder(tmp_path, store):
    with pytest.raises(StoreError, match="already exists"):
        SessionStore.create(store.path, CONFIG)
    with pytest.raises(StoreError, match="does not exist"):
        SessionStore.create(tmp_path / "missing" / "s.pkpbo", CONFIG)
    assert not list(tmp_path.glob(".*creating"))  # no half-made file left behind


def test_a_pair_is_pending_answered_and_undone_with_nothing_deleted(store):
    first = store.insert_pending([0.1], [0.2], store.answer_basis())
    assert first is not None and store.answer_counts() == (0, None)
    assert store.insert_pending([0.3], [0.4], store.answer_basis()) is None  # one pending pair at a time
    assert store.answer(first, "b") and not store.answer(first, "a")  # a second answer is refused
    assert store.active_rows(answered=True) == [(first, [0.1], [0.2], "b")]
    assert store.answer_counts() == (1, first)
    assert store.undo_last(query_id=first + 1) is False  # not the last answer's row
    assert store.undo_last(query_id=first)
    assert store.active_rows() == [] and len(store.all_rows()) == 1 and store.all_rows()[0][-1] is True


def test_a_pair_from_stale_answers_is_not_inserted(store):
    basis = store.answer_basis()
    store.insert_answered([0.5], [0.6], "a")
    assert store.insert_pending([0.1], [0.2], basis) is None
    assert store.insert_pending([0.1], [0.2], store.answer_basis()) is not None


def test_a_failing_transaction_writes_nothing(store):
    with pytest.raises(RuntimeError):
        with store.transaction() as db:
            db.execute("INSERT INTO queries (asked_at, theta_a, theta_b) VALUES ('t', '[0]', '[1]')")
            raise RuntimeError("the caller failed half-way")
    assert store.all_rows() == [] and not store.db.in_transaction


def test_a_read_only_file_is_named_and_keeps_what_was_recorded(store):
    store.insert_answered([0.1], [0.2], "a")
    read_only(store)
    with pytest.raises(StoreError, match="read-only"):
        store.insert_answered([0.3], [0.4], "b")
    assert store.answer_counts()[0] == 1 and not store.db.in_transaction


def test_a_full_disk_is_named_and_keeps_what_was_recorded(store):
    pages = store.db.execute("PRAGMA page_count").fetchone()[0]
    store.db.execute(f"PRAGMA max_page_count = {pages}")  # what a full disk does to SQLite
    with pytest.raises(StoreError, match="disk is full"):
        for i in range(2000):
            store.insert_answered([float(i)] * 50, [float(-i)] * 50, "a")
    recorded = store.answer_counts()[0]
    assert recorded >= 1 and not store.db.in_transaction


def test_a_held_lock_is_a_busy_error(store):
    other = SessionStore.attach(store.path)
    other.db.execute("PRAGMA busy_timeout = 0")
    store.db.execute("BEGIN IMMEDIATE")
    try:
        with pytest.raises(StoreBusyError, match="busy"):
            other.insert_answered([0.1], [0.2], "a")
    finally:
        store.db.execute("ROLLBACK")
        other.close()


def test_an_older_schema_is_upgraded_in_place(tmp_path):
    store = SessionStore.create(tmp_path / "v1.pkpbo", {"bounds": [[0.0], [1.0]], "seed": 2, "prior_file": None})
    with store.transaction() as db:
        db.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    store.close()
    reopened, config = SessionStore.open(tmp_path / "v1.pkpbo", "0.0")
    assert config == {"settings": {"bounds": [[0.0], [1.0]], "seed": 2}, "prior_file": None}
    assert set(UPGRADES) == set(range(1, SCHEMA_VERSION))
    reopened.close()
    again, _ = SessionStore.open(tmp_path / "v1.pkpbo", "0.0")
    version = dict(again.db.execute("SELECT key, value FROM meta").fetchall())["schema_version"]
    assert version == str(SCHEMA_VERSION)  # stored upgraded
    again.close()


def test_a_newer_schema_and_other_files_are_refused(tmp_path, store):
    with store.transaction() as db:
        db.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION + 1),))
    with pytest.raises(StoreError, match="Upgrade botorch-pkpbo"):
        SessionStore.open(store.path, "9.9")
    text = tmp_path / "notes.pkpbo"
    text.write_text(json.dumps(CONFIG))
    with pytest.raises(StoreError, match="not SQLite"):
        SessionStore.open(text, "0.0")

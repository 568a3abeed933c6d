"""The store on both of its databases — the embedded SQLite file and a real PostgreSQL (the
machine's own at 127.0.0.1:5432, database `test`, in a schema of its own per test) — keeps the
same contract: jobs, their claims (one winner however many race), owners that die and whose
jobs another adopts, batches and tokens."""

import threading
import time

import numpy as np
import pytest

from service.runtime import tokens
from service.runtime.storage import Store
from service.toolpath.model import Toolpath
from tests.helpers.postgres import postgres_url


def toolpath() -> Toolpath:
    pts = np.array([[0.0, 0, 0], [1, 0, 0]])
    return Toolpath(pts, np.zeros(2, bool), np.full(2, 100.0), np.arange(1, 3), np.zeros(2, bool), reference="tip")


@pytest.fixture(params=["sqlite", "postgres"])
def store(request, tmp_path):
    if request.param == "sqlite":
        yield Store(tmp_path)
        return
    with postgres_url(request.getfixturevalue("postgres")) as url:
        yield Store(tmp_path, url)


def new_job(store: Store, tenant: str = "t", owner: str = "") -> str:
    return store.create({"check": {}}, "a.nc", b"G0 X0", toolpath(), tenant, owner)


def test_jobs_claims_and_their_ends(store):
    rid = new_job(store)
    rec = store.get(rid)
    assert rec.status == "queued" and rec.tenant == "t" and rec.filename == "a.nc"
    assert store.claim(rid) and not store.claim(rid)  # one run
    assert store.update(rid, progress=0.5, stage="projection")
    assert store.update(rid, status="done", progress=1.0, stage="done", verdict="certified", summary={"x": 1})
    assert not store.update(rid, status="failed")  # a terminal state is final
    rec = store.get(rid)
    assert (rec.status, rec.verdict, rec.summary) == ("done", "certified", {"x": 1})
    assert store.statuses([rid, "0" * 32]) == {rid: "done"}
    assert store.usage("t")[0] > 0 and store.usage("t")[1] == 0
    assert store.get(rid, "other") is None and store.list(tenant="t")[1] == 1
    assert [r.id for r in store.changed_since(0)] == [rid]
    other = new_job(store)
    assert store.cancel(other) and store.get(other).status == "cancelled"
    store.delete(rid)
    assert store.get(rid) is None
    store.probe()


def test_racing_claims_have_one_winner_each(store):
    ids = [new_job(store) for _ in range(30)]
    wins: list[str] = []
    lock = threading.Lock()

    def race():
        for rid in ids:
            if store.claim(rid):
                with lock:
                    wins.append(rid)

    threads = [threading.Thread(target=race) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(wins) == sorted(ids)  # each once, none twice


def test_a_dead_dispatchers_jobs_are_adopted_by_one_other(store):
    store.beat("a")
    store.beat("b")
    queued = [new_job(store, owner="a") for _ in range(3)]
    running = new_job(store, owner="a")
    assert store.claim(running)
    mine = new_job(store, owner="b")
    assert store.adopt("b") == [] and store.adopt("c") == []  # a is alive: nothing to take
    with store.connect() as db:  # a falls silent
        db.execute("UPDATE dispatchers SET seen = ? WHERE id = 'a'", (time.time() - 120,))
    got = store.adopt("b")
    assert [rid for rid, _ in got] == queued and all(t == "t" for _, t in got)
    assert store.adopt("c") == []  # adopted once
    assert store.get(running).status == "failed" and "stopped" in store.get(running).error["detail"]
    assert store.get(mine).status == "queued" and store.get(queued[0]).status == "queued"
    store.leave("b")  # b leaves: its jobs are c's at once
    assert sorted(r for r, _ in store.adopt("c")) == sorted([*queued, mine])


def test_batches_and_tokens(store):
    rid = new_job(store)
    bid = store.create_batch("ci", {"parameters": {"grid_step": 1}}, [{"name": "a.nc", "report": rid}], "t")
    assert store.get_batch(bid, "t")["items"] == [{"name": "a.nc", "report": rid}]
    assert store.list_batches(tenant="t")[1] == 1 and store.get_batch(bid, "u") is None
    assert store.expired_batches(time.time() + 1) == [bid]
    store.delete_batch(bid)
    assert store.get_batch(bid) is None
    token, secret = tokens.create_token(store, "ci", "t", ["read"])
    assert tokens.token_of(store, secret).tenant == "t" and tokens.closed(store)
    assert tokens.revoke_token(store, token.id) and tokens.token_of(store, secret) is None

"""The SQLite journal: at most once per job id, across reopen (restart), sequence numbers."""

from fsg_executor.journal import Journal


def test_accept_once_and_survive_reopen(tmp_path):
    path = tmp_path / "j.sqlite"
    j = Journal(path, "e1")
    assert j.accept("a") is True
    assert j.accept("a") is False
    assert [j.next_seq("a") for _ in range(3)] == [0, 1, 2]
    assert j.reject("b", "queue full") is True
    assert j.reject("b", "again") is False and j.accept("b") is False
    j.close()

    j = Journal(path, "e1")  # a restart
    assert [r.job_id for r in j.unfinished()] == ["a"]
    assert j.accept("a") is False
    assert j.next_seq("a") == 3  # the sequence continues
    assert j.finish("a", "failed", "interrupted") is True
    assert j.finish("a", "succeeded") is False  # exactly one final state
    rec = j.get("a")
    assert rec.finished and rec.state == "failed" and rec.reason == "interrupted"
    assert j.get("b").reason == "queue full" and j.unfinished() == []
    j.set_last_event("a", '{"x": 1}')
    assert j.last_event("a") == '{"x": 1}' and j.last_event("zzz") is None
    j.close()

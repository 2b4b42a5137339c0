"""SQLite journal of the job ids an executor has seen: at-most-once execution across duplicate
deliveries and restarts.

A job id is inserted once (accepted, or rejected with its final state); a second delivery finds
the row and is ignored. A job accepted but not finished when the executor starts again was
interrupted (crash, SIGKILL, power loss): `recover()` marks it failed "interrupted" and it is
never executed. The journal also holds each job's last status sequence number, so events after
a restart continue the job's sequence.

Durability: WAL with `synchronous=FULL`, so a write that returned is on disk before the call
returns (it survives SIGKILL and, as far as the disk honours fsync, power loss): a job accepted
before a power cut is never run twice. Finished jobs older than the retention period are pruned
(`prune`, at the executor's start-up); a duplicate of a pruned job id would be taken as new, so
the retention must be longer than any plan's life (plans older than `stale_plan_s` are refused).
"""

from __future__ import annotations

import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    job_id TEXT PRIMARY KEY,
    state TEXT NOT NULL,
    reason TEXT,
    accepted_at REAL NOT NULL,
    finished_at REAL,
    last_seq INTEGER NOT NULL DEFAULT -1,
    executor_id TEXT,
    plan TEXT,
    last_event TEXT
)
"""


@dataclass(frozen=True)
class JobRecord:
    job_id: str
    state: str
    reason: str | None
    accepted_at: float
    finished_at: float | None
    last_seq: int

    @property
    def finished(self) -> bool:
        return self.finished_at is not None


class Journal:
    """Thread-safe; every write is committed and synced (synchronous=FULL) before the call returns."""

    def __init__(self, path: str | Path, executor_id: str | None = None):
        self.path = Path(path)
        if str(path) != ":memory:":
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self.executor_id = executor_id
        self._lock = threading.Lock()
        self._db = sqlite3.connect(str(path), check_same_thread=False, isolation_level=None, timeout=10)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute(_SCHEMA)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def accept(self, job_id: str, plan_json: str | None = None, state: str = "accepted") -> bool:
        """Insert a new job; False when the id was seen before (never execute it again)."""
        with self._lock:
            cur = self._db.execute(
                "INSERT OR IGNORE INTO jobs (job_id, state, accepted_at, executor_id, plan) VALUES (?, ?, ?, ?, ?)",
                (job_id, state, time.time(), self.executor_id, plan_json))
            return cur.rowcount == 1

    def reject(self, job_id: str, reason: str, plan_json: str | None = None) -> bool:
        """Record a job that is final without running (invalid, queue full); False if seen before."""
        with self._lock:
            now = time.time()
            cur = self._db.execute(
                "INSERT OR IGNORE INTO jobs (job_id, state, reason, accepted_at, finished_at, executor_id, plan)"
                " VALUES (?, 'failed', ?, ?, ?, ?, ?)", (job_id, reason, now, now, self.executor_id, plan_json))
            return cur.rowcount == 1

    def next_seq(self, job_id: str) -> int:
        """Allocate the job's next status sequence number (0 for the first event)."""
        with self._lock:
            row = self._db.execute("UPDATE jobs SET last_seq = last_seq + 1 WHERE job_id = ? RETURNING last_seq",
                                   (job_id,)).fetchone()
            if row is None:
                raise KeyError(f"job {job_id} is not in the journal")
            return int(row[0])

    def set_state(self, job_id: str, state: str) -> None:
        with self._lock:
            self._db.execute("UPDATE jobs SET state = ? WHERE job_id = ? AND finished_at IS NULL", (state, job_id))

    def finish(self, job_id: str, state: str, reason: str | None = None) -> bool:
        """Mark the job final; False when it was already final."""
        with self._lock:
            cur = self._db.execute("UPDATE jobs SET state = ?, reason = ?, finished_at = ? "
                                   "WHERE job_id = ? AND finished_at IS NULL", (state, reason, time.time(), job_id))
            return cur.rowcount == 1

    def set_last_event(self, job_id: str, event_json: str) -> None:
        with self._lock:
            self._db.execute("UPDATE jobs SET last_event = ? WHERE job_id = ?", (event_json, job_id))

    def last_event(self, job_id: str) -> str | None:
        """The latest StatusEvent JSON published for the job, or None."""
        with self._lock:
            row = self._db.execute("SELECT last_event FROM jobs WHERE job_id = ?", (job_id,)).fetchone()
        return row[0] if row else None

    def get(self, job_id: str) -> JobRecord | None:
        with self._lock:
            row = self._db.execute("SELECT job_id, state, reason, accepted_at, finished_at, last_seq FROM jobs "
                                   "WHERE job_id = ?", (job_id,)).fetchone()
        return JobRecord(*row) if row else None

    def unfinished(self) -> list[JobRecord]:
        with self._lock:
            rows = self._db.execute("SELECT job_id, state, reason, accepted_at, finished_at, last_seq FROM jobs "
                                    "WHERE finished_at IS NULL ORDER BY accepted_at").fetchall()
        return [JobRecord(*r) for r in rows]

    def prune(self, older_than_s: float, keep_max: int = 100_000, now: float | None = None) -> int:
        """Delete finished jobs that finished more than `older_than_s` s ago, and the oldest finished
        ones beyond `keep_max` rows; unfinished jobs always stay. Returns the rows deleted."""
        cutoff = (time.time() if now is None else now) - older_than_s
        with self._lock:
            n = self._db.execute("DELETE FROM jobs WHERE finished_at IS NOT NULL AND finished_at < ?",
                                 (cutoff,)).rowcount
            n += self._db.execute(
                "DELETE FROM jobs WHERE job_id IN (SELECT job_id FROM jobs WHERE finished_at IS NOT NULL "
                "ORDER BY finished_at DESC LIMIT -1 OFFSET ?)", (keep_max,)).rowcount
        return n

    def count(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM jobs").fetchone()[0])

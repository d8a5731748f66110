"""StudyLock: mutual exclusion across processes, expiry of a dead holder's lock; storage URL checks."""

from __future__ import annotations

import multiprocessing as mp
import time
from pathlib import Path

import pytest

from superad.sweeps.storage import StudyLock, default_storage_url, make_storage


def _count_under_lock(url: str, counter: str, rounds: int) -> None:
    lock = StudyLock(url, "counter", poll=0.005)
    for _ in range(rounds):
        with lock:
            # Read, pause, write: without mutual exclusion the two processes lose updates.
            value = int(Path(counter).read_text())
            time.sleep(0.002)
            Path(counter).write_text(str(value + 1))
    lock.dispose()


def test_lock_excludes_other_processes(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'locks.db'}"
    counter = tmp_path / "counter.txt"
    counter.write_text("0")
    StudyLock(url, "counter").dispose()  # create the table before the race
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_count_under_lock, args=(url, str(counter), 40)) for _ in range(2)]
    for proc in procs:
        proc.start()
    for proc in procs:
        proc.join(timeout=120)
    assert [p.exitcode for p in procs] == [0, 0]
    assert int(counter.read_text()) == 80


def test_lock_of_a_dead_holder_expires(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'locks.db'}"
    dead, alive = StudyLock(url, "s", ttl=0.5), StudyLock(url, "s", ttl=0.5)
    assert dead.try_acquire()
    assert not alive.try_acquire()
    assert alive.holder_of() == dead.holder
    alive.release()  # not the holder: must not free someone else's lock
    assert alive.holder_of() == dead.holder
    time.sleep(0.6)
    assert alive.try_acquire()
    assert alive.holder_of() == alive.holder
    dead.release()  # the old holder lost it; its release must not free the new holder's lock
    assert alive.holder_of() == alive.holder
    alive.release()
    assert alive.holder_of() is None


def test_locks_of_different_studies_are_independent(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'locks.db'}"
    a, b = StudyLock(url, "a"), StudyLock(url, "b")
    assert a.try_acquire() and b.try_acquire()


def test_default_storage_is_absolute_sqlite_under_runs(tmp_path: Path) -> None:
    assert default_storage_url() == f"sqlite:///{(tmp_path / 'runs' / 'optuna.db').resolve()}"


@pytest.mark.parametrize(
    ("url", "interval", "grace", "match"),
    [
        ("not a url", 10, 40, "not an SQLAlchemy URL"),
        ("sqlite://", 10, 40, "in-memory"),
        ("sqlite:///x.db", 10, 10, "heartbeat_interval < grace_period"),
        ("sqlite:///x.db", 0, 10, "heartbeat_interval < grace_period"),
    ],
)
def test_bad_storage_settings_are_refused(url: str, interval: int, grace: int, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_storage(url, heartbeat_interval=interval, grace_period=grace)


def test_missing_driver_is_named_and_the_password_hidden() -> None:
    with pytest.raises(ValueError, match="driver is not installed") as info:
        make_storage("postgresql://user:secret@db-host/superad", heartbeat_interval=10, grace_period=40)
    assert "secret" not in str(info.value) and "user:***@db-host" in str(info.value)

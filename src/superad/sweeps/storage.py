"""Where studies live (an Optuna RDB storage) and the database mutex that serialises trial claims.

Optuna's RDB storage claims queued trials with ``SELECT ... FOR UPDATE``, which SQLite ignores: two
workers can read the same WAITING trial and both run it (and ``GridSampler`` alone duplicates cells the
same way). ``StudyLock`` is a row in our own table next to Optuna's: taking it is one atomic ``INSERT``
(or a conditional ``UPDATE`` of an expired row), which every SQL database serialises, so on SQLite,
PostgreSQL or MySQL alike at most one worker at a time looks at the queue and claims a trial.
"""

from __future__ import annotations

import os
import random
import socket
import time
import uuid
import warnings
from pathlib import Path
from types import TracebackType

import optuna
import sqlalchemy as sa
from sqlalchemy.engine import make_url

from superad.paths import runs_dir

#: Table holding one row per held study lock (created on first use, beside Optuna's tables).
LOCK_TABLE = "superad_sweep_locks"


def default_storage_url() -> str:
    """``sqlite:///<runs>/optuna.db`` (``$SUPERAD_RUNS_DIR`` or ``<repo>/runs``), as an absolute path."""
    return f"sqlite:///{runs_dir().resolve() / 'optuna.db'}"


def safe_url(url: str) -> str:
    """A storage URL with any password masked (it goes into tags, logs and error messages)."""
    try:
        return make_url(url).render_as_string(hide_password=True)
    except sa.exc.ArgumentError:
        return "<unparsable storage URL>"


def _driver_missing(url: str, err: ImportError) -> ValueError:
    return ValueError(
        f"storage URL {safe_url(url)}: its database driver is not installed ({err}); "
        "for PostgreSQL: pip install psycopg2-binary"
    )


def _engine_kwargs(url: str) -> dict[str, object]:
    try:
        parsed = make_url(url)
    except sa.exc.ArgumentError as err:
        raise ValueError(
            f"storage URL {url!r} is not an SQLAlchemy URL (e.g. sqlite:///runs/optuna.db)"
        ) from err
    if parsed.get_backend_name() == "sqlite":
        if parsed.database in (None, "", ":memory:"):
            raise ValueError(f"storage URL {url!r}: workers need a file database, not an in-memory one")
        Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        # Writers queue on SQLite's file lock; wait for it instead of failing with "database is locked".
        return {"connect_args": {"timeout": 120}}
    return {"pool_pre_ping": True}


def make_storage(url: str, *, heartbeat_interval: int, grace_period: int) -> optuna.storages.RDBStorage:
    """An Optuna RDB storage with heartbeats: a trial whose worker stops beating for ``grace_period``
    seconds is stale and gets failed (and re-queued by the scheduler)."""
    if heartbeat_interval <= 0 or grace_period <= heartbeat_interval:
        raise ValueError(
            f"need 0 < heartbeat_interval < grace_period, got {heartbeat_interval} and {grace_period} seconds"
        )
    with warnings.catch_warnings():
        # heartbeat_interval is flagged experimental in Optuna 5; it is the documented liveness mechanism.
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        try:
            return optuna.storages.RDBStorage(
                url,
                engine_kwargs=_engine_kwargs(url),
                heartbeat_interval=heartbeat_interval,
                grace_period=grace_period,
            )
        except ImportError as err:
            raise _driver_missing(url, err) from err


def prepare_dashboard(url: str) -> str:
    """Create the Optuna schema of ``url`` when it has none (optuna-dashboard on an empty file dies with
    ``no such table: version_info``); returns one line saying which studies it holds."""
    try:
        storage = optuna.storages.RDBStorage(url, engine_kwargs=_engine_kwargs(url))
    except ImportError as err:
        raise _driver_missing(url, err) from err
    names = [s.study_name for s in storage.get_all_studies()]
    if not names:
        return f"{safe_url(url)}: no study yet (run `make ablation-unc` or `superad sweep ...` first)"
    return f"{safe_url(url)}: {len(names)} studies ({', '.join(sorted(names))})"


def main(argv: list[str] | None = None) -> int:
    """``python -m superad.sweeps.storage URL``: prepare a storage for ``make dashboard``."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m superad.sweeps.storage STORAGE_URL", file=sys.stderr)
        return 2
    print(prepare_dashboard(args[0]))
    return 0


def worker_identity() -> str:
    """``host:pid:random`` naming one worker process (trial user attr and lock holder)."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class LockTimeout(RuntimeError):
    """The study lock was not free within the wait limit."""


class StudyLock:
    """A mutex per study name, held in the storage database (usable from many processes and machines).

    The holder writes an expiry time; a holder that died leaves a row that another worker may take over
    once it has expired, so the lock can never stay stuck. Critical sections are short (a few storage
    calls), far below ``ttl``. Expiry uses the workers' clocks, so machines must keep them in sync (NTP).
    """

    def __init__(self, url: str, name: str, *, ttl: float = 120.0, poll: float = 0.05) -> None:
        self.url = url
        """SQLAlchemy URL of the database holding the lock table (the Optuna storage's)."""
        self.name = name
        """Lock name: the Optuna study name."""
        self.ttl = ttl
        """Seconds after which a held lock counts as abandoned."""
        self.poll = poll
        """Base seconds between attempts while another worker holds the lock (randomised x1-2)."""
        self.holder = worker_identity()
        """This process's holder token."""
        try:
            self._engine = sa.create_engine(url, **_engine_kwargs(url))
        except ImportError as err:
            raise _driver_missing(url, err) from err
        self._table = sa.Table(
            LOCK_TABLE,
            sa.MetaData(),
            sa.Column("name", sa.String(512), primary_key=True),
            sa.Column("holder", sa.String(256), nullable=False),
            sa.Column("expires_at", sa.Float, nullable=False),
        )
        self._create_table()
        self._depth = 0

    def _create_table(self) -> None:
        try:
            self._table.metadata.create_all(self._engine, checkfirst=True)
        except sa.exc.OperationalError:
            # Another process created it between the check and the create.
            if not sa.inspect(self._engine).has_table(LOCK_TABLE):
                raise

    def try_acquire(self) -> bool:
        """Take the lock if it is free or expired; True when this process now holds it."""
        now = time.time()
        try:
            with self._engine.begin() as conn:
                conn.execute(
                    sa.insert(self._table).values(
                        name=self.name, holder=self.holder, expires_at=now + self.ttl
                    )
                )
            return True
        except sa.exc.IntegrityError:
            pass
        t = self._table
        with self._engine.begin() as conn:
            taken = conn.execute(
                sa.update(t)
                .where(t.c.name == self.name, t.c.expires_at < now)
                .values(holder=self.holder, expires_at=now + self.ttl)
            )
        return taken.rowcount == 1

    def acquire(self, timeout: float = 600.0) -> None:
        """Wait until the lock is ours; ``LockTimeout`` after ``timeout`` seconds."""
        if self._depth:
            self._depth += 1
            return
        deadline = time.monotonic() + timeout
        while not self.try_acquire():
            if time.monotonic() > deadline:
                raise LockTimeout(
                    f"study lock {self.name!r} in {safe_url(self.url)} still held after {timeout:.0f} s "
                    f"by {self.holder_of()}"
                )
            time.sleep(self.poll * (1.0 + random.random()))
        self._depth = 1

    def release(self) -> None:
        """Give the lock back (only if this process still holds it)."""
        if self._depth > 1:
            self._depth -= 1
            return
        self._depth = 0
        t = self._table
        with self._engine.begin() as conn:
            conn.execute(sa.delete(t).where(t.c.name == self.name, t.c.holder == self.holder))

    def holder_of(self) -> str | None:
        """Who holds the lock now (None when free); for diagnostics and tests."""
        t = self._table
        with self._engine.connect() as conn:
            return conn.execute(sa.select(t.c.holder).where(t.c.name == self.name)).scalar_one_or_none()

    def __enter__(self) -> StudyLock:
        self.acquire()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.release()

    def dispose(self) -> None:
        """Close the lock's database connections."""
        self._engine.dispose()


if __name__ == "__main__":  # pragma: no cover - `make dashboard`
    raise SystemExit(main())

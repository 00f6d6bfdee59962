"""A persistent store of built cost models C*(T) (thesis 4.3.3), in one SQLite file.

Building the cost model of a robot-task pair takes four trajectory optimizations; the
cache keeps the result so that a restart, or another process on the same machine, does
not repeat them. The caller computes the key (from the robot model hash, the task hash,
the objective and the solver settings); the cache only stores and returns.

Several processes may share the file:

* ``journal_mode=WAL``: readers never block the writer and the writer never blocks
  readers; a transaction is either in the log with its commit frame or it is not there.
* ``synchronous=FULL``: the log is fsynced at every commit. ``NORMAL`` would already keep
  the file consistent and keep every commit across a killed *process*; ``FULL`` also keeps
  the last commits across a power cut or OS crash. A model costs minutes of optimization
  and is written once, so one fsync per write is a cheap price for never losing it.
* A busy timeout of :data:`BUSY_TIMEOUT_S`: a writer waits for another instead of failing.
* Every write is one ``BEGIN IMMEDIATE … COMMIT`` transaction, so a process killed in the
  middle of :meth:`CostModelCache.put` leaves the whole model or nothing. ``IMMEDIATE``
  takes the write lock up front, where the busy timeout applies (a deferred transaction
  that turns into a write can fail with ``SQLITE_BUSY`` without waiting).

The file is marked as ours by ``PRAGMA application_id`` = :data:`APPLICATION_ID` and its
schema by ``PRAGMA user_version`` = :data:`SCHEMA_VERSION`. A file that is not an SQLite
database, belongs to another application or has a newer schema is refused with a
:class:`CacheError` and left as it was; only a missing file, an empty (0-byte) file or an
SQLite database with no tables and no application id is initialized. A file of schema 1
(one task id per model) is brought to schema 2 (the table of task ids) in one
transaction when it is opened.
"""
from __future__ import annotations

import contextlib
import json
import logging
import os
import sqlite3
import threading
import time
from pathlib import Path
from typing import Mapping

from energy_planner.errors import ConfigError, InvalidRequestError
from energy_planner.scheduling.cost_model import CostModel

logger = logging.getLogger(__name__)

APPLICATION_ID = 0x4550434D     # b'EPCM': energy_planner cost models
SCHEMA_VERSION = 2
BUSY_TIMEOUT_S = 10.0
TABLE = 'cost_models'
TASKS = 'task_ids'

_SCHEMA = f"""
CREATE TABLE {TABLE} (
    key TEXT PRIMARY KEY NOT NULL,
    model TEXT NOT NULL,                -- JSON of CostModel.to_dict()
    metadata TEXT NOT NULL,             -- JSON object given to put()
    task_id TEXT,                       -- metadata['task_id']
    revision INTEGER NOT NULL,          -- increases with every put
    stored_at_unix_s REAL NOT NULL
);
CREATE INDEX {TABLE}_by_task ON {TABLE} (task_id, revision);
"""
# Schema 2: every task id a model was built or asked for under, for find_task().
_TASKS_SCHEMA = f"""
CREATE TABLE {TASKS} (
    task_id TEXT NOT NULL,
    key TEXT NOT NULL REFERENCES {TABLE} (key),
    revision INTEGER NOT NULL,          -- increases with every naming: orders 'newest first'
    PRIMARY KEY (task_id, key)
);
CREATE INDEX {TASKS}_by_revision ON {TASKS} (task_id, revision);
INSERT INTO {TASKS} (task_id, key, revision)
    SELECT task_id, key, revision FROM {TABLE} WHERE task_id IS NOT NULL;
"""

_SQLITE_MAGIC = b'SQLite format 3\x00'
_HEADER_SIZE = 100
_UNTOUCHED = 'the file was left untouched'


class CacheError(ConfigError):
    """The cost-model cache file cannot be used, or a stored entry is damaged.

    ``field`` is the file's path, or ``"<file>: <key>"`` for one entry.
    """


def default_cache_path() -> Path:
    """``$ROS_HOME/energy_planner/cost_models.sqlite``; ``ROS_HOME`` defaults to ``~/.ros``
    (the convention of ROS 2's logging directory, ``~`` expanded the same way)."""
    ros_home = os.environ.get('ROS_HOME') or '~/.ros'
    return Path(ros_home).expanduser() / 'energy_planner' / 'cost_models.sqlite'


class CostModelCache:
    """Cost models by key, with JSON metadata beside each; safe across threads and processes.

    Args:
        path: The SQLite file. Missing parent directories are created; a missing or empty
            file is initialized.

    Raises:
        CacheError: The file is not an SQLite database, is another application's database,
            has a newer schema than this code reads, or cannot be opened. It is not written.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._lock = threading.Lock()
        self._connection: sqlite3.Connection | None = None
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise CacheError(str(self.path), f'cannot create the directory '
                                             f'{self.path.parent}: {error.strerror}') from error
        if self.path.exists() and not self.path.is_file():
            raise CacheError(str(self.path), f'is not a regular file; {_UNTOUCHED}')
        # Look before opening for writing: SQLite would roll back or checkpoint a foreign
        # database's journal on open and close, which rewrites that file.
        if self.path.exists() and self.path.stat().st_size > 0:
            _check_header(self.path)
        self._connection = self._open()

    # -- opening -------------------------------------------------------------------------

    def _open(self) -> sqlite3.Connection:
        try:
            connection = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S,
                                         isolation_level=None, check_same_thread=False)
        except sqlite3.Error as error:
            raise CacheError(str(self.path), f'cannot open: {error}') from error
        try:
            # The header may be stale while another process holds commits in the WAL, so
            # this is the authoritative check.
            state = _inspect(connection, self.path)
            if state == 'empty':
                self._initialize(connection)
            elif state == 'schema 1':
                self._upgrade(connection)
            _write_ahead_log(connection)
            connection.execute('PRAGMA synchronous=FULL')
        except CacheError:
            connection.close()
            raise
        except sqlite3.Error as error:
            connection.close()
            raise CacheError(str(self.path), f'cannot open: {error}') from error
        return connection

    def _initialize(self, connection: sqlite3.Connection) -> None:
        # WAL first, so that a process killed during initialization leaves a main file
        # SQLite never wrote the half-built schema into.
        _write_ahead_log(connection)
        connection.execute('BEGIN IMMEDIATE')
        try:
            # Another process may have initialized the file since we looked.
            if _inspect(connection, self.path) == 'empty':
                _execute(connection, _SCHEMA + _TASKS_SCHEMA)
                connection.execute(f'PRAGMA application_id={APPLICATION_ID}')
                connection.execute(f'PRAGMA user_version={SCHEMA_VERSION}')
                logger.info('created cost-model cache %s', self.path)
            connection.execute('COMMIT')
        except BaseException:
            if connection.in_transaction:
                connection.execute('ROLLBACK')
            raise

    def _upgrade(self, connection: sqlite3.Connection) -> None:
        """Schema 1 → 2: the table of task ids, filled with each model's own."""
        _write_ahead_log(connection)
        connection.execute('BEGIN IMMEDIATE')
        try:
            if _inspect(connection, self.path) == 'schema 1':    # not upgraded since
                _execute(connection, _TASKS_SCHEMA)
                connection.execute(f'PRAGMA user_version={SCHEMA_VERSION}')
                logger.info('upgraded cost-model cache %s to schema %d', self.path,
                            SCHEMA_VERSION)
            connection.execute('COMMIT')
        except BaseException:
            if connection.in_transaction:
                connection.execute('ROLLBACK')
            raise

    # -- access --------------------------------------------------------------------------

    def _conn(self) -> sqlite3.Connection:
        if self._connection is None:
            raise ValueError(f'cost-model cache {self.path} is closed')
        return self._connection

    def _query(self, sql: str, parameters=()) -> list[tuple]:
        with self._lock:
            try:
                return self._conn().execute(sql, parameters).fetchall()
            except sqlite3.Error as error:
                raise CacheError(str(self.path), f'cannot read: {error}') from error

    def get(self, key: str) -> CostModel | None:
        """The model stored under ``key``, or None.

        Raises:
            CacheError: The stored model does not parse (the entry is damaged).
        """
        rows = self._query(f'SELECT model FROM {TABLE} WHERE key = ?', (key,))
        if not rows:
            return None
        try:
            return CostModel.from_dict(json.loads(rows[0][0]))
        except (ValueError, TypeError, KeyError) as error:
            raise CacheError(f'{self.path}: {key}', f'the stored cost model is damaged '
                                                    f'({type(error).__name__}: {error})') \
                from error

    def get_metadata(self, key: str) -> dict | None:
        """The metadata stored with ``key`` (as JSON gives it back), or None.

        Raises:
            CacheError: The stored metadata does not parse.
        """
        rows = self._query(f'SELECT metadata FROM {TABLE} WHERE key = ?', (key,))
        if not rows:
            return None
        try:
            metadata = json.loads(rows[0][0])
        except (ValueError, TypeError) as error:
            raise CacheError(f'{self.path}: {key}',
                             f'the stored metadata is damaged ({error})') from error
        if not isinstance(metadata, dict):
            raise CacheError(f'{self.path}: {key}', 'the stored metadata is not an object')
        return metadata

    def put(self, key: str, model: CostModel, metadata: Mapping) -> None:
        """Store ``model`` and ``metadata`` under ``key``, replacing what was there.

        Args:
            key: Non-empty string computed by the caller.
            model: The cost model.
            metadata: JSON-serializable mapping, e.g. robot_id, task_id, built_at, build
                time, solver settings. Its ``task_id`` (if any) names the model for
                :meth:`find_task`, beside the ids that named it before.

        Raises:
            InvalidRequestError: Bad key, model or metadata; nothing is stored.
            CacheError: The write failed (e.g. disk full, locked beyond the busy timeout);
                nothing is stored.
        """
        if not isinstance(key, str) or not key:
            raise InvalidRequestError('key', 'must be a non-empty string')
        if not isinstance(model, CostModel):
            raise InvalidRequestError('model', f'must be a CostModel, not '
                                               f'{type(model).__name__}')
        if not isinstance(metadata, Mapping):
            raise InvalidRequestError('metadata', 'must be a mapping')
        try:
            metadata_json = json.dumps(dict(metadata), sort_keys=True)
        except (TypeError, ValueError) as error:
            raise InvalidRequestError('metadata', f'must be JSON-serializable: {error}') \
                from error
        model_json = json.dumps(model.to_dict())
        task_id = metadata.get('task_id')
        task_id = None if task_id is None else str(task_id)
        with self._write(key) as connection:
            (revision,) = connection.execute(
                f'SELECT COALESCE(MAX(revision), 0) + 1 FROM {TABLE}').fetchone()
            connection.execute(
                f'INSERT OR REPLACE INTO {TABLE} (key, model, metadata, task_id, '
                f'revision, stored_at_unix_s) VALUES (?, ?, ?, ?, ?, ?)',
                (key, model_json, metadata_json, task_id, revision, time.time()))
            if task_id is not None:
                _name(connection, key, task_id)
        logger.debug('stored cost model %s in %s', key, self.path)

    def name_task(self, key: str, task_id: str) -> None:
        """Let ``task_id`` find the model stored under ``key`` (:meth:`find_task`), as the
        newest of its keys: a task asked for under another id is answered from the cache.

        Raises:
            InvalidRequestError: No model is stored under ``key``.
            CacheError: The write failed; nothing is changed.
        """
        with self._write(key) as connection:
            if connection.execute(f'SELECT 1 FROM {TABLE} WHERE key = ?',
                                  (key,)).fetchone() is None:
                raise InvalidRequestError('key', f'no cost model stored under {key!r}')
            _name(connection, key, str(task_id))

    @contextlib.contextmanager
    def _write(self, key: str):
        """One write transaction (``BEGIN IMMEDIATE`` … ``COMMIT``, rolled back on any
        exception) on the connection it yields; an SQLite error is a CacheError naming
        ``key``."""
        with self._lock:
            connection = self._conn()
            try:
                connection.execute('BEGIN IMMEDIATE')
                try:
                    yield connection
                    connection.execute('COMMIT')
                except BaseException:
                    if connection.in_transaction:
                        connection.execute('ROLLBACK')
                    raise
            except sqlite3.Error as error:
                raise CacheError(f'{self.path}: {key}', f'cannot store: {error}') from error

    def find_task(self, task_id: str) -> list[str]:
        """Keys of the models this ``task_id`` named (stored under it, or
        :meth:`name_task`), most recently named first."""
        rows = self._query(f'SELECT key FROM {TASKS} WHERE task_id = ? '
                           f'ORDER BY revision DESC', (str(task_id),))
        return [key for (key,) in rows]

    def keys(self) -> list[str]:
        """All keys, sorted."""
        return [key for (key,) in self._query(f'SELECT key FROM {TABLE} ORDER BY key')]

    def __len__(self) -> int:
        return self._query(f'SELECT COUNT(*) FROM {TABLE}')[0][0]

    def __contains__(self, key: object) -> bool:
        return bool(self._query(f'SELECT 1 FROM {TABLE} WHERE key = ?', (key,)))

    def close(self) -> None:
        """Close the file (idempotent); later calls raise ValueError."""
        with self._lock:
            if self._connection is not None:
                self._connection.close()
                self._connection = None

    def __enter__(self) -> 'CostModelCache':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        return f'CostModelCache({str(self.path)!r})'


def _execute(connection: sqlite3.Connection, script: str) -> None:
    """The statements of ``script`` inside the caller's transaction (``executescript``
    would commit it first)."""
    for statement in script.split(';'):
        if statement.strip():
            connection.execute(statement)


def _name(connection: sqlite3.Connection, key: str, task_id: str) -> None:
    """``task_id`` names ``key``, newest of its keys (inside the caller's transaction)."""
    connection.execute(
        f'INSERT OR REPLACE INTO {TASKS} (task_id, key, revision) '
        f'SELECT ?, ?, COALESCE(MAX(revision), 0) + 1 FROM {TASKS}', (task_id, key))


def _write_ahead_log(connection: sqlite3.Connection) -> None:
    """PRAGMA journal_mode=WAL, retried for up to BUSY_TIMEOUT_S while another connection
    holds the lock: the change of journal mode fails at once instead of waiting on the busy
    timeout (seen when two processes create the file at the same moment)."""
    deadline = time.monotonic() + BUSY_TIMEOUT_S
    while True:
        try:
            connection.execute('PRAGMA journal_mode=WAL')
            return
        except sqlite3.OperationalError as error:
            if 'locked' not in str(error) or time.monotonic() >= deadline:
                raise
            time.sleep(0.01)


def _check_header(path: Path) -> None:
    """Refuse, without SQLite touching it, a file that is not ours by its 100-byte header.

    Only fields that never change in a cache file are trusted (magic, page size, payload
    fractions, application id, schema version), so a header read while another process
    checkpoints cannot mislead: every byte is the same before and after.
    """
    try:
        with path.open('rb') as file:
            header = file.read(_HEADER_SIZE)
    except OSError as error:
        raise CacheError(str(path), f'cannot read: {error.strerror}') from error
    page_size = int.from_bytes(header[16:18], 'big')
    if (len(header) < _HEADER_SIZE or not header.startswith(_SQLITE_MAGIC)
            or header[21:24] != b'\x40\x20\x20'
            or not (page_size == 1 or (512 <= page_size <= 32768
                                       and page_size & (page_size - 1) == 0))):
        raise CacheError(str(path), f'is not an SQLite database; {_UNTOUCHED}')
    application_id = int.from_bytes(header[68:72], 'big', signed=True)
    _check_marks(path, application_id, int.from_bytes(header[60:64], 'big', signed=True))
    if application_id == 0:
        # No application id: empty (ours to initialize) or a foreign database; the tables
        # tell. Open read-only; a WAL database without a log is read as immutable, since a
        # read-only connection would leave -wal/-shm files beside it.
        wal_mode = header[18] == 2
        wal_exists = path.with_name(path.name + '-wal').exists()
        options = 'immutable=1' if wal_mode and not wal_exists else 'mode=ro'
        try:
            connection = sqlite3.connect(f'{path.resolve().as_uri()}?{options}', uri=True,
                                         timeout=BUSY_TIMEOUT_S)
        except sqlite3.Error as error:
            raise CacheError(str(path), f'cannot open read-only: {error}; {_UNTOUCHED}') \
                from error
        try:
            _inspect(connection, path)
        except sqlite3.Error as error:
            raise CacheError(str(path), f'is not a readable SQLite database ({error}); '
                                        f'{_UNTOUCHED}') from error
        finally:
            connection.close()


def _inspect(connection: sqlite3.Connection, path: Path) -> str:
    """'empty' (no application id, no tables: ours to initialize), 'schema 1' (ours, to
    upgrade) or 'ours'; else raise."""
    # One read transaction: read one by one, the marks could predate a concurrent
    # initialization and the tables postdate it.
    own_transaction = not connection.in_transaction
    if own_transaction:
        connection.execute('BEGIN')
    try:
        application_id = connection.execute('PRAGMA application_id').fetchone()[0]
        user_version = connection.execute('PRAGMA user_version').fetchone()[0]
        tables = {name for (name,) in connection.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
    finally:
        if own_transaction and connection.in_transaction:
            connection.execute('COMMIT')
    if application_id == 0 and user_version == 0 and not tables:
        return 'empty'
    _check_marks(path, application_id, user_version)
    if application_id == 0:
        raise CacheError(str(path), f'is an SQLite database of another application (no '
                                    f'application id, tables {sorted(tables)}); {_UNTOUCHED}')
    needed = {TABLE} if user_version == 1 else {TABLE, TASKS}
    if not needed <= tables:
        raise CacheError(str(path), f'has energy_planner\'s application id but no table '
                                    f'{sorted(needed - tables)[0]!r} (tables '
                                    f'{sorted(tables)}); {_UNTOUCHED}')
    return 'schema 1' if user_version == 1 else 'ours'


def _check_marks(path: Path, application_id: int, user_version: int) -> None:
    if application_id not in (0, APPLICATION_ID):
        raise CacheError(str(path), f'is an SQLite database of another application '
                                    f'(application_id 0x{application_id & 0xFFFFFFFF:08X}, '
                                    f'ours is 0x{APPLICATION_ID:08X}); {_UNTOUCHED}')
    if application_id == APPLICATION_ID and user_version > SCHEMA_VERSION:
        raise CacheError(str(path), f'has schema version {user_version}, newer than the '
                                    f'{SCHEMA_VERSION} this energy_planner reads (written by '
                                    f'a newer release); {_UNTOUCHED}')
    if application_id == APPLICATION_ID and user_version < 1:
        raise CacheError(str(path), f'has energy_planner\'s application id but schema '
                                    f'version {user_version}; {_UNTOUCHED}')

"""The SQLite cost-model cache: round trips, refusal of foreign files, crash safety,
sharing between threads and processes."""
import inspect
import json
import multiprocessing
import os
import random
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from energy_planner.errors import ConfigError, InvalidRequestError
from energy_planner.scheduling.cache import (APPLICATION_ID, SCHEMA_VERSION, CacheError,
                                             CostModelCache, default_cache_path)
from energy_planner.scheduling.cost_model import CostModel, CostSample, ModelForm, fit

REPO = Path(__file__).resolve().parents[1]


def make_model(seed, n_samples=4):
    """A reproducible cost model (also pasted into the subprocess scripts)."""
    import numpy as np
    from energy_planner.scheduling.cost_model import CostModel, CostSample, ModelForm
    rng = np.random.default_rng(seed)
    form = (ModelForm.EFFORT, ModelForm.ENERGY_LOSS)[seed % 2]
    times = np.sort(rng.uniform(0.5, 5.0, n_samples))
    return CostModel(form=form, coefficients=rng.normal(size=len(form.powers)),
                     t_min_s=float(times[0]), t_opt_s=float(times[n_samples // 2]),
                     t_max_s=float(times[-1]),
                     samples=tuple(CostSample(float(t), float(c), float(s)) for t, c, s
                                   in zip(times, rng.uniform(1, 100, n_samples),
                                          rng.normal(size=n_samples))),
                     max_relative_error=float(rng.uniform(0, 0.1)))


def assert_same_model(actual: CostModel, expected: CostModel):
    assert actual is not None
    assert actual.form is expected.form
    assert_array_equal(actual.coefficients, expected.coefficients)
    assert (actual.t_min_s, actual.t_opt_s, actual.t_max_s) == \
        (expected.t_min_s, expected.t_opt_s, expected.t_max_s)
    assert actual.samples == expected.samples
    assert actual.max_relative_error == expected.max_relative_error


def run_script(body: str, *args: str) -> subprocess.Popen:
    """Start a Python subprocess running ``body`` with ``make_model`` defined."""
    script = (f'import os, signal, sys, time\n'
              f'from energy_planner.scheduling.cache import CostModelCache\n'
              f'{textwrap.dedent(inspect.getsource(make_model))}\n{textwrap.dedent(body)}')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(REPO), os.environ.get('PYTHONPATH', '')]))
    return subprocess.Popen([sys.executable, '-c', script, *args], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def snapshot(directory: Path) -> dict:
    """Name → bytes of every file in ``directory``."""
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


@pytest.fixture
def path(tmp_path):
    return tmp_path / 'cache' / 'cost_models.sqlite'


# -- storing and reading ------------------------------------------------------------------

@pytest.mark.parametrize('form', list(ModelForm))
def test_put_then_get_returns_the_same_model_and_metadata(path, form):
    true = {ModelForm.EFFORT: lambda t: 2 / t ** 3 + 5 / t + 0.7 * t,
            ModelForm.ENERGY_LOSS: lambda t: 2 / t ** 3 + 1 / t ** 2 + 5 / t + 3 + 0.7 * t}[form]
    times = (0.8, 1.9, 4.0, 2.95)
    samples = [CostSample(t, true(t), (true(t + 1e-6) - true(t - 1e-6)) / 2e-6) for t in times]
    model = fit(form, samples)
    metadata = {'robot_id': 'ur10', 'task_id': 'pick_3', 'built_at': '2026-01-02T03:04:05Z',
                'build_time_s': 12.5, 'solver': {'tolerance': 1e-8, 'max_iterations': 500},
                'objective': 'energy_loss'}
    with CostModelCache(path) as cache:
        assert cache.get('k') is None and cache.get_metadata('k') is None
        cache.put('k', model, metadata)
        stored = cache.get('k')
        assert_same_model(stored, model)
        assert cache.get_metadata('k') == metadata
        assert cache.keys() == ['k'] and len(cache) == 1 and 'k' in cache
        assert 'other' not in cache and cache.get('other') is None
        # The model evaluates as the original does.
        t = np.linspace(0.8, 4.0, 7)
        assert_array_equal(stored(t), model(t))
        assert_array_equal(stored.slope(t), model.slope(t))


def test_models_persist_across_reopen(path):
    models = {f'key-{i}': make_model(i) for i in range(5)}
    with CostModelCache(path) as cache:
        for key, model in models.items():
            cache.put(key, model, {'task_id': f'task-{key}', 'i': key})
    assert path.is_file()
    with pytest.raises(ValueError, match='closed'):
        cache.get('key-0')
    with CostModelCache(str(path)) as reopened:
        assert reopened.keys() == sorted(models) and len(reopened) == 5
        for key, model in models.items():
            assert_same_model(reopened.get(key), model)
            assert reopened.get_metadata(key) == {'task_id': f'task-{key}', 'i': key}


def test_put_under_an_existing_key_replaces_model_and_metadata_and_adds_the_task(path):
    """A key is one task's model (its hash is in the key): an id that named it keeps
    naming the rebuilt model."""
    first, second = make_model(1), make_model(2)
    with CostModelCache(path) as cache:
        cache.put('k', first, {'task_id': 'a', 'version': 1})
        cache.put('k', second, {'task_id': 'b', 'version': 2})
        assert len(cache) == 1 and cache.keys() == ['k']
        assert_same_model(cache.get('k'), second)
        assert cache.get_metadata('k') == {'task_id': 'b', 'version': 2}
        assert cache.find_task('a') == ['k'] and cache.find_task('b') == ['k']
    with CostModelCache(path) as reopened:
        assert_same_model(reopened.get('k'), second)


def test_a_model_asked_for_under_another_task_id_is_found_by_it(path):
    with CostModelCache(path) as cache:
        cache.put('k1', make_model(1), {'task_id': 'pick'})
        cache.put('k2', make_model(2), {'task_id': 'place'})
        cache.name_task('k1', 'place')          # the same task as k1, asked for as 'place'
        assert cache.find_task('place') == ['k1', 'k2']
        assert cache.find_task('pick') == ['k1']
        assert cache.get_metadata('k1') == {'task_id': 'pick'}
        with pytest.raises(InvalidRequestError, match='key'):
            cache.name_task('missing', 'pick')
        assert cache.find_task('pick') == ['k1']
    with CostModelCache(path) as reopened:
        assert reopened.find_task('place') == ['k1', 'k2']


def test_a_schema_1_file_is_upgraded_keeping_every_model_and_task(path):
    """A cache written before the table of task ids (schema 1: one task id per model,
    in the model's row) opens with every model and finds each by its task id."""
    path.parent.mkdir(parents=True)
    old = sqlite3.connect(path, isolation_level=None)
    old.execute('PRAGMA journal_mode=WAL')
    old.execute('CREATE TABLE cost_models (key TEXT PRIMARY KEY NOT NULL, model TEXT NOT '
                'NULL, metadata TEXT NOT NULL, task_id TEXT, revision INTEGER NOT NULL, '
                'stored_at_unix_s REAL NOT NULL)')
    old.execute('CREATE INDEX cost_models_by_task ON cost_models (task_id, revision)')
    for revision, (key, task) in enumerate([('m', 'pick'), ('z', None), ('a', 'pick')], 1):
        old.execute('INSERT INTO cost_models VALUES (?, ?, ?, ?, ?, 0.0)',
                    (key, json.dumps(make_model(revision).to_dict()),
                     json.dumps({'task_id': task}), task, revision))
    old.execute(f'PRAGMA application_id = {APPLICATION_ID}')
    old.execute('PRAGMA user_version = 1')
    old.close()
    with CostModelCache(path) as cache:
        assert cache.keys() == ['a', 'm', 'z']
        assert_same_model(cache.get('m'), make_model(1))
        assert cache.find_task('pick') == ['a', 'm']
        cache.name_task('z', 'pick')
        assert cache.find_task('pick') == ['z', 'a', 'm']
    raw = sqlite3.connect(path)
    assert raw.execute('PRAGMA user_version').fetchone()[0] == SCHEMA_VERSION == 2
    raw.close()


def test_find_task_lists_keys_newest_first(path):
    with CostModelCache(path) as cache:
        # Insertion order differs from alphabetical order of the keys.
        for key, task in [('m', 'pick'), ('z', 'place'), ('a', 'pick'), ('q', 'pick')]:
            cache.put(key, make_model(len(key)), {'task_id': task})
        assert cache.find_task('pick') == ['q', 'a', 'm']
        assert cache.find_task('place') == ['z']
        assert cache.find_task('unknown') == []
        cache.put('m', make_model(9), {'task_id': 'pick'})     # rebuilt: now the newest
        assert cache.find_task('pick') == ['m', 'q', 'a']
        cache.put('x', make_model(9), {'robot_id': 'ur10'})   # no task id
        assert cache.find_task('pick') == ['m', 'q', 'a'] and len(cache) == 5
    with CostModelCache(path) as reopened:
        assert reopened.find_task('pick') == ['m', 'q', 'a']


@pytest.mark.parametrize('key, model, metadata, field', [
    ('', make_model(0), {}, 'key'),
    (3, make_model(0), {}, 'key'),
    ('k', make_model(0).to_dict(), {}, 'model'),
    ('k', make_model(0), [('task_id', 'a')], 'metadata'),
    ('k', make_model(0), {'built_at': object()}, 'metadata'),
])
def test_put_rejects_bad_input_and_stores_nothing(path, key, model, metadata, field):
    with CostModelCache(path) as cache:
        cache.put('existing', make_model(5), {'task_id': 'a'})
        with pytest.raises(InvalidRequestError) as caught:
            cache.put(key, model, metadata)
        assert caught.value.field == field
        assert cache.keys() == ['existing']


def test_cache_is_wal_with_full_sync_and_a_busy_timeout(path):
    with CostModelCache(path) as cache:
        connection = cache._connection
        assert connection.execute('PRAGMA journal_mode').fetchone()[0] == 'wal'
        assert connection.execute('PRAGMA synchronous').fetchone()[0] == 2      # FULL
        assert connection.execute('PRAGMA busy_timeout').fetchone()[0] >= 1000   # ms
    raw = sqlite3.connect(path)
    try:
        assert raw.execute('PRAGMA application_id').fetchone()[0] == APPLICATION_ID
        assert raw.execute('PRAGMA user_version').fetchone()[0] == SCHEMA_VERSION
        assert raw.execute('PRAGMA journal_mode').fetchone()[0] == 'wal'    # persistent
    finally:
        raw.close()


def test_cache_files_go_under_ros_home(monkeypatch, tmp_path):
    monkeypatch.setenv('ROS_HOME', str(tmp_path / 'ros'))
    assert default_cache_path() == tmp_path / 'ros' / 'energy_planner' / 'cost_models.sqlite'
    monkeypatch.setenv('ROS_HOME', '~/elsewhere')
    assert default_cache_path() == Path.home() / 'elsewhere/energy_planner/cost_models.sqlite'
    for unset in (lambda: monkeypatch.delenv('ROS_HOME'),
                  lambda: monkeypatch.setenv('ROS_HOME', '')):
        unset()
        assert default_cache_path() == Path.home() / '.ros/energy_planner/cost_models.sqlite'
    # The parent directories are created on open.
    monkeypatch.setenv('ROS_HOME', str(tmp_path / 'new' / 'ros'))
    with CostModelCache(default_cache_path()) as cache:
        cache.put('k', make_model(0), {})
    assert default_cache_path().is_file()


def test_cache_module_does_not_import_rclpy():
    completed = subprocess.run(
        [sys.executable, '-c', 'import sys, energy_planner.scheduling.cache; '
                               'assert "rclpy" not in sys.modules, "rclpy imported"'],
        capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert completed.returncode == 0, completed.stderr


# -- files that are not ours --------------------------------------------------------------

def _make_foreign(db: Path, kind: str):
    if kind == 'wal_left_by_killed_process':
        # A foreign WAL database whose committed data is still only in its -wal file:
        # opening it for writing and closing would checkpoint it into the main file.
        child = subprocess.run([sys.executable, '-c', textwrap.dedent(f'''
            import os, signal, sqlite3
            c = sqlite3.connect({str(db)!r})
            c.execute('PRAGMA journal_mode=WAL')
            c.execute('CREATE TABLE notes (text TEXT)')
            c.execute("INSERT INTO notes VALUES ('hello')")
            c.commit()
            os.kill(os.getpid(), signal.SIGKILL)''')])
        assert child.returncode == -signal.SIGKILL
        assert Path(f'{db}-wal').stat().st_size > 0
        return
    connection = sqlite3.connect(db)
    if kind == 'other_table':
        connection.execute('CREATE TABLE users (name TEXT)')
        connection.execute("INSERT INTO users VALUES ('ada')")
    elif kind == 'other_application_id':
        connection.execute('PRAGMA application_id = 1196444487')   # GeoPackage
        connection.execute('CREATE TABLE gpkg_contents (table_name TEXT)')
    elif kind == 'other_application_id_same_table_name':
        connection.execute('PRAGMA application_id = 0x12345678')
        connection.execute('CREATE TABLE cost_models (key TEXT, model TEXT)')
    elif kind == 'same_table_name_no_application_id':
        connection.execute('CREATE TABLE cost_models (key TEXT, model TEXT)')
    elif kind == 'other_table_wal_mode':
        connection.execute('PRAGMA journal_mode=WAL')
        connection.execute('CREATE TABLE users (name TEXT)')
    elif kind == 'our_id_without_our_table':
        connection.execute(f'PRAGMA application_id = {APPLICATION_ID}')
        connection.execute('PRAGMA user_version = 1')
        connection.execute('CREATE TABLE users (name TEXT)')
    connection.commit()
    connection.close()


@pytest.mark.parametrize('kind', [
    'other_table', 'other_application_id', 'other_application_id_same_table_name',
    'same_table_name_no_application_id', 'other_table_wal_mode', 'wal_left_by_killed_process',
    'our_id_without_our_table'])
def test_foreign_sqlite_database_is_refused_and_left_untouched(tmp_path, kind):
    db = tmp_path / 'cost_models.sqlite'
    _make_foreign(db, kind)
    # The -shm of a crashed writer is scratch space SQLite may rebuild; all else is data.
    before = {name: data for name, data in snapshot(tmp_path).items()
              if not name.endswith('-shm')}
    with pytest.raises(CacheError) as caught:
        CostModelCache(db)
    assert isinstance(caught.value, ConfigError)
    message = str(caught.value)
    assert str(db) in message and 'left untouched' in message
    assert 'another application' in message or "energy_planner's application id" in message
    after = {name: data for name, data in snapshot(tmp_path).items()
             if not name.endswith('-shm')}
    assert after == before


@pytest.mark.parametrize('content', [
    random.Random(1).randbytes(8192), b'SQLite format 3\x00' + random.Random(2).randbytes(4080),
    b'hello', b'\x00' * 4096, b'{"cost_models": []}\n',
], ids=['random', 'sqlite_magic_then_random', 'short', 'zeros', 'json'])
def test_file_that_is_not_sqlite_is_refused_and_left_untouched(tmp_path, content):
    db = tmp_path / 'cost_models.sqlite'
    db.write_bytes(content)
    with pytest.raises(CacheError) as caught:
        CostModelCache(db)
    message = str(caught.value)
    assert str(db) in message and 'is not an SQLite database' in message
    assert 'left untouched' in message
    assert snapshot(tmp_path) == {db.name: content}


@pytest.mark.parametrize('in_wal_only', [False, True])
def test_newer_schema_version_is_refused_and_left_untouched(path, in_wal_only):
    with CostModelCache(path) as cache:
        cache.put('k', make_model(0), {})
    newer = sqlite3.connect(path)
    newer.execute('PRAGMA wal_autocheckpoint = 0')
    newer.execute(f'PRAGMA user_version = {SCHEMA_VERSION + 1}')
    if in_wal_only:
        # A newer release still has the file open: the new version is in the log, the
        # main file's header still says the old one.
        header_version = int.from_bytes(path.read_bytes()[60:64], 'big')
        assert header_version == SCHEMA_VERSION
    else:
        newer.close()       # checkpoints the new version into the header
    try:
        before = {n: d for n, d in snapshot(path.parent).items() if not n.endswith('-shm')}
        with pytest.raises(CacheError) as caught:
            CostModelCache(path)
        message = str(caught.value)
        assert str(path) in message and f'schema version {SCHEMA_VERSION + 1}' in message
        assert 'newer' in message and 'left untouched' in message
        after = {n: d for n, d in snapshot(path.parent).items() if not n.endswith('-shm')}
        assert after == before
    finally:
        newer.close()


@pytest.mark.parametrize('kind', ['zero_bytes', 'empty_sqlite_database'])
def test_empty_file_is_initialized(path, kind):
    path.parent.mkdir(parents=True)
    if kind == 'zero_bytes':
        path.touch()
    else:
        connection = sqlite3.connect(path)
        connection.execute('PRAGMA journal_mode=WAL')     # writes a header, no tables
        connection.close()
        assert path.stat().st_size > 0
    with CostModelCache(path) as cache:
        cache.put('k', make_model(0), {'task_id': 't'})
    with CostModelCache(path) as cache:
        assert_same_model(cache.get('k'), make_model(0))
    raw = sqlite3.connect(path)
    assert raw.execute('PRAGMA application_id').fetchone()[0] == APPLICATION_ID
    raw.close()


@pytest.mark.parametrize('column, damaged', [
    ('model', '{"form": "effort", "coefficients": [1.0, 2'),             # truncated
    ('model', '{"form": "effort"}'),                                     # fields missing
    ('model', '{"form": "cubic", "coefficients": [], "t_min_s": 1, "t_opt_s": 1, '
              '"t_max_s": 1, "samples": [], "max_relative_error": 0}'),  # unknown form
    ('model', '{"form": "effort", "coefficients": ["x"], "t_min_s": 1, "t_opt_s": 1, '
              '"t_max_s": 1, "samples": [], "max_relative_error": 0}'),  # not numbers
    ('model', '[1, 2, 3]'),
    ('metadata', '{"task_id": "t", '),
    ('metadata', '"just a string"'),
])
def test_damaged_row_raises_naming_the_key(path, column, damaged):
    with CostModelCache(path) as cache:
        cache.put('bad key', make_model(1), {'task_id': 't'})
        cache.put('good', make_model(2), {'task_id': 't'})
    raw = sqlite3.connect(path)
    raw.execute(f'UPDATE cost_models SET {column} = ? WHERE key = ?', (damaged, 'bad key'))
    raw.commit()
    raw.close()
    with CostModelCache(path) as cache:
        read = cache.get if column == 'model' else cache.get_metadata
        with pytest.raises(CacheError) as caught:
            read('bad key')
        assert caught.value.field == f'{path}: bad key'
        assert 'damaged' in str(caught.value)
        # The other entries and the index still work.
        assert_same_model(cache.get('good'), make_model(2))
        assert cache.find_task('t') == ['good', 'bad key'] and len(cache) == 2


# -- crashes ------------------------------------------------------------------------------

KILL_AT_COMMIT = '''
path = sys.argv[1]
cache = CostModelCache(path)
cache.put('child-complete', make_model(100), {'task_id': 'child'})
wal = path + '-wal'
wal_size_before = os.path.getsize(wal)

class KillAtCommit:
    """The cache's connection, except that the process dies when put() commits."""
    def __init__(self, connection):
        self._connection = connection
    def execute(self, sql, *args):
        if sql.strip().upper() == 'COMMIT':
            print(wal_size_before, os.path.getsize(wal), flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
        return self._connection.execute(sql, *args)
    def __getattr__(self, name):
        return getattr(self._connection, name)

cache._connection = KillAtCommit(cache._connection)
cache.put('half', make_model(101, n_samples=40000), {'task_id': 'child'})
print('not killed', flush=True)
'''


@pytest.mark.parametrize('parent_keeps_open', [False, True])
def test_process_killed_inside_put_leaves_completed_models_only(path, parent_keeps_open):
    parent = CostModelCache(path)
    for i in range(3):
        parent.put(f'parent-{i}', make_model(i), {'task_id': 'parent'})
    if not parent_keeps_open:
        parent.close()
    child = run_script(KILL_AT_COMMIT, str(path))
    out, err = child.communicate(timeout=30)
    assert child.returncode == -signal.SIGKILL, err
    wal_before, wal_at_kill = map(int, out.split())
    # The half-written model had reached the disk, uncommitted, when the process died.
    assert wal_at_kill > wal_before + 100_000
    expected = {f'parent-{i}': make_model(i) for i in range(3)}
    expected['child-complete'] = make_model(100)
    views = [parent] if parent_keeps_open else []
    views.append(CostModelCache(path))
    for cache in views:
        assert cache.keys() == sorted(expected) and cache.get('half') is None
        for key, model in expected.items():
            assert_same_model(cache.get(key), model)
        assert cache.find_task('child') == ['child-complete']
    views[-1].put('after', make_model(7), {})       # still writable, seen by all
    for cache in views:
        assert_same_model(cache.get('after'), make_model(7))
        cache.close()
    raw = sqlite3.connect(path)
    assert raw.execute('PRAGMA integrity_check').fetchone()[0] == 'ok'
    raw.close()


PUT_FOREVER = '''
path, tag = sys.argv[1], int(sys.argv[2])
cache = CostModelCache(path)
print('ready', flush=True)
i = 0
while True:
    key = f'{tag}-{i}'
    cache.put(key, make_model(tag * 1000 + i, n_samples=100 + 7919 * i % 6000),
              {'task_id': f'task-{tag}', 'i': i})
    print(key, flush=True)
    i += 1
'''


def test_processes_killed_at_random_moments_leave_a_readable_cache(path):
    rng = random.Random(20)
    completed = []
    for rep in range(20):
        child = run_script(PUT_FOREVER, str(path), str(rep))
        if rep % 5 == 0:
            time.sleep(rng.uniform(0.0, 0.4))     # anywhere, opening the file included
        else:
            # Busy writing, however fast the machine: after its first put returned.
            assert child.stdout.readline() == 'ready\n'
            completed.append(child.stdout.readline().strip())
            time.sleep(rng.uniform(0.0, 0.15))
        child.send_signal(signal.SIGKILL)
        out, err = child.communicate(timeout=30)
        assert child.returncode == -signal.SIGKILL, err
        completed += [line for line in out.split() if line != 'ready']
    with CostModelCache(path) as cache:
        keys = cache.keys()
        # Every put that returned is there; a put killed after its commit may be too.
        assert set(completed) <= set(keys)
        for key in keys:
            tag, i = map(int, key.split('-'))
            assert_same_model(cache.get(key),
                              make_model(tag * 1000 + i, n_samples=100 + 7919 * i % 6000))
            assert cache.get_metadata(key) == {'task_id': f'task-{tag}', 'i': i}
    raw = sqlite3.connect(path)
    assert raw.execute('PRAGMA integrity_check').fetchone()[0] == 'ok'
    raw.close()


# -- sharing ------------------------------------------------------------------------------

def _write_many(path, tag, start, count):
    start.wait(timeout=60)       # all at the start line: the writers and the test
    with CostModelCache(path) as cache:      # both open (and initialize) at once
        for i in range(count):
            cache.put(f'{tag}-{i}', make_model(i, n_samples=2000), {'task_id': tag})
            assert cache.get(f'{tag}-{i}') is not None


def test_two_processes_write_concurrently(path):
    context = multiprocessing.get_context('spawn')
    start = context.Barrier(3)
    writers = [context.Process(target=_write_many, args=(path, tag, start, 40))
               for tag in ('a', 'b')]
    for writer in writers:
        writer.start()
    start.wait(timeout=60)
    for writer in writers:
        writer.join(timeout=60)
    assert [writer.exitcode for writer in writers] == [0, 0]
    with CostModelCache(path) as cache:
        assert len(cache) == 80
        for tag in ('a', 'b'):
            assert len(cache.find_task(tag)) == 40
            for i in range(40):
                assert_same_model(cache.get(f'{tag}-{i}'), make_model(i, n_samples=2000))


def test_threads_share_one_cache(path):
    errors = []
    with CostModelCache(path) as cache:
        def work(tag):
            try:
                for i in range(25):
                    cache.put(f'{tag}-{i}', make_model(i), {'task_id': str(tag)})
                    assert_same_model(cache.get(f'{tag}-{i}'), make_model(i))
                    cache.find_task(str(tag))
                    len(cache)
            except Exception as error:      # noqa: BLE001 — reported below
                errors.append(error)
        threads = [threading.Thread(target=work, args=(tag,)) for tag in range(8)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        assert errors == []
        assert len(cache) == 200
        assert all(len(cache.find_task(str(tag))) == 25 for tag in range(8))

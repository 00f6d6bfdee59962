"""What a run of figures was measured on (``run_info``): the yardstick, and the CPU time
the host took from the machine during a run."""
import itertools
import math

import pytest

from energy_planner import run_info


def test_the_yardstick_is_the_median_round_per_call(monkeypatch):
    # Rounds of 5, 1, 4, 2, 3 ms: the median round, 3 ms, over its calls.
    ends = itertools.accumulate([0.0, 5e-3, 0.0, 1e-3, 0.0, 4e-3, 0.0, 2e-3, 0.0, 3e-3])
    monkeypatch.setattr(run_info.time, 'perf_counter', lambda: next(ends))
    assert run_info.YARDSTICK_ROUNDS == 5
    expected = 3e-3 / run_info.YARDSTICK_CALLS * 1e6
    assert math.isclose(run_info.yardstick_us(), expected, rel_tol=1e-9)


def test_the_steal_share_is_of_the_cpu_time_since_the_start(monkeypatch):
    monkeypatch.setattr(run_info, 'yardstick_us', lambda: 8.0)
    counters = iter([(1000, 10), (3000, 110)])
    monkeypatch.setattr(run_info, '_cpu_counters', lambda: next(counters))
    started = run_info.machine()
    info = run_info.ended(started)
    assert math.isclose(info['steal_share'], 100 / 2000)
    assert info['yardstick_us'] == info['yardstick_end_us'] == 8.0
    line = run_info.machine_line(info)
    assert 'yardstick' in line and '8.00 µs at start, 8.00 µs at the end' in line
    assert 'steal) 5.0 %' in line


def test_without_cpu_counters_the_line_leaves_the_steal_out(monkeypatch):
    monkeypatch.setattr(run_info, 'yardstick_us', lambda: 8.0)
    monkeypatch.setattr(run_info, '_cpu_counters', lambda: None)
    info = run_info.ended(run_info.machine())
    assert math.isnan(info['steal_share'])
    line = run_info.machine_line(info)
    assert 'steal' not in line and line.endswith('.')


def test_the_cpu_counters_of_this_machine_grow():
    first = run_info._cpu_counters()
    if first is None:
        pytest.skip('no /proc/stat')
    sum(range(10 ** 6))
    second = run_info._cpu_counters()
    assert second[0] >= first[0] and second[1] >= first[1]
    assert 0 <= first[1] <= first[0]

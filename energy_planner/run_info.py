"""What a run of figures was measured on: the machine, the library versions and the
commit, for the generated pages (docs/BENCHMARKS.md by ``make bench``, docs/DEMO.md by
``make demo``)."""
from __future__ import annotations

import math
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

# The yardstick: rounds of calls, and calls per round.
YARDSTICK_ROUNDS = 5
YARDSTICK_CALLS = 2000


def machine() -> dict:
    """What the figures were measured on."""
    cpu = 'unknown'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:
        nproc = os.cpu_count()
    versions = {'python': platform.python_version()}
    for name, module in (('numpy', 'numpy'), ('pinocchio', 'pinocchio'), ('nlopt', 'nlopt'),
                         ('ruckig', 'ruckig')):
        versions[name] = _version(module)
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = math.nan
    return {'nproc': nproc, 'cpu': cpu, 'versions': versions, 'load_average_1min': load,
            'platform': platform.platform(), 'yardstick_us': yardstick_us(),
            'cpu_counters': _cpu_counters()}


def ended(info: dict) -> dict:
    """``info`` (``machine()`` at the start of a run) with what the machine did until now:
    ``steal_share``, the share of this machine's CPU time that the host gave to others
    (its 'steal' in /proc/stat; NaN where unknown), and ``yardstick_end_us``."""
    start, now = info.get('cpu_counters'), _cpu_counters()
    share = math.nan
    if start is not None and now is not None and now[0] > start[0]:
        share = (now[1] - start[1]) / (now[0] - start[0])
    return {**info, 'steal_share': share, 'yardstick_end_us': yardstick_us()}


def yardstick_us() -> float:
    """A measure of the machine's speed at this moment, in the solver's innermost step:
    the median time of one Pinocchio ``computeRNEADerivatives`` of its 6-joint sample
    manipulator over YARDSTICK_ROUNDS rounds of YARDSTICK_CALLS calls [µs]. Runs at
    different yardsticks ran on a differently fast machine; equal yardsticks do not make
    two runs comparable, since not every slow spell of a shared host shows in a step this
    small."""
    import numpy as np
    import pinocchio as pin
    model = pin.buildSampleModelManipulator()
    data = model.createData()
    q, qd, qdd = pin.neutral(model), np.full(model.nv, 0.5), np.full(model.nv, 1.0)
    rounds = []
    for _ in range(YARDSTICK_ROUNDS):
        started = time.perf_counter()
        for _ in range(YARDSTICK_CALLS):
            pin.computeRNEADerivatives(model, data, q, qd, qdd)
        rounds.append((time.perf_counter() - started) / YARDSTICK_CALLS * 1e6)
    return statistics.median(rounds)


def _cpu_counters() -> tuple[int, int] | None:
    """(all CPU time, stolen CPU time) of the machine since boot, in ticks (/proc/stat),
    or None where it cannot be read."""
    try:
        fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
        ticks = [int(f) for f in fields[1:9]]
    except (OSError, ValueError, IndexError):
        return None
    return sum(ticks), ticks[7]


def _version(module: str) -> str:
    try:
        from importlib import metadata
        names = {'pinocchio': 'pin'}
        try:
            return metadata.version(names.get(module, module))
        except metadata.PackageNotFoundError:
            pass
        imported = __import__(module)
        return str(getattr(imported, '__version__', 'unknown'))
    except Exception:            # a version string is not worth failing the benchmark for
        return 'unknown'


def machine_line(info: dict) -> str:
    """The machine as one markdown line (with ``ended``'s figures where it has them)."""
    v = info['versions']
    line = (f'Machine: {info["nproc"]} CPUs (nproc), {info["cpu"]}; Python {v["python"]}, '
            f'numpy {v["numpy"]}, pinocchio {v["pinocchio"]}, nlopt {v["nlopt"]}, '
            f'ruckig {v["ruckig"]}; 1-min load average at start '
            f'{info["load_average_1min"]:.2f} (shared machine: timings are noisy)')
    if 'yardstick_us' in info:
        line += (f'; yardstick (`run_info.yardstick_us`, one RNEA derivative) '
                 f'{info["yardstick_us"]:.2f} µs at start')
        if 'yardstick_end_us' in info:
            line += f', {info["yardstick_end_us"]:.2f} µs at the end'
    if math.isfinite(info.get('steal_share', math.nan)):
        line += f'; CPU time taken by the host (steal) {100 * info["steal_share"]:.1f} %'
    return line + '.'


def commit(directory: str | Path = '.') -> str:
    """The short hash of the checkout ``directory`` is in, with ``+changes`` when its work
    tree differs from it; ``unknown`` outside a git checkout."""
    def git(*args):
        return subprocess.run(['git', '-C', str(directory), *args], capture_output=True,
                              text=True, timeout=30)
    try:
        head = git('rev-parse', '--short', 'HEAD')
        if head.returncode != 0:
            return 'unknown'
        dirty = git('status', '--porcelain', '--untracked-files=no').stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return 'unknown'
    return head.stdout.strip() + ('+changes' if dirty else '')

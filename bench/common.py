"""Helpers shared by the benchmark sections (``bench/<name>.py``): where the reference
problems live, progress lines, timing summaries, the machine line, markdown tables and
JSON output.

Nothing here knows about a particular section.
"""
from __future__ import annotations

import json
import math
import os
import statistics
import time
from pathlib import Path

from energy_planner.resources import config_file
from energy_planner.run_info import ended, machine, machine_line  # noqa: F401  (the sections' API)

REPO = Path(__file__).resolve().parents[1]
PROBLEMS_ENV = 'ENERGY_PLANNER_PROBLEMS'

_STARTED = time.monotonic()


class BenchmarkError(RuntimeError):
    """A benchmark cannot run (missing input); the message says what to do."""


def problems_path() -> Path:
    """The reference problem file: ``$ENERGY_PLANNER_PROBLEMS`` if set (a path or a
    shipped name, ``resources.config_file``), else the shipped ``reference``.

    Raises:
        BenchmarkError: the file does not exist.
    """
    name = os.environ.get(PROBLEMS_ENV) or 'reference'
    path = config_file('problems', name)
    if not path.is_file():
        raise BenchmarkError(f'reference problems not found at {path} (${PROBLEMS_ENV}='
                             f'{name!r}); set {PROBLEMS_ENV} to a problem file or unset it')
    return path


def progress(message: str) -> None:
    """One progress line on stdout, stamped with the time since the benchmark started."""
    elapsed = time.monotonic() - _STARTED
    print(f'[{int(elapsed // 60):3d}:{elapsed % 60:04.1f}] {message}', flush=True)


def summary(values) -> dict:
    """Median, min and max of a list of numbers (NaNs dropped), and the count."""
    finite = [float(v) for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return {'median': math.nan, 'min': math.nan, 'max': math.nan, 'n': 0}
    return {'median': statistics.median(finite), 'min': min(finite), 'max': max(finite),
            'n': len(finite)}


def relative_difference(value: float, reference: float) -> float:
    """(value − reference) / |reference|; NaN if either is missing."""
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0:
        return math.nan
    return (value - reference) / abs(reference)


def fmt(value, digits: int = 4) -> str:
    """A number for a table: significant digits, '—' for missing."""
    if value is None:
        return '—'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return '—'
        if value != 0 and (abs(value) >= 10 ** (digits + 2) or abs(value) < 1e-3):
            return f'{value:.{max(digits - 1, 1)}e}'
        return f'{value:.{digits}g}'
    return str(value)


def ms(seconds: float) -> str:
    """Seconds as milliseconds for a table."""
    if seconds is None or not math.isfinite(seconds):
        return '—'
    value = seconds * 1e3
    return f'{value:.3g}' if value < 10 else f'{value:.1f}'


def table(headers, rows) -> str:
    """A markdown table; cells are already strings (a '|' in one is escaped)."""
    def cell(value):
        return str(value).replace('|', '\\|')

    lines = ['| ' + ' | '.join(cell(h) for h in headers) + ' |',
             '|' + '|'.join('---' for _ in headers) + '|']
    lines += ['| ' + ' | '.join(cell(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def display_path(path: Path) -> str:
    """``path`` relative to the repository when it is beside or inside it."""
    path = Path(path).resolve()
    try:
        return os.path.relpath(path, REPO) if path.is_relative_to(REPO.parent) else str(path)
    except ValueError:
        return str(path)


def jsonable(value):
    """``value`` with numpy scalars/arrays as Python numbers/lists and NaN/inf as None,
    so that the file is strict JSON."""
    try:
        import numpy as np
    except ImportError:              # pragma: no cover
        np = None
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if np is not None and isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if np is not None and isinstance(value, np.generic):
        return jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(jsonable(data), indent=2, allow_nan=False) + '\n')


def reproduce(name: str) -> str:
    """The opening words of a section: the command that reproduces it."""
    return f'Reproduce: `make bench` (this section alone: `python bench/run.py --only {name}`).'


def finish_section(name: str, out_dir: Path, json_name: str, data: dict, markdown,
                   started: float) -> dict:
    """The end of a section's ``run``, once ``data['targets']`` is set: its elapsed time
    and what the machine did meanwhile (``run_info.ended``) into ``data``, a PASS/FAIL
    line per target, ``data`` written to ``out_dir/json_name``, and the result
    ``bench/run.py`` takes (``markdown(data)`` the section's text)."""
    data['elapsed_s'] = time.monotonic() - started
    if 'machine' in data:
        data['machine'] = ended(data['machine'])
    for t in data['targets']:
        progress(f'{"PASS" if t["passed"] else "FAIL"} {t["name"]}: {t["detail"]}')
    text = markdown(data)
    write_json(Path(out_dir) / json_name, data)
    progress(f'{name}: wrote {Path(out_dir) / json_name} ({data["elapsed_s"]:.0f} s)')
    return {'name': name, 'markdown': text, 'targets': data['targets'], 'data': data}


def targets_markdown(targets) -> list[str]:
    """The '### Targets' block of a section: one PASS/FAIL line per target and a count."""
    lines = ['### Targets', '']
    lines += [f'- **{"PASS" if t["passed"] else "FAIL"}** {t["name"]}: {t["detail"]}'
              for t in targets]
    passed = sum(t['passed'] for t in targets)
    return lines + ['', f'{passed} of {len(targets)} targets pass.', '']

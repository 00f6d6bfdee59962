"""docs/DEMO.md: the thesis Table 4.1 analog of the latest ``make demo`` run, generated;
docs/DEMO_LINES.md: the same for the lines of robots, one section per cell
(``make demo CELL=line4``, ``CELL=line12``), each rewritten by its cell's run.

Per objective, the energy of our schedule — the optimized trajectories at the scheduled
times — against every task done time-optimally (Ruckig) through the same waypoints,
picking at the same moments, with and without the idle energy (holding still between
motions over the same horizon), and the change ours / time-optimal − 1. The page carries
the date, the commit and the machine of the run; the demo rewrites it whole, so it always
shows one run. A section of the lines' page adds what a line's run has to show beside the
table: the cost models the schedules used and whether each came from the cache of an
earlier run, the objects left unscheduled with the reason, and the clearance of the
published timelines.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class ObjectiveResult:
    """One objective's schedule, in J.

    Attributes:
        objective: Its name (``energy_loss``, ``energy_loss_shared_bus``).
        motion_energy_j: Σ over the scheduled tasks of their optimized energy.
        idle_energy_j: Holding still between those motions over the horizon.
        baseline_motion_energy_j, baseline_idle_energy_j: The time-optimal baseline's.
        scheduled: Objects scheduled.
        objects: Objects announced.
    """

    objective: str
    motion_energy_j: float
    idle_energy_j: float
    baseline_motion_energy_j: float
    baseline_idle_energy_j: float
    scheduled: int
    objects: int

    @property
    def change(self) -> float:
        """ours / time-optimal − 1, the motions alone (−0.25: a quarter less energy; NaN
        without a baseline)."""
        return _change(self.motion_energy_j, self.baseline_motion_energy_j)

    @property
    def change_with_idle(self) -> float:
        """(ours + idle) / (time-optimal + idle) − 1."""
        return _change(self.motion_energy_j + self.idle_energy_j,
                       self.baseline_motion_energy_j + self.baseline_idle_energy_j)


@dataclass(frozen=True)
class RunInfo:
    """When and where: ``date`` (e.g. ``2026-12-20 16:40 UTC``), ``commit``
    (``run_info.commit``), ``machine`` (``run_info.machine_line``), ``duration_s`` the
    run's wall-clock time, ``cell`` the cell's id."""

    date: str
    commit: str
    machine: str
    duration_s: float
    cell: str


@dataclass(frozen=True)
class ModelUse:
    """A cost model a schedule used: its ``objective``, ``label`` (the robots sharing it
    and the kind of task, ``robot1/robot2 from home``) and whether it was in the cache
    before the run (``from_cache``) or built by it."""

    objective: str
    label: str
    from_cache: bool


@dataclass(frozen=True)
class ClearanceResult:
    """The smallest distance of one objective's published timelines, in m: of a robot to
    itself and the cell's obstacles (``robot_*``) and between two robots (``pair_*``;
    ``pair_name`` like ``robot1-robot2``, ``pair_links`` the two closest parts);
    ``closer``: one of them is closer than ``margin_m`` beyond the solver's tolerance."""

    objective: str
    robot_m: float
    robot_name: str
    pair_m: float
    pair_name: str
    pair_links: str
    margin_m: float
    closer: bool


@dataclass(frozen=True)
class LineRun:
    """What a line's section shows beside the table: ``command`` that reproduces it,
    ``robots``, ``shared`` (the cell's ``scheduling.share_cost_models``), ``models``
    (ModelUse), ``unscheduled`` ((objective, object id, reason)), ``clearances``
    (ClearanceResult)."""

    command: str
    robots: int
    shared: bool
    models: tuple = ()
    unscheduled: tuple = ()
    clearances: tuple = ()


def _change(ours: float, theirs: float) -> float:
    return ours / theirs - 1.0 if theirs > 0 and math.isfinite(ours) else math.nan


def _percent(value: float) -> str:
    return f'{value:+.1%}' if math.isfinite(value) else '—'


def _table(results: list[ObjectiveResult]) -> list[str]:
    lines = [
        '| objective | ours | ours + idle | time-optimal | time-optimal + idle | change | '
        'change with idle | objects scheduled |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for r in results:
        lines.append(
            f'| {r.objective} | {r.motion_energy_j:.2f} | '
            f'{r.motion_energy_j + r.idle_energy_j:.2f} | {r.baseline_motion_energy_j:.2f} | '
            f'{r.baseline_motion_energy_j + r.baseline_idle_energy_j:.2f} | '
            f'{_percent(r.change)} | {_percent(r.change_with_idle)} | '
            f'{r.scheduled} of {r.objects} |')
    return lines


COLUMNS = ('ours: the optimized trajectories at the scheduled times; time-optimal: every task '
           'through the same joint waypoints by the time-optimal jerk-limited trajectory '
           '(Ruckig), picking at the same moments; idle: holding still between motions over '
           'the same horizon; change: ours / time-optimal − 1. A solve ends when it has '
           'converged; only one that has not by its wall-clock budget (the log says which) '
           'depends on the load of the machine.')


def _figures(figures) -> list[str]:
    """The lines of ``figures``, (caption, path relative to the page) pairs: each image
    with its caption below."""
    return [line for caption, path in figures
            for line in (f'![{caption}]({path})', '', f'*{caption}*', '')]


def _duration(seconds: float) -> str:
    minutes, seconds = divmod(round(seconds), 60)
    return f'{minutes} min {seconds} s'


def markdown(results: list[ObjectiveResult], run: RunInfo, figures=()) -> str:
    """The page: a header naming the run, the table, what the columns mean, and
    ``figures``, (caption, path relative to the page) pairs."""
    lines = [
        '# The demo (`make demo`)', '',
        f'Generated by `make demo` (`energy_planner/nodes/demo.py`) — do not edit by hand. '
        f'Cell `{run.cell}`; run of {run.date}, commit `{run.commit}`, '
        f'{_duration(run.duration_s)}.', '',
        run.machine, '',
        '## Thesis Table 4.1 analog [J]', '',
        *_table(results), '', COLUMNS, '',
        *_figures(figures),
    ]
    return '\n'.join(lines)


LINES_TITLE = '# Lines of robots (`make demo CELL=line4`, `CELL=line12`)'
LINES_INTRO = (
    'Generated by `make demo CELL=<cell>` (`energy_planner/nodes/demo.py`) — do not edit by '
    'hand. Each section is the latest run of its cell, rewritten by that run alone; the '
    'cells are described in [ROBOTS_AND_CELLS.md](ROBOTS_AND_CELLS.md#lines-of-4-and-12-robots). '
    'Cost models persist in `$ROS_HOME/energy_planner/`: a run after an earlier one of '
    'the same cell reuses its builds, and its wall time is then mostly the optimizations '
    'of the objects.')


def _begin(cell: str) -> str:
    return f'<!-- section {cell} -->'


def _end(cell: str) -> str:
    return f'<!-- end of section {cell} -->'


def line_section(results: list[ObjectiveResult], run: RunInfo, line: LineRun,
                 figures=()) -> str:
    """One cell's section of the lines' page (``write_section``): the run, the table, the
    cost models used, the objects left unscheduled and the clearances."""
    built = sum(not m.from_cache for m in line.models)
    per_objective = {}
    for m in line.models:
        per_objective.setdefault(m.objective, []).append(m)
    sharing = ('shared by the robots placed alike (`scheduling.share_cost_models: true`)'
               if line.shared else 'one per robot (`scheduling.share_cost_models: false`)')
    lines = [
        _begin(run.cell),
        f'## `{run.cell}`: {line.robots} robots', '',
        f'Reproduce: `{line.command}`. Run of {run.date}, commit `{run.commit}`, '
        f'{_duration(run.duration_s)} wall time.', '',
        run.machine, '',
        '### Thesis Table 4.1 analog [J]', '',
        *_table(results), '', COLUMNS, '',
        '### Cost models', '',
        f'C\\*(T) {sharing}: {len(line.models)} models for {len(per_objective)} objectives, '
        f'{built} built by this run, {len(line.models) - built} from the cache of an '
        f'earlier one.', '',
        '| objective | model | |', '|---|---|---|',
    ]
    for m in line.models:
        lines.append(f'| {m.objective} | {m.label} | '
                     f'{"from the cache" if m.from_cache else "built by this run"} |')
    lines += ['', '### Objects', '']
    if line.unscheduled:
        lines += ['Not scheduled:', '']
        lines += [f'- {objective}: `{object_id}`: {reason}'
                  for objective, object_id, reason in line.unscheduled]
    else:
        lines.append('Every object announced was scheduled by both objectives.')
    lines += ['', '### Clearance of the published timelines', '',
              'At every sample of the cell clock: each robot against itself and the cell\'s '
              'obstacles, and every pair of robots (neighbours share the space above the '
              'belts).', '',
              '| objective | closest robot to itself or an obstacle [m] | '
              'closest pair of robots [m] | margin [m] | |',
              '|---|---|---|---|---|']
    for c in line.clearances:
        lines.append(f'| {c.objective} | {c.robot_m:.4f} ({c.robot_name}) | '
                     f'{c.pair_m:.4f} ({c.pair_name}: {c.pair_links}) | {c.margin_m:g} | '
                     f'{"CLOSER THAN THE MARGIN" if c.closer else "clear"} |')
    lines += ['', *_figures(figures), _end(run.cell)]
    return '\n'.join(lines)


def write_section(path: str | Path, cell: str, section: str) -> None:
    """Put ``section`` (``line_section``) as ``cell``'s into the page at ``path``: in
    place of the cell's earlier one, or after the others; the other cells' sections
    stay as they are."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sections = {}
    if path.is_file():
        text = path.read_text()
        for chunk in text.split('<!-- section ')[1:]:
            name = chunk.split(' -->', 1)[0]
            end = chunk.find(_end(name))
            if end >= 0:
                sections[name] = '<!-- section ' + chunk[:end] + _end(name)
    sections[cell] = section
    path.write_text('\n\n'.join([LINES_TITLE, LINES_INTRO, *sections.values()]) + '\n')


def write(path: str | Path, results: list[ObjectiveResult], run: RunInfo,
          figures=()) -> None:
    """Rewrite the page at ``path`` (its directory created); ``figures`` as for
    ``markdown``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(markdown(results, run, figures))

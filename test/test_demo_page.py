"""docs/DEMO.md, the generated Table 4.1 analog of ``make demo`` (energy_planner.demo_page),
on made-up figures."""
import dataclasses
import math

import pytest

from energy_planner import demo_page
from energy_planner.demo_page import ObjectiveResult, RunInfo

RUN = RunInfo(date='2026-12-20 16:40 UTC', commit='abc1234', duration_s=1445.0,
              machine='Machine: 2 CPUs (nproc), Test CPU; 1-min load average at start 0.50.',
              cell='pick_and_place')
LOSS = ObjectiveResult('energy_loss', 900.0, 300.0, 1200.0, 400.0, 6, 6)
BUS = ObjectiveResult('energy_loss_shared_bus', 700.0, 350.0, 1000.0, 400.0, 5, 6)


def _row(text: str, objective: str) -> list[str]:
    """The objective's row of the first table (Table 4.1; a line's page has more)."""
    line = next(line for line in text.splitlines() if line.startswith(f'| {objective} |'))
    return [cell.strip() for cell in line.strip('|').split('|')]


def test_the_change_is_ours_over_the_time_optimal_baseline_less_one():
    assert LOSS.change == pytest.approx(900.0 / 1200.0 - 1.0)
    assert LOSS.change_with_idle == pytest.approx(1200.0 / 1600.0 - 1.0)
    nothing = ObjectiveResult('effort', 0.0, 0.0, 0.0, 0.0, 0, 6)
    assert math.isnan(nothing.change) and math.isnan(nothing.change_with_idle)


def test_the_page_names_the_run_and_tabulates_every_objective():
    text = demo_page.markdown([LOSS, BUS], RUN)
    for needle in ('2026-12-20 16:40 UTC', '`abc1234`', 'Test CPU', '`pick_and_place`',
                   '24 min 5 s', 'do not edit by hand'):
        assert needle in text
    assert _row(text, 'energy_loss') == ['energy_loss', '900.00', '1200.00', '1200.00',
                                         '1600.00', '-25.0%', '-25.0%', '6 of 6']
    assert _row(text, 'energy_loss_shared_bus') == [
        'energy_loss_shared_bus', '700.00', '1050.00', '1000.00', '1400.00', '-30.0%',
        '-25.0%', '5 of 6']


def test_a_schedule_without_a_baseline_shows_no_change():
    text = demo_page.markdown([ObjectiveResult('energy_loss', 0.0, 10.0, 0.0, 10.0, 0, 6)],
                              RUN)
    assert _row(text, 'energy_loss')[5:7] == ['—', '+0.0%']


def test_write_keeps_only_the_latest_run(tmp_path):
    page = tmp_path / 'docs' / 'DEMO.md'
    demo_page.write(page, [LOSS], RUN)
    later = RunInfo('2026-12-21 09:00 UTC', 'def5678', RUN.machine, 600.0, RUN.cell)
    demo_page.write(page, [BUS], later)
    text = page.read_text()
    assert 'def5678' in text and 'abc1234' not in text
    assert '| energy_loss_shared_bus |' in text and '| energy_loss |' not in text


def test_the_figures_are_embedded_with_their_captions():
    text = demo_page.markdown([LOSS], RUN, [('energy_loss: the Gantt chart', 'demo_gantt.png')])
    assert '![energy_loss: the Gantt chart](demo_gantt.png)' in text


def test_the_demo_copies_the_first_objective_s_figures_beside_the_page(tmp_path):
    from energy_planner.nodes.demo import OBJECTIVES, page_figures
    out, docs = tmp_path / 'out', tmp_path / 'docs'       # docs/ made for the figures
    out.mkdir()
    (out / f'{OBJECTIVES[0]}_gantt.png').write_bytes(b'gantt')
    (out / f'{OBJECTIVES[1]}_gantt.png').write_bytes(b'other')
    figures = page_figures(out, docs)
    assert [path for _, path in figures] == ['demo_gantt.png']     # no timelines written
    assert (docs / 'demo_gantt.png').read_bytes() == b'gantt'


# --- the lines' page (docs/DEMO_LINES.md): one section per cell --------------------------

LINE = demo_page.LineRun(
    command='make demo CELL=line4', robots=4, shared=True,
    models=(demo_page.ModelUse('energy_loss', 'robot1/robot2/robot3/robot4 from home', True),
            demo_page.ModelUse('energy_loss', 'robot1/robot2/robot3/robot4 from place', False)),
    unscheduled=(('energy_loss_shared_bus', 'object7', 'left every picking area'),),
    clearances=(demo_page.ClearanceResult('energy_loss', 0.0203, 'robot2', 0.41,
                                          'robot2-robot3', 'wrist_3 / wrist_3', 0.02, False),))


def _line_run(cell: str, commit: str) -> RunInfo:
    return RunInfo('2026-12-20 18:00 UTC', commit, RUN.machine, 754.0, cell)


def test_a_line_s_section_names_its_command_its_models_and_what_it_left_unscheduled():
    text = demo_page.line_section([LOSS, BUS], _line_run('line4', 'abc1234'), LINE)
    for needle in ('`make demo CELL=line4`', '12 min 34 s wall time', '4 robots',
                   'share_cost_models: true', '2 models for 1 objectives, 1 built by this '
                   'run, 1 from the cache', '`object7`: left every picking area',
                   '0.4100 (robot2-robot3: wrist_3 / wrist_3)'):
        assert needle in text
    assert _row(text, 'energy_loss') == ['energy_loss', '900.00', '1200.00', '1200.00',
                                         '1600.00', '-25.0%', '-25.0%', '6 of 6']
    complete = dataclasses.replace(LINE, unscheduled=())
    assert 'Every object announced was scheduled' in demo_page.line_section(
        [LOSS], _line_run('line4', 'abc1234'), complete)


def test_write_section_replaces_its_cell_s_section_and_keeps_the_others(tmp_path):
    page = tmp_path / 'docs' / 'DEMO_LINES.md'
    for cell, commit in (('line4', 'aaa1111'), ('line12', 'bbb2222'), ('line4', 'ccc3333')):
        run = _line_run(cell, commit)
        demo_page.write_section(page, cell, demo_page.line_section([LOSS], run, LINE))
    text = page.read_text()
    assert 'aaa1111' not in text and 'bbb2222' in text and 'ccc3333' in text
    assert text.count('## `line4`') == 1 and text.count('## `line12`') == 1
    assert text.index('## `line4`') < text.index('## `line12`')   # where it was
    assert text.startswith(demo_page.LINES_TITLE) and text.count(demo_page.LINES_TITLE) == 1


def test_a_line_s_figures_are_named_after_its_cell(tmp_path):
    from energy_planner.nodes.demo import OBJECTIVES, page_figures
    out, docs = tmp_path / 'out', tmp_path / 'docs'
    out.mkdir()
    for kind in ('gantt', 'timelines'):
        (out / f'{OBJECTIVES[0]}_{kind}.png').write_bytes(kind.encode())
    figures = page_figures(out, docs, prefix='demo_line4_', kinds=('gantt',))
    assert [path for _, path in figures] == ['demo_line4_gantt.png']
    assert not (docs / 'demo_gantt.png').exists()      # the pick-and-place page's stay

"""The ``energy-planner`` command line: exit codes, the report, the JSON file, the plot.

Runs ``cli.main`` in-process on the shipped reference problems
(``config/problems/reference.yaml``), with a coarse discretization so that each plan takes a fraction of a second.
"""
import dataclasses
import json
import math
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import yaml

from energy_planner import cli
from energy_planner.cli import common, plan
from energy_planner.resources import config_file
from energy_planner.trajectory.comparison import BaselineComparison
from energy_planner.trajectory.problem import Duration, SolverOptions

REPO = Path(__file__).resolve().parent.parent
PROBLEM = 'P1-effort-fixed'
FAST = ['--control-points', '3', '--quadrature-points', '12']
OPTIONS = SolverOptions(interior_control_points=3, quadrature_points=12)
JSON_KEYS = {'id', 'success', 'message', 'objective', 'cost', 'duration', 'solve_time_s',
             'iterations', 'start', 'waypoint_times', 'limits', 'baseline',
             't', 'q', 'qd', 'qdd', 'tau'}
LIMIT_KEYS = {'torque', 'velocity', 'acceleration', 'position'}


@pytest.fixture(scope='module')
def problems():
    return config_file('problems', 'reference')


@pytest.fixture(scope='module')
def poses(problems):
    return {k: np.array(v) for k, v in yaml.safe_load(problems.read_text())['poses'].items()}


@pytest.fixture(scope='module')
def reference(problems):
    """The same plan and comparison made through the core directly."""
    from energy_planner.problem_file import load_problem_file
    from energy_planner.trajectory.comparison import compare
    from energy_planner.trajectory.optimizer import plan
    problem = load_problem_file(problems).problems[PROBLEM].problem(OPTIONS)
    result = plan(problem)
    assert result.success, result.message
    return problem, result, compare(problem, result)


@pytest.fixture(scope='module')
def planned(problems, tmp_path_factory):
    """One successful run with --json and --plot: (exit code, stdout, JSON, plot path)."""
    out = tmp_path_factory.mktemp('planned')
    json_path, plot_path = out / 'p1.json', out / 'p1.png'
    capture = _Capture()
    with capture:
        # By its shipped name, as the README does.
        code = cli.main(['plan', 'reference', '--id', PROBLEM, *FAST,
                         '--json', str(json_path), '--plot', str(plot_path)])
    return code, capture.stdout, json.loads(json_path.read_text()), plot_path


class _Capture:
    """capsys is function-scoped; module fixtures capture by hand."""

    def __enter__(self):
        import io
        self._stdout, sys.stdout = sys.stdout, io.StringIO()
        return self

    def __exit__(self, *exc):
        self.stdout = sys.stdout.getvalue()
        sys.stdout = self._stdout


def _env():
    return {**os.environ, 'PYTHONPATH': str(REPO)}


def _run(capsys, *argv):
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# --- a successful plan ------------------------------------------------------------------

def test_success_exits_0_and_reports_the_plan(planned, reference):
    code, stdout, _, _ = planned
    _, result, comparison = reference
    assert code == 0
    assert 'status         success' in stdout
    assert f'{result.cost:.6g}' in stdout
    # ours/Ruckig at equal duration, as the report computes it.
    assert f'{result.cost / comparison.equal_duration_cost:.3f}' in stdout
    assert 'limit ratios' in stdout and 'boundary error' in stdout


def test_json_has_exactly_the_documented_keys(planned):
    document = planned[2]
    assert set(document) == JSON_KEYS
    assert set(document['limits']) == LIMIT_KEYS
    assert set(document['baseline']) == {f.name for f in
                                         dataclasses.fields(BaselineComparison)}
    assert document['id'] == PROBLEM and document['success'] is True
    assert document['objective'] == 'effort'


def test_json_arrays_have_consistent_shapes(planned):
    document = planned[2]
    n = len(document['t'])
    assert n > 2
    for key in ('q', 'qd', 'qdd', 'tau'):
        array = np.array(document[key])
        assert array.shape == (n, 6), key


def test_json_samples_span_the_duration_at_the_sample_period(planned):
    document = planned[2]
    t = np.array(document['t'])
    assert document['duration'] == pytest.approx(2.0)
    assert t[0] == 0.0
    assert t[-1] == document['duration']
    np.testing.assert_allclose(np.diff(t), plan.DEFAULT_SAMPLE_PERIOD_S, rtol=0, atol=1e-12)
    assert document['waypoint_times'] == pytest.approx([0.0, 2.0])


def test_json_starts_and_ends_at_the_poses_at_rest(planned, poses):
    document = planned[2]
    q, qd, qdd = (np.array(document[k]) for k in ('q', 'qd', 'qdd'))
    np.testing.assert_allclose(q[0], poses['A'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(q[-1], poses['B'], rtol=0, atol=1e-9)
    for end in (0, -1):
        np.testing.assert_allclose(qd[end], 0.0, atol=1e-9)
        np.testing.assert_allclose(qdd[end], 0.0, atol=1e-9)


def test_json_derivatives_match_finite_differences(planned):
    """qd and qdd are the derivatives of q and qd (not swapped, not scaled): central
    differences at the 2 ms period agree to within the curvature term. q̈ is piecewise
    linear with kinks at the knots, so the central difference of q̇ over a kink is off by
    at most the change of q̈ over one period."""
    document = planned[2]
    t = np.array(document['t'])
    q, qd, qdd = (np.array(document[k]) for k in ('q', 'qd', 'qdd'))
    inner = slice(1, -1)
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[inner], qd[inner], atol=1e-4)
    np.testing.assert_allclose(np.gradient(qd, t, axis=0)[inner], qdd[inner],
                               atol=np.abs(np.diff(qdd, axis=0)).max())
    assert np.abs(qd).max() > 1.0 and np.abs(qdd).max() > 5.0    # the check has teeth


def test_json_figures_equal_the_core_result(planned, reference):
    document = planned[2]
    _, result, comparison = reference
    assert document['cost'] == pytest.approx(result.cost, rel=1e-9)
    assert document['iterations'] == result.iterations
    assert document['start'] == result.start == 'default guess'
    assert document['limits'] == pytest.approx(dataclasses.asdict(result.limits), rel=1e-9)
    for name, value in dataclasses.asdict(comparison).items():
        assert document['baseline'][name] == (pytest.approx(value, rel=1e-9)
                                              if isinstance(value, float) else value), name


def test_json_torques_are_the_trajectory_s(planned, reference, poses):
    """τ at rest is gravity's, and ∫τᵀτ dt over the JSON samples reproduces the cost (the
    referee integrates its own 2001 samples, hence the tolerance)."""
    document = planned[2]
    robot = reference[0].robot
    tau, t = np.array(document['tau']), np.array(document['t'])
    np.testing.assert_allclose(tau[0], robot.gravity_torque(poses['A']), atol=1e-6)
    np.testing.assert_allclose(tau[-1], robot.gravity_torque(poses['B']), atol=1e-6)
    effort = np.trapezoid(np.sum(tau * tau, axis=1), t)
    assert effort == pytest.approx(document['cost'], rel=1e-3)


def test_plot_writes_a_png_with_content(planned):
    from matplotlib.image import imread
    path = planned[3]
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    image = imread(path)
    assert image.shape[0] > 400 and image.shape[1] > 400
    # Not a blank canvas: many distinct colors (six joints, limits, text).
    assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 50


def test_last_sample_is_the_duration_when_the_period_does_not_divide_it(problems, tmp_path,
                                                                         capsys):
    path = tmp_path / 'p.json'
    code, _, _ = _run(capsys, 'plan', str(problems), '--id', PROBLEM, *FAST, '--no-baseline',
                      '--sample-period', '0.003', '--json', str(path))
    assert code == 0
    t = np.array(json.loads(path.read_text())['t'])
    steps = np.diff(t)
    assert t[-1] == 2.0
    assert len(t) == 668                    # 0, 0.003, …, 1.998, 2.0
    np.testing.assert_allclose(steps[:-1], 0.003, rtol=0, atol=1e-12)
    assert 0.0 < steps[-1] <= 0.003


@pytest.mark.parametrize('duration, period, expected', [
    (2.0, 0.002, 1001), (2.0, 0.003, 668), (0.001, 0.002, 2), (1.0, 1.0, 2),
    (0.3, 0.1, 4),                          # 0.3 / 0.1 = 2.9999999999999996
])
def test_sample_times(duration, period, expected):
    t = plan.sample_times(duration, period)
    assert len(t) == expected
    assert t[0] == 0.0 and t[-1] == duration
    assert np.all(np.diff(t) > 0)
    assert np.all(np.diff(t) <= period * (1 + 1e-9))


def test_no_baseline_gives_null_and_no_ruckig_line(problems, tmp_path, capsys):
    path = tmp_path / 'p.json'
    code, out, _ = _run(capsys, 'plan', str(problems), '--id', PROBLEM, *FAST, '--no-baseline',
                        '--json', str(path))
    assert code == 0
    assert json.loads(path.read_text())['baseline'] is None
    assert 'baseline' not in out and 'Ruckig' not in out


def test_given_duration_overrides_the_file(problems, tmp_path, capsys):
    path = tmp_path / 'p.json'
    code, _, _ = _run(capsys, 'plan', str(problems), '--id', PROBLEM, *FAST, '--no-baseline',
                      '--duration', '2.5', '--json', str(path))
    assert code == 0
    document = json.loads(path.read_text())
    assert document['duration'] == pytest.approx(2.5)
    assert document['t'][-1] == document['duration']


def test_free_duration_lets_the_optimizer_choose(problems, tmp_path, capsys):
    path = tmp_path / 'p.json'
    code, _, _ = _run(capsys, 'plan', str(problems), '--id', PROBLEM, *FAST, '--no-baseline',
                      '--duration', 'free', '--json', str(path))
    assert code == 0
    document = json.loads(path.read_text())
    # The file says 2.0 s; the effort optimum of P1 with a free duration is elsewhere.
    assert abs(document['duration'] - 2.0) > 0.05
    assert document['t'][-1] == document['duration']


def test_duration_argument_parsing():
    assert common.duration_argument('free') == Duration.free()
    assert common.duration_argument('2.5') == Duration.given(2.5)


# --- a failed plan ----------------------------------------------------------------------

def test_too_short_duration_exits_1_with_infeasible_status(problems, tmp_path, capsys):
    path = tmp_path / 'p.json'
    code, out, err = _run(capsys, 'plan', str(problems), '--id', PROBLEM, *FAST,
                          '--duration', '0.1', '--json', str(path))
    assert code == 1
    assert 'status         infeasible' in out
    document = json.loads(path.read_text())
    assert set(document) == JSON_KEYS
    assert document['success'] is False
    assert document['cost'] is None and document['limits'] is None
    assert document['baseline']['available'] is False
    for key in ('t', 'q', 'qd', 'qdd', 'tau', 'waypoint_times'):
        assert document[key] == [], key


# --- bad input --------------------------------------------------------------------------

def test_unknown_id_exits_2_and_lists_the_ids(problems, capsys):
    code, out, err = _run(capsys, 'plan', str(problems), '--id', 'P99')
    assert code == 2
    assert err.startswith('error: ') and "'P99'" in err
    for problem_id in yaml.safe_load(problems.read_text())['problems']:
        assert problem_id['id'] in err
    assert out == ''


def _without_motors(problems, tmp_path):
    data = yaml.safe_load(problems.read_text())
    del data['motors']
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def test_missing_key_exits_2_naming_it(problems, tmp_path, capsys):
    code, _, err = _run(capsys, 'plan', str(_without_motors(problems, tmp_path)),
                        '--id', PROBLEM)
    assert code == 2
    assert err.startswith('error: ') and 'motors' in err and 'bad.yaml' in err


def test_shape_the_loader_does_not_check_exits_2(problems, tmp_path, capsys):
    data = yaml.safe_load(problems.read_text())
    data['problems'][0]['payload'] = {'com': [0.0, 0.0, 0.0]}        # no mass
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    code, _, err = _run(capsys, 'plan', str(path), '--id', PROBLEM)
    assert code == 2
    assert err.startswith('error: ') and 'mass' in err


@pytest.mark.parametrize('argv, needle', [
    (['--control-points', '0'], 'interior_control_points'),
    (['--sample-period', '0'], '--sample-period'),
    (['--duration', 'soon'], '--duration'),
    (['--duration', '-1'], '--duration'),
])
def test_invalid_options_exit_2(problems, capsys, argv, needle):
    code, _, err = _run(capsys, 'plan', str(problems), '--id', PROBLEM, *argv)
    assert code == 2
    assert needle in err


def test_unreadable_file_exits_2(tmp_path, capsys):
    code, _, err = _run(capsys, 'plan', str(tmp_path / 'missing.yaml'), '--id', PROBLEM)
    assert code == 2
    assert err.startswith('error: ') and 'missing.yaml' in err


def test_an_unknown_shipped_name_exits_2_listing_the_shipped_files(capsys):
    code, _, err = _run(capsys, 'plan', 'referenc', '--id', PROBLEM)
    assert code == 2
    assert err.startswith("error: referenc: no shipped problem file of that name")
    assert 'reference' in err and 'ur10_demo' in err


def test_subprocess_bad_input_exits_2_without_traceback(problems, tmp_path):
    completed = subprocess.run(
        [sys.executable, '-m', 'energy_planner.cli', 'plan',
         str(_without_motors(problems, tmp_path)), '--id', PROBLEM],
        capture_output=True, text=True, timeout=120, cwd=REPO,
        env=_env())
    assert completed.returncode == 2, completed.stderr
    assert 'Traceback' not in completed.stderr
    assert completed.stderr.startswith('error: ') and 'motors' in completed.stderr


def test_cli_imports_no_ros():
    script = ('import sys, energy_planner.cli, energy_planner.plots\n'
              'leaked = [m for m in sys.modules if m.startswith(("rclpy", "energy_planner_msgs",'
              ' "trajectory_msgs", "geometry_msgs"))]\n'
              'assert not leaked, leaked\n')
    completed = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                               timeout=120, cwd=REPO, env=_env())
    assert completed.returncode == 0, completed.stderr


# --- demo -------------------------------------------------------------------------------

@pytest.mark.parametrize('argv, out, results, section, returned, code', [
    (['demo'], Path('out'), None, False, None, 0),
    (['demo', '--out', 'elsewhere', '--results', 'docs/DEMO.md'], Path('elsewhere'),
     Path('docs/DEMO.md'), False, 3, 3),
    (['demo', '--cell', 'line4', '--out', 'out/line4', '--results', 'docs/DEMO_LINES.md',
      '--section'], Path('out/line4'), Path('docs/DEMO_LINES.md'), True, None, 0),
])
def test_demo_passes_out_to_the_demo_module(monkeypatch, argv, out, results, section,
                                            returned, code):
    calls = []
    fake = types.ModuleType('energy_planner.nodes.demo')
    fake.run = lambda args: calls.append(args) or returned
    monkeypatch.setitem(sys.modules, 'energy_planner.nodes.demo', fake)
    assert cli.main(argv) == code
    assert len(calls) == 1 and calls[0].out == out and calls[0].results == results
    assert calls[0].section is section


def test_verbose_is_accepted_before_and_after_the_command(monkeypatch):
    seen = []
    fake = types.ModuleType('energy_planner.nodes.demo')
    fake.run = lambda args: seen.append(args.verbose)
    monkeypatch.setitem(sys.modules, 'energy_planner.nodes.demo', fake)
    assert cli.main(['--verbose', 'demo']) == 0
    assert cli.main(['demo', '--verbose']) == 0
    assert cli.main(['demo']) == 0
    assert seen == [True, True, False]


def test_demo_takes_no_other_arguments(capsys):
    assert cli.main(['demo', '--id', 'P1']) == 2
    assert 'unrecognized arguments' in capsys.readouterr().err


def test_nan_is_written_as_null():
    assert plan.json_number(math.nan) is None
    assert plan.json_number(1.5) == 1.5


def test_plot_rejects_torques_of_the_wrong_shape(tmp_path, ur10):
    from energy_planner.plots import plot_trajectory
    from energy_planner.trajectory.evaluate import SampledTrajectory
    t = np.linspace(0.0, 1.0, 5)
    zeros = np.zeros((5, ur10.dof))
    with pytest.raises(ValueError, match='tau'):
        plot_trajectory(ur10, SampledTrajectory(t, zeros, zeros, zeros), zeros[:, :3],
                        tmp_path / 'x.png')
    assert not (tmp_path / 'x.png').exists()


def test_max_control_points_refines_the_plan_and_the_report_says_how_far(capsys):
    code, out, _ = _run(capsys, 'plan', 'reference', '--id', PROBLEM, '--time-budget', '60',
                        '--max-control-points', '8')
    assert code == 0
    assert 'spline         8 interior control points per sector and joint, ' \
           'chebyshev-lobatto knots' in out
    code, _, err = _run(capsys, 'plan', 'reference', '--id', PROBLEM, '--control-points', '8',
                        '--max-control-points', '6')
    assert code == 2 and 'options.max_interior_control_points' in err

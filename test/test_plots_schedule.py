"""Figures of a cell's schedule: Gantt chart, joint timelines, C*(T) curves."""
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.image import imread

from energy_planner.plots import plot_cost_curves, plot_gantt, plot_timelines
from energy_planner.scheduling.cost_model import CostSample, ModelForm, fit

ROBOTS = ['ur10_a', 'ur10_b', 'ur10_c']
JOINTS = ['shoulder_pan', 'shoulder_lift', 'elbow', 'wrist_1', 'wrist_2', 'wrist_3']


def task(robot, object_id, start, finish, pick):
    return SimpleNamespace(robot=robot, object_id=object_id, start_s=start, finish_s=finish,
                           pick_time_s=pick)


TASKS = [task(0, 'box0', 0.5, 2.5, 1.4), task(1, 'box1', 1.0, 3.2, 2.0),
         task(0, 'box2', 3.0, 5.5, 4.1), task(2, 'box3', 2.0, 4.0, 3.1),
         task(np.int64(1), 'box4', 4.0, 6.0, 5.2)]
WINDOWS = {(0, 'box0'): (0.0, 1.2), (1, 'box1'): (0.4, 1.8), (0, 'box2'): (2.6, 3.9),
           (2, 'box3'): (1.5, 2.8), (1, 'box4'): (3.5, 4.8)}


def timeline(t0, n, phase):
    t = np.linspace(t0, t0 + 6.0, n)
    q = np.sin(t[:, None] + phase + np.arange(6)[None, :])
    return SimpleNamespace(t=t, q=q, qd=np.cos(t[:, None] + phase + np.arange(6)[None, :]))


def model(scale):
    samples = [CostSample(T, scale * (40.0 / T ** 3 + 8.0 * T), scale * (-120.0 / T ** 4 + 8.0))
               for T in (0.8, 1.2, 1.8, 2.5)]
    return fit(ModelForm.EFFORT, samples)


def assert_png(path, width, height):
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    image = imread(path)
    assert image.shape[:2] == (height, width)
    # not a blank canvas: bars, lines, text
    assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 30


@pytest.mark.parametrize('windows', [None, WINDOWS])
def test_gantt_is_a_png_of_its_size(tmp_path, windows):
    path = plot_gantt(TASKS, tmp_path / 'gantt.png', robot_names=ROBOTS, windows=windows,
                      title='schedule')
    assert path == tmp_path / 'gantt.png'
    assert_png(path, 1000, int(round(100 * (1.5 + 0.75 * len(ROBOTS)))))


def test_gantt_of_no_tasks_is_an_empty_chart(tmp_path):
    assert_png(plot_gantt([], tmp_path / 'empty.png', robot_names=['ur10']), 1000, 225)


@pytest.mark.parametrize('tasks, windows, robots, match', [
    ([task(3, 'box0', 0.0, 1.0, 0.5)], None, ROBOTS, r'tasks\[0\]\.robot = 3 is out of range'),
    ([task(-1, 'box0', 0.0, 1.0, 0.5)], None, ROBOTS, r'tasks\[0\]\.robot'),
    ([task(0.5, 'box0', 0.0, 1.0, 0.5)], None, ROBOTS, r'tasks\[0\]\.robot must be an int'),
    (TASKS[:1] + [task(1, 'box1', 2.0, 1.0, 1.5)], None, ROBOTS, r'tasks\[1\] finishes'),
    ([task(0, 'box0', 0.0, np.nan, 0.5)], None, ROBOTS, r'tasks\[0\] has a time'),
    (TASKS, {(5, 'box0'): (0.0, 1.0)}, ROBOTS, r'windows\[\(5, .box0.\)\]: robot 5'),
    (TASKS, {(0, 'box0'): (2.0, 1.0)}, ROBOTS, r'windows\[.*is not an interval'),
    (TASKS, {'box0': (0.0, 1.0)}, ROBOTS, r'windows keys'),
    ([], None, [], 'robot_names'),
])
def test_gantt_rejects_bad_input(tmp_path, tasks, windows, robots, match):
    with pytest.raises(ValueError, match=match):
        plot_gantt(tasks, tmp_path / 'bad.png', robot_names=robots, windows=windows)
    assert not (tmp_path / 'bad.png').exists()


def test_timelines_are_a_png_of_their_size(tmp_path):
    timelines = {'ur10_a': timeline(0.0, 300, 0.0), 'ur10_b': timeline(0.5, 211, 1.0)}
    bounds = {'ur10_a': [(0.5, 2.5), (3.0, 5.5)], 'ur10_b': [(1.0, 3.2)]}
    path = plot_timelines(timelines, tmp_path / 'timelines.png', joint_names=JOINTS,
                          task_bounds=bounds, title='Fig. 4.7')
    assert_png(path, 1200, 100 + 250 * len(timelines))


def test_timeline_of_one_sample_and_no_bounds_still_plots(tmp_path):
    path = plot_timelines({'ur10': timeline(1.0, 1, 0.0)}, tmp_path / 'one.png',
                          joint_names=JOINTS)
    assert_png(path, 1200, 350)


@pytest.mark.parametrize('change, match', [
    (lambda tl: setattr(tl['ur10_b'], 'q', tl['ur10_b'].q[:-1]), r"timelines\['ur10_b'\]\.q"),
    (lambda tl: setattr(tl['ur10_a'], 'qd', tl['ur10_a'].qd[:, :5]),
     r"timelines\['ur10_a'\]\.qd must have shape \(300, 6\)"),
    (lambda tl: setattr(tl['ur10_a'], 't', tl['ur10_a'].t[:, None]), r"timelines\['ur10_a'\]\.t"),
    (lambda tl: tl.clear(), 'timelines must hold'),
])
def test_timelines_reject_bad_shapes(tmp_path, change, match):
    timelines = {'ur10_a': timeline(0.0, 300, 0.0), 'ur10_b': timeline(0.5, 211, 1.0)}
    change(timelines)
    with pytest.raises(ValueError, match=match):
        plot_timelines(timelines, tmp_path / 'bad.png', joint_names=JOINTS)


def test_timelines_reject_bad_names(tmp_path):
    timelines = {'ur10_a': timeline(0.0, 300, 0.0)}
    with pytest.raises(ValueError, match=r'timelines\[.ur10_a.\]\.q .*joint_names'):
        plot_timelines(timelines, tmp_path / 'bad.png', joint_names=JOINTS[:5])
    with pytest.raises(ValueError, match=r"task_bounds .*\['ur10_z'\]"):
        plot_timelines(timelines, tmp_path / 'bad.png', joint_names=JOINTS,
                       task_bounds={'ur10_z': [(0.0, 1.0)]})


def test_cost_curves_are_a_png_of_their_size(tmp_path):
    curves = [('ur10_a · box0', model(1.0)), ('ur10_b · box0', model(1.3)),
              ('ur10_a · box1', model(0.7))]
    path = plot_cost_curves(curves, tmp_path / 'curves.png', unit='N² m² s', title='C*(T)')
    assert_png(path, 800, 500)


@pytest.mark.parametrize('curves, match', [
    ([], 'curves must hold'),
    ([('only a label',)], r'curves\[0\] must be a \(label, model\) pair'),
    ([('a', model(1.0)), ('b', SimpleNamespace(t_min_s=2.0, t_max_s=1.0, samples=()))],
     r'curves\[1\] \(b\).*not an interval'),
])
def test_cost_curves_reject_bad_input(tmp_path, curves, match):
    with pytest.raises(ValueError, match=match):
        plot_cost_curves(curves, tmp_path / 'bad.png')


def test_cost_curves_reject_a_model_of_the_wrong_shape(tmp_path):
    class Scalar:
        t_min_s, t_max_s, samples = 1.0, 2.0, ()

        def __call__(self, t):
            return 1.0

    with pytest.raises(ValueError, match=r'curves\[0\] \(flat\): the model gave shape'):
        plot_cost_curves([('flat', Scalar())], tmp_path / 'bad.png')

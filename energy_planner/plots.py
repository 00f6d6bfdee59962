"""Figures: a planned trajectory (thesis Fig. 3.6 and 3.8), a cost model (Fig. 4.4), a
base placement (Fig. 3.13), and of a cell's schedule: its Gantt chart, the robots' joint
timelines (Fig. 4.7) and the C*(T) models it chose from.

Rendered off-screen with matplotlib's Agg canvas on a ``Figure`` of its own: no pyplot,
so no display is needed, the caller's pyplot backend and open figures are left alone,
and nothing stays registered after saving.
"""
from __future__ import annotations

import math
import operator
from pathlib import Path

import numpy as np
import pinocchio as pin
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from energy_planner.robot import Robot
from energy_planner.trajectory.evaluate import SampledTrajectory

ROW_LABELS = ('q [rad]', 'q̇ [rad/s]', 'q̈ [rad/s²]', 'τ [N m]')


def plot_trajectory(robot: Robot, samples: SampledTrajectory, tau: np.ndarray,
                    path: str | Path, *, waypoint_times=None, title: str = '') -> Path:
    """Save a 4-row figure of q, q̇, q̈ and τ over t, one line per joint.

    Each joint's limits are dashed lines in its color: position_min and position_max for
    q, ±velocity, ±acceleration and ±torque for the others. Waypoint passing times are
    vertical dotted lines.

    Args:
        robot: Its joint names label the lines; its limits are drawn.
        samples: The trajectory, arrays of shape (N, dof).
        tau: Joint torques at the samples, shape (N, dof) [N m].
        path: Output file; the format follows its suffix (e.g. ``.png``).
        waypoint_times: Passing times [s], shape (W,), or None.
        title: Figure title.

    Returns:
        ``path`` as a Path.

    Raises:
        ValueError: if the shapes do not agree with the robot.
    """

    tau = np.asarray(tau, dtype=float)
    if samples.dof != robot.dof:
        raise ValueError(f'the trajectory has {samples.dof} joints, the robot has {robot.dof}')
    if tau.shape != samples.q.shape:
        raise ValueError(f'tau must have shape {samples.q.shape}, got {tau.shape}')
    limits = robot.limits
    rows = (
        (samples.q, limits.position_min, limits.position_max),
        (samples.qd, -limits.velocity, limits.velocity),
        (samples.qdd, -limits.acceleration, limits.acceleration),
        (tau, -limits.torque, limits.torque),
    )
    figure = Figure(figsize=(10.0, 11.0), layout='constrained')
    FigureCanvasAgg(figure)
    axes = figure.subplots(len(rows), 1, sharex=True)
    colors = [f'C{j % 10}' for j in range(robot.dof)]
    for ax, (values, lower, upper), label in zip(axes, rows, ROW_LABELS):
        for j in range(robot.dof):
            ax.plot(samples.t, values[:, j], color=colors[j], linewidth=1.4,
                    label=robot.joint_names[j])
            for bound in (lower[j], upper[j]):
                ax.axhline(bound, color=colors[j], linestyle='--', linewidth=0.8, alpha=0.6)
        for t in () if waypoint_times is None else np.asarray(waypoint_times, dtype=float):
            ax.axvline(t, color='0.3', linestyle=':', linewidth=1.0)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel('t [s]')
    axes[-1].set_xlim(samples.t[0], samples.t[-1])
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc='outside right upper', title='joint (-- limits)')
    if title:
        figure.suptitle(title)
    path = Path(path)
    figure.savefig(path, dpi=100)
    return path


def plot_cost_model(model, path: str | Path, *, sweep=(), unit: str = '',
                    title: str = '') -> Path:
    """Save C*(T) of a cost model (thesis Fig. 4.4): the fitted curve over [T₁, T₄] and
    a little beyond, its samples with their slopes, T₁ and T₄ dashed, and optionally
    directly optimized points ``sweep`` = [(T, C*), …] for comparison.

    Returns:
        ``path`` as a Path.
    """
    figure = Figure(figsize=(8.0, 5.0), layout='constrained')
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    span = model.t_max_s - model.t_min_s
    t = np.linspace(model.t_min_s, model.t_max_s + 0.15 * span, 300)
    ax.plot(t, model(t), color='C3', label='model C(T)')
    for sample in model.samples:
        half = 0.04 * span
        ax.plot([sample.time_s - half, sample.time_s + half],
                [sample.cost - half * sample.slope, sample.cost + half * sample.slope],
                color='k', linewidth=1.0)
    ax.plot([s.time_s for s in model.samples], [s.cost for s in model.samples], 'ko',
            label='optimized samples (with slopes)')
    if len(sweep):
        sweep = np.asarray(sweep, dtype=float)
        ax.plot(sweep[:, 0], sweep[:, 1], 'o', color='C0', markersize=4,
                label='optimized directly')
    for bound in (model.t_min_s, model.t_max_s):
        ax.axvline(bound, color='0.4', linestyle='--', linewidth=0.8)
    ax.set_xlabel('execution time T [s]')
    ax.set_ylabel(f'C*(T) [{unit}]' if unit else 'C*(T)')
    ax.grid(True, alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    path = Path(path)
    figure.savefig(path, dpi=100)
    return path


def plot_base_placement(result, path: str | Path, *, title: str = '',
                        samples_per_motion: int = 200) -> Path:
    """Save a 3D picture of a base placement (thesis Fig. 3.13): the start and optimized
    base frames (x, y, z axes in red, green, blue), the arm at the first waypoint from
    each, and the tool path of every motion's plan from each (world frame).

    Args:
        result: A ``base_placement.BasePlacementResult`` with plans.
        path: Output file; the format follows its suffix.

    Returns:
        ``path`` as a Path.
    """
    figure = Figure(figsize=(9.0, 8.0), layout='constrained')
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(projection='3d')
    points = []
    for label, plans, style in (('start', result.start_plans, '--'),
                                ('optimized', result.plans, '-')):
        color = 'C0' if label == 'start' else 'C3'
        base = plans[0].robot.base_pose
        for k, axis_color in enumerate(('r', 'g', 'b')):
            tip = base.translation + 0.2 * base.rotation[:, k]
            ax.plot(*np.column_stack([base.translation, tip]), color=axis_color, linewidth=2)
        for m, result_m in enumerate(plans):
            trajectory = result_m.trajectory
            q = trajectory.sample(np.linspace(0.0, trajectory.duration, samples_per_motion)).q
            tool = np.array([(base * result_m.robot.tool_pose(q_k)).translation for q_k in q])
            ax.plot(*tool.T, style, color=color, linewidth=1.5,
                    label=f'{label} base: tool path' if m == 0 else None)
            points.append(tool)
            if m == 0:
                robot = result_m.robot
                data = robot.model.createData()
                pin.forwardKinematics(robot.model, data, q[0])
                arm = np.array([(base * placement).translation for placement in data.oMi])
                ax.plot(*arm.T, style, color=color, marker='o', markersize=3, alpha=0.6,
                        label=f'{label} base: arm at the first waypoint')
                points.append(arm)
    points = np.vstack(points)
    center, radius = points.mean(axis=0), np.abs(points - points.mean(axis=0)).max()
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center):
        setter(c - radius, c + radius)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.legend(loc='upper left')
    if title:
        ax.set_title(title)
    path = Path(path)
    figure.savefig(path, dpi=100)
    return path


def _bar_text_color(rgba) -> str:
    """Black or white, whichever reads better on a bar of color ``rgba``."""
    r, g, b = rgba[:3]
    return 'k' if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else 'w'


def plot_gantt(tasks, path: str | Path, *, robot_names, windows=None,
               title: str = '') -> Path:
    """Save a Gantt chart of a schedule: one row per robot (the first on top), each task a
    bar from its start to its finish labelled with its object id, a marker at its pick time,
    and optionally its start window [t_in, t_out] as a light span behind the bar.

    Size 10 × (1.5 + 0.75 R) inches at 100 dpi for R robots.

    Args:
        tasks: Objects with ``robot`` (index into ``robot_names``), ``object_id``,
            ``start_s``, ``finish_s`` and ``pick_time_s`` [s, on the cell's clock].
        path: Output file; the format follows its suffix.
        robot_names: One name per robot, labels of the rows.
        windows: Mapping (robot index, object_id) → (t_in, t_out) [s], or None.
        title: Figure title.

    Returns:
        ``path`` as a Path.

    Raises:
        ValueError: for no robots, a robot index out of range, a finish before its start,
            a time that is not finite, or a window of an unknown robot or with t_out < t_in.
    """
    robot_names = [str(name) for name in robot_names]
    if not robot_names:
        raise ValueError('robot_names must name at least one robot')
    bars = []
    for k, task in enumerate(tasks):
        try:
            robot = operator.index(task.robot)
        except TypeError:
            raise ValueError(f'tasks[{k}].robot must be an int, got {task.robot!r}') from None
        if not 0 <= robot < len(robot_names):
            raise ValueError(f'tasks[{k}].robot = {robot} is out of range for '
                             f'{len(robot_names)} robot_names')
        start, finish, pick = float(task.start_s), float(task.finish_s), float(task.pick_time_s)
        if not all(map(math.isfinite, (start, finish, pick))):
            raise ValueError(f'tasks[{k}] has a time that is not finite')
        if finish < start:
            raise ValueError(f'tasks[{k}] finishes ({finish}) before it starts ({start})')
        bars.append((robot, str(task.object_id), start, finish, pick))
    spans = []
    for key, (t_in, t_out) in ({} if windows is None else dict(windows)).items():
        try:
            robot, object_id = key
            robot = operator.index(robot)
        except (TypeError, ValueError):
            raise ValueError(f'windows keys must be (robot index, object_id), got {key!r}') \
                from None
        if not 0 <= robot < len(robot_names):
            raise ValueError(f'windows[{key!r}]: robot {robot} is out of range for '
                             f'{len(robot_names)} robot_names')
        t_in, t_out = float(t_in), float(t_out)
        if not (math.isfinite(t_in) and math.isfinite(t_out)) or t_out < t_in:
            raise ValueError(f'windows[{key!r}] = ({t_in}, {t_out}) is not an interval')
        spans.append((robot, str(object_id), t_in, t_out))

    figure = Figure(figsize=(10.0, 1.5 + 0.75 * len(robot_names)), layout='constrained')
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    for n, (robot, _, t_in, t_out) in enumerate(spans):
        ax.barh(robot, t_out - t_in, left=t_in, height=0.8, color=f'C{robot % 10}', alpha=0.15,
                edgecolor='none', zorder=1, label='start window' if n == 0 else None)
    for n, (robot, object_id, start, finish, pick) in enumerate(bars):
        color = f'C{robot % 10}'
        (bar,) = ax.barh(robot, finish - start, left=start, height=0.5, color=color,
                         edgecolor='k', linewidth=0.6, zorder=2,
                         label='task (start → finish)' if n == 0 else None)
        ax.text(0.5 * (start + finish), robot, object_id, ha='center', va='center',
                fontsize=8, color=_bar_text_color(bar.get_facecolor()), clip_on=True, zorder=4)
        ax.plot(pick, robot - 0.32, 'v', color='k', markersize=6, zorder=3,
                label='pick time' if n == 0 else None)
    ax.set_yticks(range(len(robot_names)), robot_names)
    ax.set_ylim(len(robot_names) - 0.5, -0.5)
    ax.set_xlabel('t [s] (cell clock)')
    ax.grid(True, axis='x', alpha=0.3)
    if bars or spans:
        figure.legend(loc='outside lower center', ncols=3, fontsize=8, frameon=False)
    if title:
        ax.set_title(title)
    path = Path(path)
    figure.savefig(path, dpi=100)
    return path


def plot_timelines(timelines, path: str | Path, *, joint_names, task_bounds=None,
                   title: str = '') -> Path:
    """Save each robot's joint timeline (thesis Fig. 4.7): one row per robot, its joint
    positions on the left and velocities on the right, on a shared time axis, with each
    task's start (dashed) and finish (dotted) as vertical lines.

    Size 12 × (1.0 + 2.5 R) inches at 100 dpi for R robots.

    Args:
        timelines: Mapping robot name → object with ``t`` shape (N,) [s] and ``q``, ``qd``
            shape (N, dof) [rad, rad/s]; N may differ between robots.
        path: Output file; the format follows its suffix.
        joint_names: dof names, labels of the lines.
        task_bounds: Mapping robot name → [(start, finish), …] [s], or None.
        title: Figure title.

    Returns:
        ``path`` as a Path.

    Raises:
        ValueError: for no robots, shapes that do not agree with ``t`` and ``joint_names``,
            or task bounds of a robot without a timeline.
    """
    joint_names = [str(name) for name in joint_names]
    timelines = dict(timelines)
    if not timelines:
        raise ValueError('timelines must hold at least one robot')
    if not joint_names:
        raise ValueError('joint_names must name at least one joint')
    rows = []
    for name, timeline in timelines.items():
        t = np.asarray(timeline.t, dtype=float)
        if t.ndim != 1 or t.size < 1:
            raise ValueError(f'timelines[{name!r}].t must have shape (N,), got {t.shape}')
        values = []
        for field in ('q', 'qd'):
            array = np.asarray(getattr(timeline, field), dtype=float)
            if array.shape != (t.size, len(joint_names)):
                raise ValueError(f'timelines[{name!r}].{field} must have shape '
                                 f'{(t.size, len(joint_names))} (t, joint_names), '
                                 f'got {array.shape}')
            values.append(array)
        rows.append((str(name), t, *values))
    bounds = {} if task_bounds is None else dict(task_bounds)
    unknown = set(bounds) - set(timelines)
    if unknown:
        raise ValueError(f'task_bounds names robots without a timeline: {sorted(unknown)}')
    bounds = {name: np.asarray(list(b), dtype=float).reshape(-1, 2) for name, b in bounds.items()}

    figure = Figure(figsize=(12.0, 1.0 + 2.5 * len(rows)), layout='constrained')
    FigureCanvasAgg(figure)
    axes = figure.subplots(len(rows), 2, sharex=True, squeeze=False)
    colors = [f'C{j % 10}' for j in range(len(joint_names))]
    for (name, t, q, qd), row in zip(rows, axes):
        for ax, values in zip(row, (q, qd)):
            for j, joint in enumerate(joint_names):
                ax.plot(t, values[:, j], color=colors[j], linewidth=1.2, label=joint)
            for start, finish in bounds.get(name, ()):
                ax.axvline(start, color='0.3', linestyle='--', linewidth=0.8)
                ax.axvline(finish, color='0.3', linestyle=':', linewidth=0.8)
            ax.grid(True, alpha=0.3)
        row[0].set_ylabel(f'{name}\nq [rad]')
        row[1].set_ylabel('q̇ [rad/s]')
    axes[0, 0].set_title('joint positions')
    axes[0, 1].set_title('joint velocities')
    for ax in axes[-1]:
        ax.set_xlabel('t [s] (cell clock)')
    t_all = np.concatenate([t for _, t, _, _ in rows])
    if t_all.max() > t_all.min():
        axes[-1, 0].set_xlim(t_all.min(), t_all.max())
    handles, labels = axes[0, 0].get_legend_handles_labels()
    figure.legend(handles, labels, loc='outside right upper',
                  title='joint (-- start, ·· finish)')
    if title:
        figure.suptitle(title)
    path = Path(path)
    figure.savefig(path, dpi=100)
    return path


def plot_cost_curves(curves, path: str | Path, *, unit: str = '', title: str = '') -> Path:
    """Save several C*(T) models on one axes, each over [T₁, T₄] with its samples marked.

    Size 8 × 5 inches at 100 dpi.

    Args:
        curves: [(label, model), …]; ``model`` is callable on an array of times [s] and has
            ``t_min_s``, ``t_max_s`` and ``samples`` (each with ``time_s`` and ``cost``),
            like ``scheduling.cost_model.CostModel``.
        path: Output file; the format follows its suffix.
        unit: Unit of the costs, for the axis label.
        title: Axes title.

    Returns:
        ``path`` as a Path.

    Raises:
        ValueError: for no curves, an entry that is not a (label, model) pair, a range
            with t_max_s < t_min_s, or a model whose values do not match its times.
    """
    curves = list(curves)
    if not curves:
        raise ValueError('curves must hold at least one (label, model) pair')
    lines = []
    for k, entry in enumerate(curves):
        try:
            label, model = entry
        except (TypeError, ValueError):
            raise ValueError(f'curves[{k}] must be a (label, model) pair') from None
        t_min, t_max = float(model.t_min_s), float(model.t_max_s)
        if not (math.isfinite(t_min) and math.isfinite(t_max)) or t_max < t_min:
            raise ValueError(f'curves[{k}] ({label}): [t_min_s, t_max_s] = '
                             f'[{t_min}, {t_max}] is not an interval')
        t = np.linspace(t_min, t_max, 200)
        cost = np.asarray(model(t), dtype=float)
        if cost.shape != t.shape:
            raise ValueError(f'curves[{k}] ({label}): the model gave shape {cost.shape} '
                             f'for times of shape {t.shape}')
        samples = np.array([(s.time_s, s.cost) for s in model.samples], dtype=float)
        lines.append((str(label), t, cost, samples.reshape(-1, 2)))

    figure = Figure(figsize=(8.0, 5.0), layout='constrained')
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    for k, (label, t, cost, samples) in enumerate(lines):
        color = f'C{k % 10}'
        ax.plot(t, cost, color=color, label=label)
        ax.plot(samples[:, 0], samples[:, 1], 'o', color=color, markersize=4)
    ax.plot([], [], 'o', color='0.4', markersize=4, label='optimized samples')
    ax.set_xlabel('execution time T [s]')
    ax.set_ylabel(f'C*(T) [{unit}]' if unit else 'C*(T)')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    path = Path(path)
    figure.savefig(path, dpi=100)
    return path

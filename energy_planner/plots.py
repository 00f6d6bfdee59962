"""Figures: a planned trajectory (thesis Fig. 3.6 and 3.8), a cost model (Fig. 4.4) and a
base placement (Fig. 3.13).

Rendered off-screen with matplotlib's Agg canvas on a ``Figure`` of its own: no pyplot,
so no display is needed, the caller's pyplot backend and open figures are left alone,
and nothing stays registered after saving.
"""
from __future__ import annotations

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
    a little beyond, its four samples with their slopes, T₁ and T₄ dashed, and optionally
    directly optimized points ``sweep`` = [(T, C*), …] for comparison.

    Returns:
        ``path`` as a Path.
    """
    figure = Figure(figsize=(8.0, 5.0), layout='constrained')
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    span = model.t_max_s - model.t_min_s
    t = np.linspace(model.t_min_s, model.t_max_s + 0.15 * span, 300)
    ax.plot(t, model(t), color='C3', label='fitted C*(T)')
    for sample in model.samples:
        half = 0.04 * span
        ax.plot([sample.time_s - half, sample.time_s + half],
                [sample.cost - half * sample.slope, sample.cost + half * sample.slope],
                color='k', linewidth=1.0)
    ax.plot([s.time_s for s in model.samples], [s.cost for s in model.samples], 'ko',
            label='optimized samples T1…T4 (with slopes)')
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

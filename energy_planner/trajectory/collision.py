"""Collision clearance: distances of a robot's capsules to each other and to static
obstacles, with witness points, and the distances' Jacobians.

Geometry (``energy_planner.geometry``): capsules on the links, a segment [a, b] in a link
frame swept by a sphere of radius r; boxes and cylinders fixed in the world. Distances
come from coal through Pinocchio's GeometryModel
(``pinocchio.computeDistances``): for each checked pair the signed distance d and the
witness points p₁ on body 1 and p₂ on body 2 with the unit normal n = (p₂ − p₁)/d.
Measured against the closed-form segment–segment distance (bench/collision.py), coal is
faster at our sizes, because Pinocchio does forward kinematics and every pair in C++.

Checked pairs: the model's self pairs (non-adjacent links); every capsule on a moving link
against every obstacle of the robot's model and of the request, and the carried object's
capsule (``CollisionModel.payload``, on the tool frame) against every obstacle but those
it touches by design.

Gradient. Distance between convex bodies is differentiable where the witness vector is
unique; moving the witness points along the surfaces changes d only to second order, so

    ∂d/∂q = nᵀ (J_p₂ − J_p₁),     J_p = J_v − [p − o]ₓ J_ω,

with J_v, J_ω the linear and angular Jacobian of the point's joint at its origin o in the
robot base frame (J_p = 0 for an obstacle or a link fixed to the base).

Sampling bound. A point p of a link moves, relative to the other body of its pair, at
most at v_pair = Σ_k q̇_max,k ρ_k: the joints k between the two bodies (joints they share
move both rigidly and leave d unchanged), with ρ_k ≥ |p − o_k| bounded by the lengths of
the chain from joint k to the link plus the capsule's reach. Hence |ḋ| ≤ v_max = max over
pairs, and two samples Δt apart with d ≥ m at both keep

    d(t) ≥ m − v_max Δt / 2   in between.

Sampling at v_max Δt ≤ 2m (``samples_per_sector``, the margin m as the slack) means that
no pair can come into contact between samples, even at the velocity limits; a slower pair
p is sampled at every stride_p = ⌊v_max / v_p⌋-th of those samples (v_p stride_p Δt ≤ 2m
still). The dense check of a plan then verifies the full margin on a grid four times as
fine as the same bound at the plan's own joint speeds (``point_speed``; the convex hull of
its velocity control points bounds them).

The same bound, integrated along the straight path from q̂ to q, bounds a change of
configuration: |d_p(q) − d_p(q̂)| ≤ Σ_k ρ_pk |q_k − q̂_k|. Along an optimization
(``IncrementalDistances``) a distance is therefore computed again only where that lower
bound from its last exact value could come near the margin.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from energy_planner.errors import InvalidRequestError
from energy_planner.geometry import BOX, Capsule

# Tolerance of coal's GJK (box and cylinder pairs) [m]: far below the finite-difference
# steps and tolerances of the gradients.
GJK_TOLERANCE_M = 1e-10
# A clearance check computes every distance at every this-many-th sample and bounds the
# others from them (``CollisionGeometry.bounded_distances``).
CLEARANCE_STRIDE = 8


# --- distances ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Clearance:
    """The smallest distance of a motion and where it is.

    Attributes:
        distance: Minimum signed distance over the samples and pairs [m] (inf: no pair).
        sample: Index of the sample where it occurs (-1: no pair).
        time: Its time [s] (nan if unknown).
        pair: The two bodies' names.
        point1, point2: The witness points [m] (world frame where both robots are
            involved, else the robot base frame).
        per_pair: Pair name → its minimum distance over the samples.
    """

    distance: float
    sample: int
    time: float
    pair: tuple[str, str]
    point1: np.ndarray
    point2: np.ndarray
    per_pair: dict = field(default_factory=dict)


class CollisionGeometry:
    """The checked pairs of one robot and a set of obstacles as a Pinocchio
    GeometryModel, with a scratch GeometryData: distances, Jacobians, the speed bound.

    Obstacles are given in the world frame and placed in the robot's base frame through
    ``robot.base_pose``.
    """

    def __init__(self, robot, obstacles=()):
        model = robot.model
        collision = robot.collision
        if collision is None:
            raise ValueError(f'robot {robot.robot_id!r} has no collision model')
        self.model = model
        self.data = model.createData()
        self.geometry = pin.GeometryModel()
        objects = _capsule_objects(robot)
        n_capsules = len(objects)
        to_base = robot.base_pose.inverse()
        placed = tuple(collision.obstacles) + tuple(obstacles)
        for o in placed:
            shape = coal.Box(*o.size) if o.kind == BOX else coal.Cylinder(*o.size)
            objects.append(pin.GeometryObject(o.name, 0, to_base * o.pose, shape))
        for g in objects:
            self.geometry.addGeometryObject(g)
        self.joints = [g.parentJoint for g in objects]
        payload = len(collision.capsules) if collision.payload is not None else None
        self.pairs = list(collision.self_pairs)
        self.pairs += [(i, n_capsules + k) for k, o in enumerate(placed)
                       for i in range(n_capsules) if self.joints[i] != 0 and
                       not (i == payload and o.name in collision.payload_contacts)]
        for i, j in self.pairs:
            self.geometry.addCollisionPair(pin.CollisionPair(i, j))
        self.names = [(self.geometry.geometryObjects[i].name,
                       self.geometry.geometryObjects[j].name) for i, j in self.pairs]
        self.geometry_data = pin.GeometryData(self.geometry)
        for request in self.geometry_data.distanceRequests:
            request.gjk_tolerance = GJK_TOLERANCE_M
        # References into geometry_data, updated in place by every computeDistances.
        self._results = list(self.geometry_data.distanceResults)
        self._pair_joints = np.array([[self.joints[i], self.joints[j]] for i, j in self.pairs],
                                     dtype=int).reshape(-1, 2)
        # support[j, k]: joint k (a velocity column) moves joint j's body.
        self._support = np.zeros((model.njoints, model.nv), bool)
        for j in range(1, model.njoints):
            for k in model.supports[j][1:]:
                self._support[j, model.idx_vs[k]] = True
        # pair_speed = lever @ q̇_max: v_p of the module docstring, linear in the speeds.
        self._lever = self._levers(collision.bodies)
        self.pair_speed = self._lever @ robot.limits.velocity
        self.max_point_speed = float(self.pair_speed.max(initial=0.0))
        # Pair p needs a sample every v_max / v_p of the grid the fastest pair needs.
        self.strides = np.maximum(np.floor(self.max_point_speed /
                                           np.maximum(self.pair_speed, 1e-12)), 1).astype(int)

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    def distance_values(self, q: np.ndarray) -> np.ndarray:
        """d of every pair at configurations ``q`` (N, dof), shape (N, P)."""
        out = np.empty((len(q), self.n_pairs))
        results = self._results
        for k in range(len(q)):
            pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data, q[k])
            out[k] = [r.min_distance for r in results]
        return out

    def pair_distances(self, q: np.ndarray, sample: np.ndarray,
                       pair: np.ndarray) -> np.ndarray:
        """d of the entries (sample[r], pair[r]) at configurations ``q`` (N, dof), shape
        (R,): the geometry placed once per sample, then only the pairs asked for."""
        model, data, geometry, geometry_data = (self.model, self.data, self.geometry,
                                                self.geometry_data)
        place, distance = pin.updateGeometryPlacements, pin.computeDistance
        pairs = pair.tolist()
        rows_in_order, values = [], []
        for k, rows in _by_sample(sample):
            place(model, data, geometry, geometry_data, q[k])
            values += [distance(geometry, geometry_data, pairs[r]).min_distance for r in rows]
            rows_in_order += rows
        out = np.empty(len(sample))
        out[rows_in_order] = values
        return out

    def levers(self, pair: np.ndarray) -> np.ndarray:
        """ρ_p of the module docstring for entries of pairs ``pair`` (R,), shape (R, nv):
        Σ_k ρ_pk |Δq_k| bounds how far pair p's distance moves for joint displacements
        Δq."""
        return self._lever[pair]

    def jacobian(self, q: np.ndarray, sample: np.ndarray, pair: np.ndarray) -> np.ndarray:
        """∂d/∂q of rows (sample[r], pair[r]) at configurations ``q`` (N, dof), shape
        (R, dof): nᵀ (J_p₂ − J_p₁) with the witness points at q[sample[r]]."""
        n_rows = len(sample)
        jac = np.empty((n_rows, 6, self.model.nv))
        normal, point1, point2 = (np.empty((n_rows, 3)) for _ in range(3))
        for k, rows in _by_sample(sample):
            pin.computeJointJacobians(self.model, self.data, q[k])
            jac[rows] = self.data.J           # world frame: v(p) = v₀ + ω × p
            # The placements from those kinematics; then the rows' pairs alone.
            pin.updateGeometryPlacements(self.model, self.data, self.geometry,
                                         self.geometry_data)
            for r in rows:
                result = pin.computeDistance(self.geometry, self.geometry_data, int(pair[r]))
                normal[r] = result.normal
                point1[r] = result.getNearestPoint1()
                point2[r] = result.getNearestPoint2()
        out = np.zeros((n_rows, self.model.nv))
        for points, side, sign in ((point1, 0, -1.0), (point2, 1, 1.0)):
            # nᵀ (J_v − [p]ₓ J_ω) = nᵀ J_v + (p × n)ᵀ J_ω, on the columns moving the body.
            grad = np.einsum('ri,rij->rj', normal, jac[:, :3]) + \
                np.einsum('ri,rij->rj', np.cross(points, normal), jac[:, 3:])
            out += sign * grad * self._support[self._pair_joints[pair, side]]
        return out

    def _levers(self, capsules) -> np.ndarray:
        """ρ per pair and velocity column, shape (P, nv): v_p = Σ_k q̇_k ρ_pk bounds the
        relative point speed of pair p at joint speeds q̇ (module docstring), over the
        joints between its two bodies."""
        model = self.model
        reach = np.array([np.linalg.norm(model.jointPlacements[j].translation)
                          for j in range(model.njoints)])

        def chain(joint):
            out = []
            while joint > 0:
                out.append(joint)
                joint = model.parents[joint]
            return out

        def lever(capsule_index, k):
            """ρ_k for the points of capsule i: the chain lengths from joint k to its
            link, plus the capsule's reach in the link frame."""
            c = capsules[capsule_index]
            j = self.joints[capsule_index]
            frame = model.frames[model.getFrameId(c.link)].placement
            tip = max(np.linalg.norm(frame.act(c.a)), np.linalg.norm(frame.act(c.b)))
            below = chain(j)
            return sum(reach[m] for m in below[:below.index(k)]) + tip + c.radius

        levers = np.zeros((self.n_pairs, model.nv))
        for p, (i, j) in enumerate(self.pairs):
            ci, cj = chain(self.joints[i]), chain(self.joints[j])
            for capsule, other in ((i, cj), (j, ci)):
                if capsule >= len(capsules) or self.joints[capsule] == 0:
                    continue        # an obstacle, or a capsule fixed to the base
                for k in chain(self.joints[capsule]):
                    if k not in other:
                        levers[p, model.idx_vs[k]] += lever(capsule, k)
        return levers

    def point_speed(self, joint_speed: np.ndarray) -> float:
        """max_p v_p at joint speeds ``joint_speed`` (nv,) [m/s]."""
        return float((self._lever @ np.abs(joint_speed)).max(initial=0.0))

    def samples_per_sector(self, duration: float, margin: float,
                           speed: float | None = None) -> int:
        """Uniform samples over ``duration`` s with v Δt ≤ 2 ``margin``, v = ``speed``
        (default v_max, at the velocity limits)."""
        v = self.max_point_speed if speed is None else speed
        return max(int(math.ceil(duration * v / (2.0 * margin))) + 1, 2)

    def clearance(self, q: np.ndarray, t: np.ndarray | None = None) -> Clearance:
        """The minimum distance over samples ``q`` (N, dof) and every pair, and each pair's
        (``bounded_distances``: exact, without computing every distance). The witness
        points are read at the minimum's sample only (reading them at every sample and
        pair took six times as long as the distances)."""
        def witness(k, i):
            pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data, q[k])
            r = self._results[i]
            return r.getNearestPoint1(), r.getNearestPoint2()
        return _clearance(self.bounded_distances(q), witness, self.names, t)

    def bounded_distances(self, q: np.ndarray) -> np.ndarray:
        """d of every pair at configurations ``q`` (N, dof), shape (N, P), or a lower bound
        of it that is no less than the pair's minimum over the samples: the per-pair
        minima, where they lie and the overall one are those of ``distance_values``.

        The distances at every CLEARANCE_STRIDE-th sample (and the last) are computed; an
        entry between two of them, k̲ < k < k̄, is bounded by the module docstring's
        |d_p(q) − d_p(q̂)| ≤ Σ_j ρ_pj |q_j − q̂_j| from both,

            d_p(q_k) ≥ max(d_p(q_k̲) − Σ_j ρ_pj |q_kj − q_k̲j|, d_p(q_k̄) − …),

        and computed only where that bound is below the pair's least distance at the
        computed samples: an entry left out cannot be below its pair's minimum. On the dense
        checks of four demo cell tasks: 146 ms against 557 ms for every distance (a
        stride of 4: 204 ms, 16: 142 ms, 32: 161 ms)."""
        q = np.asarray(q, dtype=float)
        n = len(q)
        if n <= 2 or not self.n_pairs:
            return self.distance_values(q)
        coarse = np.unique(np.r_[np.arange(0, n, CLEARANCE_STRIDE), n - 1])
        out = np.empty((n, self.n_pairs))
        out[coarse] = self.distance_values(q[coarse])
        between = np.setdiff1d(np.arange(n), coarse)
        following = np.searchsorted(coarse, between)
        before, after = coarse[following - 1], coarse[following]
        bound = np.maximum(out[before] - np.abs(q[between] - q[before]) @ self._lever.T,
                           out[after] - np.abs(q[between] - q[after]) @ self._lever.T)
        least = out[coarse].min(axis=0)
        rows, pairs = np.nonzero(~(bound >= least))      # NaN (a NaN in q) is computed
        bound[rows, pairs] = self.pair_distances(q, between[rows], pairs)
        out[between] = bound
        return out


class IncrementalDistances:
    """The distances of fixed entries (sample k, pair p) while the samples' configurations
    q_k change along an optimization, each computed exactly only where it could lie near
    the margin.

    Each entry keeps the configuration q̂ of its last exact distance d̂. By the bound of
    the module docstring,

        d(q_k) ≥ d̂ − Σ_j ρ_pj |q_kj − q̂_j| =: d̲,

    so an entry whose d̲ is at least ``threshold`` takes d̲, and the others are computed
    (and become the new q̂, d̂). Clearance rows built from d̲ over-state their value there,
    never under-state it: below the threshold every distance is exact.
    """

    def __init__(self, geometry: CollisionGeometry, sample: np.ndarray, pair: np.ndarray,
                 threshold: float):
        self.geometry = geometry
        self.sample, self.pair = np.asarray(sample), np.asarray(pair)
        self.threshold = threshold
        self._levers = geometry.levers(self.pair)
        # No exact distance yet: a lower bound of −∞ computes every entry at first.
        self._q = np.zeros((len(self.sample), geometry.model.nv))
        self._d = np.full(len(self.sample), -np.inf)
        self._last = None

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """d (exact or d̲) of every entry at the sample configurations q (N, nv)."""
        if self._last is not None and np.array_equal(self._last[0], q):
            return self._last[1]
        at = q[self.sample]
        lower = self._d - np.einsum('rk,rk->r', np.abs(at - self._q), self._levers)
        stale = np.flatnonzero(~(lower >= self.threshold))     # NaN (a NaN in q) is stale
        exact = self.geometry.pair_distances(q, self.sample[stale], self.pair[stale])
        self._q[stale], self._d[stale] = at[stale], exact
        d = lower
        d[stale] = exact
        self._last = (q.copy(), d)
        return d


def _by_sample(sample: np.ndarray):
    """(k, the list of rows r with sample[r] = k) for every sample k of ``sample``, in
    order."""
    if not len(sample):
        return
    order = np.argsort(sample, kind='stable')
    ordered = sample[order]
    bounds = np.r_[0, np.flatnonzero(np.diff(ordered)) + 1, len(order)].tolist()
    order, ordered = order.tolist(), ordered.tolist()
    for start, stop in zip(bounds[:-1], bounds[1:]):
        yield ordered[start], order[start:stop]


def _clearance(distance, witness, names, t) -> Clearance:
    """The Clearance of distances (N, P) of pairs ``names``; witness(k, i) gives the
    witness points of pair i at sample k."""
    if distance.size == 0:
        return Clearance(math.inf, -1, math.nan, ('', ''), np.zeros(3), np.zeros(3))
    k, i = np.unravel_index(int(np.argmin(distance)), distance.shape)
    per_pair = {f'{a}/{b}': float(v) for (a, b), v in zip(names, distance.min(axis=0))}
    point1, point2 = witness(k, i)
    return Clearance(float(distance[k, i]), int(k), math.nan if t is None else float(t[k]),
                     names[i], np.array(point1), np.array(point2), per_pair)


def _capsule_objects(robot) -> list:
    """The robot's capsules as GeometryObjects on their links' joints."""
    model, objects = robot.model, []
    for c in robot.collision.bodies:
        frame = model.frames[model.getFrameId(c.link)]
        objects.append(pin.GeometryObject(c.name, frame.parentJoint,
                                          frame.placement * _capsule_placement(c),
                                          _capsule_shape(c)))
    return objects


def _capsule_placement(c: Capsule) -> pin.SE3:
    """coal's capsule lies along its local z, centered: rotate z onto b − a."""
    axis = c.b - c.a
    length = np.linalg.norm(axis)
    rotation = np.eye(3) if length == 0.0 else \
        pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), axis / length).matrix()
    return pin.SE3(rotation, (c.a + c.b) / 2.0)


def _capsule_shape(c: Capsule):
    length = float(np.linalg.norm(c.b - c.a))
    return coal.Sphere(c.radius) if length == 0.0 else coal.Capsule(c.radius, length)


def min_distance_between(robot_a, samples_a: np.ndarray, robot_b,
                         samples_b: np.ndarray) -> Clearance:
    """Clearance of two robots' concurrent motions: the minimum over the samples k of the
    distance between every capsule of robot a at samples_a[k] and every capsule of robot
    b at samples_b[k], in the world frame (each robot's ``base_pose``).

    Args:
        samples_a, samples_b: Joint positions on a common time grid, shapes (N, dof_a)
            and (N, dof_b).

    Returns:
        The minimum, its sample index, the two capsules' names and the witness points
        (world frame); ``time`` is nan (the caller knows its grid).

    Raises:
        InvalidRequestError: a robot without a collision model, or samples of the wrong
            shape (naming the argument).
    """
    bodies = []
    for robot, samples, name in ((robot_a, samples_a, 'samples_a'),
                                 (robot_b, samples_b, 'samples_b')):
        if robot.collision is None:
            raise InvalidRequestError(f'robot_{name[-1]}',
                                      f'robot {robot.robot_id!r} has no collision model')
        q = np.asarray(samples, dtype=float)
        if q.ndim != 2 or q.shape[1] != robot.dof or not np.all(np.isfinite(q)):
            raise InvalidRequestError(name, f'must be finite, of shape (N, {robot.dof}); got '
                                            f'{q.shape}')
        bodies.append((robot, q))
    if len(bodies[0][1]) != len(bodies[1][1]):
        raise InvalidRequestError('samples_b', f'has {len(bodies[1][1])} samples, samples_a '
                                               f'has {len(bodies[0][1])}: use a common grid')
    placed = []
    for robot, q in bodies:
        geometry = pin.GeometryModel()
        for g in _capsule_objects(robot):
            geometry.addGeometryObject(g)
        placed.append((robot, q, robot.model, robot.model.createData(), geometry,
                       pin.GeometryData(geometry)))
    shapes = [[g.geometry for g in p[4].geometryObjects] for p in placed]
    names = [(a.name, b.name) for a in placed[0][4].geometryObjects
             for b in placed[1][4].geometryObjects]
    request = coal.DistanceRequest()
    request.gjk_tolerance = GJK_TOLERANCE_M

    def results(k):
        """The DistanceResult of every capsule pair at sample k, in ``names``' order."""
        world = []
        for robot, q, model, data, geometry, geometry_data in placed:
            pin.updateGeometryPlacements(model, data, geometry, geometry_data, q[k])
            world.append([robot.base_pose * m for m in geometry_data.oMg])
        out = []
        for sa, ma in zip(shapes[0], world[0]):
            for sb, mb in zip(shapes[1], world[1]):
                result = coal.DistanceResult()
                coal.distance(sa, ma, sb, mb, request, result)
                out.append(result)
        return out

    def witness(k, i):
        result = results(k)[i]
        return result.getNearestPoint1(), result.getNearestPoint2()

    distance = np.array([[r.min_distance for r in results(k)]
                         for k in range(len(bodies[0][1]))]).reshape(-1, len(names))
    return _clearance(distance, witness, names, None)

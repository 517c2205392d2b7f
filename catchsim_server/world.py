"""PyBullet physics: one DIRECT client, the scene's bodies, fixed-dt stepping, joint control.

Every PyBullet call passes this world's ``physicsClientId``; PyBullet is not thread-safe, so
one thread (the service loop) owns a :class:`World`.

Objects are reached by integer handles, as in V-REP: bodies (``floor``, the robot, ``ball``,
``hand``), the robot's controlled joints (by URDF joint name) and its end-effector link.

Ballistic exactness. PyBullet integrates with semi-implicit Euler (``v += g dt``, then
``x += v dt``), which drifts from the parabola by ``g t dt / 2``. Storing the ball's velocity
half a step ahead (``v_stored = v - g dt / 2`` along gravity, i.e. ``vz + g dt / 2``) makes
the integrated positions equal the analytic parabola at every step for constant gravity. The
world applies that offset when a velocity is set and removes it when one is read, so callers
always see the velocity at the step instant. Default damping (0.04) is switched off for the
ball, since it bends a ballistic flight by centimetres; drag is modelled explicitly instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pybullet as pb
import pybullet_data
from scipy.spatial.transform import Rotation

from catchsim_server.scene import Scene

ObjectType = Literal["body", "joint", "link", "camera"]


@dataclass(frozen=True)
class WorldObject:
    """A named object and where PyBullet keeps it.

    ``body`` is the PyBullet body id; ``index`` is the joint or link index (-1 for a base).
    """

    name: str
    handle: int
    type: ObjectType
    body: int
    index: int = -1


@dataclass(frozen=True)
class JointLimits:
    """Limits of the controlled joints, arrays of shape (n_joints,)."""

    lower: np.ndarray
    upper: np.ndarray
    max_velocity: np.ndarray
    max_effort: np.ndarray


@dataclass(frozen=True)
class IKSolution:
    """One solved target of :meth:`World.solve_ik`.

    ``positions`` has shape (n_joints,), rad, within the joint limits; ``residual`` is the
    distance (m) from the target to the catch-zone centre at ``positions``, by forward
    kinematics; ``approach_angle`` is the angle (rad) between the tool axis and the wanted
    one, None when no approach was asked for.
    """

    positions: np.ndarray
    residual: float
    reachable: bool
    iterations: int
    approach_angle: float | None


IK_MAX_ITERATIONS = 100
"""Damped-least-squares iterations per start of one target."""
IK_RESTARTS = 4
"""Further starts tried for a target the seed did not reach (deterministic postures)."""
IK_DAMPING = 0.02
"""Damping of the least-squares step, m (a Levenberg-Marquardt constant)."""
IK_MAX_STEP = 0.1
"""Largest position error one iteration aims to remove, m (keeps the linearisation valid)."""
IK_MAX_TURN = 0.2
"""Largest tool-axis error one iteration aims to remove (a chord of the unit sphere)."""
IK_PATIENCE = 10
"""Iterations without the residual dropping by :data:`IK_CONVERGED` after which a start
has stalled."""
IK_CONVERGED = 1e-6
"""Residual below which a target is solved, m, and joint step below which a start has
stalled, rad."""


class World:
    """The scene's bodies in a PyBullet DIRECT client.

    Parameters
    ----------
    scene : Scene
        Validated scene; fixes dt, gravity, bodies and limits.
    """

    FIRST_HANDLE = 16

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.dt = scene.physics.physics_dt
        self.gravity = scene.physics.gravity
        self._cid = pb.connect(pb.DIRECT)
        self._objects: dict[str, WorldObject] = {}
        self._by_handle: dict[int, WorldObject] = {}
        self.rebuild()

    @property
    def client_id(self) -> int:
        """PyBullet physics client id (for renderers that share this world)."""
        return self._cid

    def close(self) -> None:
        """Disconnect the PyBullet client."""
        if self._cid >= 0:
            pb.disconnect(physicsClientId=self._cid)
            self._cid = -1

    def _add(self, name: str, type_: ObjectType, body: int, index: int = -1) -> WorldObject:
        if name in self._objects:
            raise ValueError(f"object name '{name}' is used twice in scene {self.scene.id}")
        obj = WorldObject(name, self.FIRST_HANDLE + len(self._objects), type_, body, index)
        self._objects[name] = obj
        self._by_handle[obj.handle] = obj
        return obj

    def rebuild(self) -> None:
        """Load the scene afresh (same handles), so a reset run repeats bit for bit."""
        cid = self._cid
        scene = self.scene
        self._objects.clear()
        self._by_handle.clear()
        self._kinematic: set[int] = set()
        pb.resetSimulation(physicsClientId=cid)
        pb.setTimeStep(self.dt, physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -self.gravity, physicsClientId=cid)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=cid)
        if scene.floor:
            pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
            floor = pb.loadURDF("plane.urdf", physicsClientId=cid)
            pb.changeDynamics(floor, -1, restitution=0.8, physicsClientId=cid)
            self._add("floor", "body", floor)
        self._build_robot()
        self._build_ball()
        self._build_hand()
        if scene.camera.enabled:
            self._add(scene.camera.name, "camera", -1)
            self._camera_pose = _look_at_pose(
                scene.camera.position, scene.camera.target, scene.camera.up
            )

    def _build_robot(self) -> None:
        cid = self._cid
        cfg = self.scene.robot
        urdf, search = self.scene.resolve_urdf()
        if search is not None:
            pb.setAdditionalSearchPath(search, physicsClientId=cid)
        robot = pb.loadURDF(
            urdf,
            basePosition=list(cfg.base_position),
            baseOrientation=pb.getQuaternionFromEuler(list(cfg.base_rpy)),
            useFixedBase=True,
            flags=pb.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT,
            physicsClientId=cid,
        )
        self._add(cfg.name, "body", robot)
        self.robot = robot
        by_joint: dict[str, int] = {}
        by_link: dict[str, int] = {}
        for j in range(pb.getNumJoints(robot, physicsClientId=cid)):
            info = pb.getJointInfo(robot, j, physicsClientId=cid)
            by_joint[info[1].decode()] = j
            by_link[info[12].decode()] = j
        lower, upper, vmax, effort = [], [], [], []
        self.joint_handles: list[int] = []
        for jc in cfg.joints:
            if jc.name not in by_joint:
                raise ValueError(
                    f"scene {self.scene.id}: robot.joints: '{jc.name}' is not a joint of "
                    f"{urdf} (joints: {', '.join(by_joint)})"
                )
            index = by_joint[jc.name]
            info = pb.getJointInfo(robot, index, physicsClientId=cid)
            lower.append(jc.lower if jc.lower is not None else info[8])
            upper.append(jc.upper if jc.upper is not None else info[9])
            vmax.append(jc.max_velocity if jc.max_velocity is not None else info[11])
            effort.append(jc.max_effort if jc.max_effort is not None else info[10])
            self.joint_handles.append(self._add(jc.name, "joint", robot, index).handle)
        self.limits = JointLimits(
            np.array(lower), np.array(upper), np.array(vmax), np.array(effort)
        )
        self._joint_index = [self._by_handle[h].index for h in self.joint_handles]
        self._handle_slot = {h: i for i, h in enumerate(self.joint_handles)}
        if cfg.end_effector_link not in by_link:
            raise ValueError(
                f"scene {self.scene.id}: robot.end_effector_link: '{cfg.end_effector_link}' "
                f"is not a link of {urdf}"
            )
        self.ee = self._add("end_effector", "link", robot, by_link[cfg.end_effector_link])
        self.home = np.array(cfg.home, dtype=float)
        # calculateJacobian takes every movable DOF, controlled or not
        self._movable = [
            j
            for j in range(pb.getNumJoints(robot, physicsClientId=cid))
            if pb.getJointInfo(robot, j, physicsClientId=cid)[2] != pb.JOINT_FIXED
        ]
        self._ik_columns = [self._movable.index(j) for j in self._joint_index]
        offset = np.array(cfg.catch_offset, dtype=float)
        norm = np.linalg.norm(offset)
        self._tool_axis = offset / norm if norm > 0 else np.array([0.0, 0.0, 1.0])
        self._reach = self._reach_bound()
        rng = np.random.default_rng(0)
        lim = self.limits
        self._ik_starts = [self.home, (lim.lower + lim.upper) / 2] + [
            rng.uniform(lim.lower, lim.upper) for _ in range(IK_RESTARTS - 2)
        ]

    def _build_ball(self) -> None:
        cid = self._cid
        cfg = self.scene.ball
        shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=cfg.radius, physicsClientId=cid)
        visual = pb.createVisualShape(
            pb.GEOM_SPHERE, radius=cfg.radius, rgbaColor=list(cfg.color), physicsClientId=cid
        )
        ball = pb.createMultiBody(
            baseMass=cfg.mass,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=[0.0, 0.0, 5.0],
            physicsClientId=cid,
        )
        pb.changeDynamics(
            ball,
            -1,
            restitution=cfg.restitution,
            lateralFriction=cfg.lateral_friction,
            linearDamping=0.0,
            angularDamping=0.0,
            physicsClientId=cid,
        )
        self.ball = self._add(cfg.name, "body", ball)
        if not cfg.collide_with_robot:
            for link in range(-1, pb.getNumJoints(self.robot, physicsClientId=cid)):
                pb.setCollisionFilterPair(
                    ball, self.robot, -1, link, enableCollision=0, physicsClientId=cid
                )
        area = math.pi * cfg.radius**2
        drag = cfg.drag
        self._drag_k = 0.5 * drag.air_density * drag.drag_coefficient * area if drag.enabled else 0

    def _build_hand(self) -> None:
        cid = self._cid
        # A flat palm under the ball: visible to the camera, kinematic (mass 0), and kept out
        # of collisions so it cannot kick the ball at release.
        half = [0.045, 0.035, 0.012]
        visual = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=[0.85, 0.65, 0.5, 1.0], physicsClientId=cid
        )
        hand = pb.createMultiBody(
            baseMass=0.0,
            baseVisualShapeIndex=visual,
            basePosition=[3.5, 0.0, 1.0],
            physicsClientId=cid,
        )
        self.hand = self._add("hand", "body", hand)
        self.hand_offset = np.array([0.0, 0.0, -(self.scene.ball.radius + half[2])])

    # objects -------------------------------------------------------------------------
    def objects(self) -> list[WorldObject]:
        """All named objects in handle order."""
        return list(self._objects.values())

    def object_by_name(self, name: str) -> WorldObject | None:
        """The object called ``name``, or None."""
        return self._objects.get(name)

    def object_by_handle(self, handle: int) -> WorldObject | None:
        """The object with ``handle``, or None."""
        return self._by_handle.get(handle)

    def parent(self, handle: int) -> int | None:
        """Handle of the object that ``handle`` hangs from, or None at the scene root.

        A joint's or link's parent is the nearest controlled joint up the robot's chain
        (PyBullet's joint j moves link j), else the robot's base; bodies and the camera are
        at the root.
        """
        obj = self._by_handle[handle]
        if obj.index < 0:
            return None
        joints = {o.index: o.handle for o in self._objects.values() if o.type == "joint"}
        cid = self._cid
        link = pb.getJointInfo(obj.body, obj.index, physicsClientId=cid)[16]
        if obj.type == "link":
            link = obj.index
        while link >= 0 and link not in joints:
            link = pb.getJointInfo(obj.body, link, physicsClientId=cid)[16]
        if link >= 0:
            return joints[link]
        return next(o.handle for o in self._objects.values() if o.body == obj.body and o.index < 0)

    def joint_slot(self, handle: int) -> int | None:
        """Position of a controlled joint's handle in :attr:`joint_handles`, or None."""
        return self._handle_slot.get(handle)

    # stepping ---------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one physics step of ``dt`` seconds (drag applied first when enabled)."""
        if self._drag_k:
            v = self.velocity(self.ball.handle)[0]
            force = (-self._drag_k * np.linalg.norm(v) * v).tolist()
            pb.applyExternalForce(
                self.ball.body,
                -1,
                force,
                [0.0, 0.0, 0.0],
                pb.LINK_FRAME,
                physicsClientId=self._cid,
            )
        pb.stepSimulation(physicsClientId=self._cid)

    def reset(self) -> None:
        """Put the robot at home with zero velocity and stop all motors at home."""
        self.reset_joints(self.home)

    def reset_joints(self, q: np.ndarray) -> None:
        """Teleport the controlled joints to ``q`` (shape (n,), rad) at rest, motors holding it."""
        cid = self._cid
        for index, qk in zip(self._joint_index, q, strict=True):
            pb.resetJointState(self.robot, index, float(qk), 0.0, physicsClientId=cid)
        self.set_joint_targets(np.asarray(q, dtype=float), None)

    def set_joint_positions(self, positions: np.ndarray, slots: list[int]) -> np.ndarray:
        """Teleport some controlled joints to ``positions`` (shape (k,), rad, clipped to the
        limits) at rest, their motors holding them there; return the positions applied."""
        cid = self._cid
        lim = self.limits
        idx = np.asarray(slots, dtype=int)
        applied = np.clip(np.asarray(positions, dtype=float), lim.lower[idx], lim.upper[idx])
        for slot, qk in zip(slots, applied.tolist(), strict=True):
            pb.resetJointState(self.robot, self._joint_index[slot], qk, 0.0, physicsClientId=cid)
        return self.set_joint_targets(applied, None, slots)

    # joints -----------------------------------------------------------------------------
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (rad) and velocities (rad/s) of the controlled joints, shape (n,)."""
        states = pb.getJointStates(self.robot, self._joint_index, physicsClientId=self._cid)
        return (
            np.array([s[0] for s in states]),
            np.array([s[1] for s in states]),
        )

    def joint_efforts(self) -> np.ndarray:
        """Torques (N m) the controlled joints' motors applied in the last physics step,
        shape (n,)."""
        states = pb.getJointStates(self.robot, self._joint_index, physicsClientId=self._cid)
        return np.array([s[3] for s in states])

    def set_joint_targets(
        self,
        positions: np.ndarray | None,
        velocities: np.ndarray | None,
        slots: list[int] | None = None,
    ) -> np.ndarray:
        """Command position or velocity targets, clipped to the joint limits.

        Parameters
        ----------
        positions : ndarray, shape (k,), rad, optional
            Position targets; the motor moves at most at the joint's velocity limit.
        velocities : ndarray, shape (k,), rad/s, optional
            Velocity targets (used when ``positions`` is None).
        slots : list of int, optional
            Which controlled joints (indices into :attr:`joint_handles`); all by default.

        Returns
        -------
        ndarray, shape (k,)
            The targets applied after clipping (rad or rad/s, as given).
        """
        slots = list(range(len(self._joint_index))) if slots is None else slots
        lim = self.limits
        idx = np.asarray(slots, dtype=int)
        if positions is not None:
            applied = np.clip(np.asarray(positions, dtype=float), lim.lower[idx], lim.upper[idx])
        else:
            vmax = lim.max_velocity[idx]
            applied = np.clip(np.asarray(velocities, dtype=float), -vmax, vmax)
        cid = self._cid
        gain = self.scene.robot.position_gain
        for slot, value in zip(slots, applied.tolist(), strict=True):
            index = self._joint_index[slot]
            if positions is not None:
                pb.setJointMotorControl2(
                    self.robot,
                    index,
                    pb.POSITION_CONTROL,
                    targetPosition=value,
                    force=float(lim.max_effort[slot]),
                    maxVelocity=float(lim.max_velocity[slot]),
                    positionGain=gain,
                    physicsClientId=cid,
                )
            else:
                pb.setJointMotorControl2(
                    self.robot,
                    index,
                    pb.VELOCITY_CONTROL,
                    targetVelocity=value,
                    force=float(lim.max_effort[slot]),
                    physicsClientId=cid,
                )
        return applied

    # poses and velocities ---------------------------------------------------------------
    def pose(self, handle: int) -> tuple[np.ndarray, np.ndarray]:
        """World position (m) and orientation quaternion (x, y, z, w) of any object."""
        obj = self._by_handle[handle]
        cid = self._cid
        if obj.type == "camera":
            return self._camera_pose[0].copy(), self._camera_pose[1].copy()
        if obj.type == "body":
            pos, orn = pb.getBasePositionAndOrientation(obj.body, physicsClientId=cid)
        else:
            state = pb.getLinkState(
                obj.body, obj.index, computeForwardKinematics=True, physicsClientId=cid
            )
            pos, orn = state[4], state[5]
        return np.array(pos), np.array(orn)

    def link_poses(self) -> list[tuple[str, np.ndarray, np.ndarray]]:
        """The robot's base and every link, in URDF order: name, world position (m) and
        orientation quaternion (x, y, z, w) of each link frame."""
        cid = self._cid
        pos, orn = pb.getBasePositionAndOrientation(self.robot, physicsClientId=cid)
        base = pb.getBodyInfo(self.robot, physicsClientId=cid)[0].decode()
        poses = [(base, np.array(pos), np.array(orn))]
        for j in range(pb.getNumJoints(self.robot, physicsClientId=cid)):
            name = pb.getJointInfo(self.robot, j, physicsClientId=cid)[12].decode()
            state = pb.getLinkState(
                self.robot, j, computeForwardKinematics=True, physicsClientId=cid
            )
            poses.append((name, np.array(state[4]), np.array(state[5])))
        return poses

    def velocity(self, handle: int) -> tuple[np.ndarray, np.ndarray]:
        """World linear (m/s) and angular (rad/s) velocity at the current step instant."""
        obj = self._by_handle[handle]
        cid = self._cid
        if obj.type == "camera":
            return np.zeros(3), np.zeros(3)
        if obj.type == "body":
            lin, ang = pb.getBaseVelocity(obj.body, physicsClientId=cid)
            lin = np.array(lin)
            if handle == self.ball.handle and handle not in self._kinematic:
                lin[2] -= self.gravity * self.dt / 2
            return lin, np.array(ang)
        state = pb.getLinkState(
            obj.body,
            obj.index,
            computeLinkVelocity=True,
            computeForwardKinematics=True,
            physicsClientId=cid,
        )
        return np.array(state[6]), np.array(state[7])

    def is_movable(self, handle: int) -> bool:
        """Whether :meth:`set_pose` and :meth:`set_velocity` apply to this object."""
        obj = self._by_handle[handle]
        return obj.type == "body" and obj.body != self.robot and obj.name != "floor"

    def set_pose(self, handle: int, position: np.ndarray, orientation: np.ndarray) -> None:
        """Teleport a free body, keeping its velocity (see :meth:`is_movable`)."""
        obj = self._by_handle[handle]
        cid = self._cid
        # resetBasePositionAndOrientation zeroes the twist; a teleport should keep it
        lin, ang = pb.getBaseVelocity(obj.body, physicsClientId=cid)
        pb.resetBasePositionAndOrientation(
            obj.body, position.tolist(), orientation.tolist(), physicsClientId=cid
        )
        pb.resetBaseVelocity(obj.body, lin, ang, physicsClientId=cid)

    def set_velocity(self, handle: int, linear: np.ndarray, angular: np.ndarray) -> None:
        """Set a free body's twist at the current step instant (see module notes)."""
        obj = self._by_handle[handle]
        lin = linear.astype(float).copy()
        if handle == self.ball.handle:
            lin[2] += self.gravity * self.dt / 2
        pb.resetBaseVelocity(obj.body, lin.tolist(), angular.tolist(), physicsClientId=self._cid)

    def set_kinematic(self, handle: int, on: bool) -> None:
        """Make the ball kinematic (massless: gravity and contacts leave it where it is put)
        or dynamic again, at rest; a no-op when it already is."""
        if on == (handle in self._kinematic):
            return
        obj = self._by_handle[handle]
        mass = 0.0 if on else self.scene.ball.mass
        pb.changeDynamics(obj.body, -1, mass=mass, physicsClientId=self._cid)
        if on:
            self._kinematic.add(handle)
            # a massless body still moves with its stored velocity: zero it
            pb.resetBaseVelocity(
                obj.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self._cid
            )
        else:
            self._kinematic.discard(handle)
            self.set_velocity(handle, np.zeros(3), np.zeros(3))

    def catch_point(self) -> np.ndarray:
        """World position of the catch-zone centre, shape (3,), m."""
        pos, orn = self.pose(self.ee.handle)
        offset = self.scene.robot.catch_offset
        if not any(offset):
            return pos
        rot = np.array(pb.getMatrixFromQuaternion(orn.tolist())).reshape(3, 3)
        return pos + rot @ np.array(offset)

    # inverse kinematics ----------------------------------------------------------------
    def solve_ik(
        self,
        targets: np.ndarray,
        seed: np.ndarray | None = None,
        approach: np.ndarray | None = None,
        tolerance: float = 1e-3,
    ) -> list[IKSolution]:
        """Joint positions that put the catch-zone centre on each target, in order.

        Damped least squares on PyBullet's Jacobian, a loop of our own rather than
        ``calculateInverseKinematics``: that one is 1-4 cm off from a cold start, takes a
        full orientation where an approach fixes only the tool axis, and reports no
        residual. Each iteration clips to the joint limits. A start that stalls above
        ``tolerance`` is followed by up to :data:`IK_RESTARTS` fixed ones (home, the middle
        of the limits, fixed random postures); the best is kept. The residual is measured
        by forward kinematics at the returned positions. The robot's joint states are put
        back bit for bit afterwards, so solving changes nothing in the simulation.

        Parameters
        ----------
        targets : ndarray, shape (k, 3), m, world
            Wanted catch-zone centres; each after the first is seeded with the solution of
            the one before (a path is solved as a path).
        seed : ndarray, shape (n_joints,), rad, optional
            Start of the first target (clipped to the limits); the current posture if None.
        approach : ndarray, shape (3,), optional
            Direction (world, any non-zero length) in which the ball travels as it arrives.
            The solver turns the tool axis (the end-effector link's axis from the flange
            through the catch-zone centre, the scene's ``catch_offset`` direction) towards
            ``-approach``, so the catch zone opens against the ball. Position comes first:
            the axis is corrected only in the null space of the position task.
        tolerance : float, m
            A target is ``reachable`` when its residual is at most this.

        Returns
        -------
        list of IKSolution
            One per target, in order.
        """
        cid = self._cid
        saved = pb.getJointStates(self.robot, self._movable, physicsClientId=cid)
        axis = None
        if approach is not None:
            axis = -np.asarray(approach, dtype=float) / np.linalg.norm(approach)
        try:
            q = self.joint_state()[0] if seed is None else np.asarray(seed, dtype=float)
            others = np.array([state[0] for state in saved])
            solutions = []
            for target in np.asarray(targets, dtype=float).reshape(-1, 3):
                solution = self._solve_target(target, q, axis, tolerance, others)
                solutions.append(solution)
                q = solution.positions
        finally:
            for joint, state in zip(self._movable, saved, strict=True):
                pb.resetJointState(self.robot, joint, state[0], state[1], physicsClientId=cid)
        return solutions

    def _reach_bound(self) -> tuple[np.ndarray, float]:
        """First controlled joint's origin (3,), m, and a bound on the catch-zone centre's
        distance from it, m: the sum of the rigid segments between consecutive joint
        origins and on to the catch-zone centre, whatever the posture (triangle
        inequality)."""
        cid = self._cid
        points = [
            np.array(pb.getLinkState(self.robot, j, physicsClientId=cid)[4])
            for j in self._joint_index
        ]
        points.append(self.catch_point())
        length = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
        return points[0], length

    def _solve_target(
        self,
        target: np.ndarray,
        seed: np.ndarray,
        axis: np.ndarray | None,
        tolerance: float,
        others: np.ndarray,
    ) -> IKSolution:
        best: IKSolution | None = None
        iterations = 0
        origin, reach = self._reach
        # other starts cannot help a target out of reach, only cost time
        beyond = np.linalg.norm(target - origin) > reach + tolerance
        for start in [seed] if beyond else [seed, *self._ik_starts]:
            q, used = self._descend(target, start, None, others)
            iterations += used
            solution = self._ik_solution(q, target, axis, tolerance, iterations)
            if best is None or solution.residual < best.residual:
                best = solution
            if solution.reachable:
                break
        assert best is not None
        if axis is not None:
            # turning the tool from a solved position keeps position first: the turned
            # posture is kept only if it holds the target as well
            q, used = self._descend(target, best.positions, axis, others)
            iterations += used
            turned = self._ik_solution(q, target, axis, tolerance, iterations)
            if turned.residual <= max(tolerance, best.residual):
                best = turned
        return IKSolution(
            best.positions, best.residual, best.reachable, iterations, best.approach_angle
        )

    def _descend(
        self, target: np.ndarray, start: np.ndarray, axis: np.ndarray | None, others: np.ndarray
    ) -> tuple[np.ndarray, int]:
        """Damped least squares from ``start``: the last posture and the iterations used."""
        lower, upper = self.limits.lower, self.limits.upper
        columns = self._ik_columns
        q_all = others.copy()
        zeros = [0.0] * len(self._movable)
        eye = np.eye(len(q_all[columns]))
        q = np.clip(start, lower, upper)
        # the position task returns the closest posture seen, never one worse than its start
        best, best_q, since = np.inf, q, 0
        for iteration in range(IK_MAX_ITERATIONS):
            point, rotation, com, com_rotation = self._forward(q)
            error = target - point
            distance = float(np.linalg.norm(error))
            if axis is None:
                if distance < IK_CONVERGED:
                    return q, iteration
                # no progress: stretched towards a target out of reach, or stuck at limits
                since = 0 if distance < best - IK_CONVERGED else since + 1
                if distance < best:
                    best, best_q = distance, q
                if since >= IK_PATIENCE:
                    return best_q, iteration
            if distance > IK_MAX_STEP:
                error *= IK_MAX_STEP / distance
            q_all[columns] = q
            # the Jacobian's point is in the frame of the link's centre of mass
            local = com_rotation.T @ (point - com)
            linear, angular = pb.calculateJacobian(
                self.robot,
                self.ee.index,
                local.tolist(),
                q_all.tolist(),
                zeros,
                zeros,
                physicsClientId=self._cid,
            )
            jp = np.array(linear)[:, columns]
            step = _dls(jp, error, IK_DAMPING)
            if axis is not None:
                tool = rotation @ self._tool_axis
                ja = -_skew(tool) @ np.array(angular)[:, columns]
                jp_inverse = jp.T @ np.linalg.inv(jp @ jp.T + IK_DAMPING**2 * np.eye(3))
                null = eye - jp_inverse @ jp
                turn = axis - tool
                size = float(np.linalg.norm(turn))
                if size > IK_MAX_TURN:
                    turn *= IK_MAX_TURN / size
                step = step + null @ _dls(ja @ null, turn - ja @ step, IK_DAMPING)
            q_next = np.clip(q + step, lower, upper)
            if np.max(np.abs(q_next - q)) < IK_CONVERGED:
                return (best_q if axis is None else q_next), iteration + 1
            q = q_next
        return (best_q if axis is None else q), IK_MAX_ITERATIONS

    def _forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Put the controlled joints at ``q`` (rad): catch-zone centre (3,), link rotation
        (3, 3), link centre of mass (3,) and its rotation (3, 3), world frame."""
        cid = self._cid
        for index, qk in zip(self._joint_index, q.tolist(), strict=True):
            pb.resetJointState(self.robot, index, qk, 0.0, physicsClientId=cid)
        state = pb.getLinkState(
            self.robot, self.ee.index, computeForwardKinematics=True, physicsClientId=cid
        )
        rotation = np.array(pb.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        com_rotation = np.array(pb.getMatrixFromQuaternion(state[1])).reshape(3, 3)
        point = np.array(state[4]) + rotation @ np.array(self.scene.robot.catch_offset)
        return point, rotation, np.array(state[0]), com_rotation

    def _ik_solution(
        self,
        q: np.ndarray,
        target: np.ndarray,
        axis: np.ndarray | None,
        tolerance: float,
        iterations: int,
    ) -> IKSolution:
        point, rotation, _, _ = self._forward(q)
        residual = float(np.linalg.norm(target - point))
        angle = None
        if axis is not None:
            angle = float(np.arccos(np.clip((rotation @ self._tool_axis) @ axis, -1.0, 1.0)))
        return IKSolution(q.copy(), residual, residual <= tolerance, iterations, angle)


def _dls(jacobian: np.ndarray, error: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares step ``J^T (J J^T + damping^2 I)^-1 error``, shape (n,)."""
    jjt = jacobian @ jacobian.T
    return jacobian.T @ np.linalg.solve(jjt + damping**2 * np.eye(len(jjt)), error)


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``_skew(a) @ b == np.cross(a, b)``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _look_at_pose(position, target, up) -> tuple[np.ndarray, np.ndarray]:
    """Camera pose with the optical axis along +z, x right and y down (OpenCV's frame)."""
    eye = np.asarray(position, dtype=float)
    forward = np.asarray(target, dtype=float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=float))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward], axis=1)
    return eye, Rotation.from_matrix(rotation).as_quat()

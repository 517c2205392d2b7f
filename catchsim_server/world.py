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

    # joints -----------------------------------------------------------------------------
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions (rad) and velocities (rad/s) of the controlled joints, shape (n,)."""
        states = pb.getJointStates(self.robot, self._joint_index, physicsClientId=self._cid)
        return (
            np.array([s[0] for s in states]),
            np.array([s[1] for s in states]),
        )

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

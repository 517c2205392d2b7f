"""Request, response and error examples of every command, for the OpenAPI document.

Values come from a ``catch_6dof`` server (seed 3): ball handle 25, joint handles 18-23.
``tests/test_openapi.py`` checks that every command has examples and that each validates
against the command's models (the request ones through the same strict parsing as a real
call), so they cannot drift from the code.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from catchsim_server.errors import CommandError, ErrorCode

JOINTS = [18, 19, 20, 21, 22, 23]
BALL = 25
_STATUS = {"state": "running", "synchronous": True, "time": 0.5, "step": 50}
_THROW = {
    "release_position": [3.2956, -0.2216, 1.3784],
    "release_velocity": [-6.2326, 0.801, 1.0916],
    "aim_point": [0.3434, 0.1578, 0.7949],
    "inside_aim": True,
    "landing_point": [-0.7738, 0.3014, 0.0],
    "flight_time": 0.6529,
    "phase_a_duration": 0.5838,
}
_SAMPLE = {
    "time": 0.035,
    "step": 4,
    "frame": 1,
    "available_step": 4,
    "hand": [3.6954, -0.2217, 1.1371],
    "hand_velocity": [0.2217, -1.4247, -0.0358],
    "hand_valid": True,
    "ball": [3.6976, -0.2117, 1.1439],
    "ball_velocity": [0.3188, -1.5175, -0.1347],
    "ball_valid": True,
}
_JOINTS = {
    "handles": JOINTS,
    "positions": [0.2, -0.3, -0.9, 0.0, -0.4, 0.0],
    "velocities": [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
}
_LEASE = {"holder": "alice", "expires_in": 9.99}
_IK_NEAR = {
    "positions": [0.2033, -0.2188, -0.6162, -0.0578, -0.357, -0.0004],
    "residual": 0.0,
    "reachable": True,
    "iterations": 5,
    "approach_angle": None,
}


@dataclass(frozen=True)
class Examples:
    """One command's examples.

    Attributes
    ----------
    requests : dict
        Named request bodies; the first is the one a docs page fills in.
    response : dict
        A 200 response body.
    errors : dict
        Error code -> a typical error of this command, for each code its handler raises;
        ``invalid_argument`` and ``unauthenticated`` (every command), ``internal`` (every
        command) and ``permission_denied`` (every control command, :data:`LEASE_HELD`) are
        added by the OpenAPI builder.
    """

    requests: dict[str, dict]
    response: dict
    errors: dict[ErrorCode, CommandError] = field(default_factory=dict)


LEASE_HELD = CommandError(
    "permission_denied", "client 'alice' holds the control lease for another 8.2 s"
)
"""What every control command may get: another client holds the lease."""
INTERNAL = CommandError("internal", "KeyError: 'ball'")
"""What any command may get from a server bug: the exception, as the service reports it."""
_NO_BALL = CommandError("not_found", f"no object with handle {BALL + 100}", "handle")
_HIDDEN = CommandError(
    "permission_denied",
    "scene catch_6dof does not allow reading the true state of 'ball'",
    "handle",
)

EXAMPLES: dict[str, Examples] = {
    "info": Examples(
        {"no fields": {}},
        {
            "version": "0.1.0",
            "scene": "catch_6dof",
            "physics_dt": 0.0025,
            "control_dt": 0.01,
            "objects": [
                {"name": "floor", "handle": 16, "type": "body", "parent": None},
                {"name": "xarm6", "handle": 17, "type": "body", "parent": None},
                *(
                    {"name": f"joint{i + 1}", "handle": h, "type": "joint", "parent": h - 1}
                    for i, h in enumerate(JOINTS)
                ),
                {"name": "end_effector", "handle": 24, "type": "link", "parent": JOINTS[-1]},
                {"name": "ball", "handle": BALL, "type": "body", "parent": None},
                {"name": "hand", "handle": 26, "type": "body", "parent": None},
                {"name": "depth_camera", "handle": 27, "type": "camera", "parent": None},
            ],
            "joint_handles": JOINTS,
            "joint_lower": [-6.2832, -2.059, -3.927, -6.2832, -1.693, -6.2832],
            "joint_upper": [6.2832, 2.0944, 0.192, 6.2832, 3.1416, 6.2832],
            "joint_max_velocity": [3.14] * 6,
            "catch_radius": 0.05,
            "ball_radius": 0.035,
            "gravity": 9.810665,
            "state": "stopped",
            "synchronous": True,
            "time": 0.0,
            "step": 0,
            "seed": 3,
        },
    ),
    "get_object_handle": Examples(
        {"ball": {"name": "ball"}},
        {"handle": BALL},
        {"not_found": CommandError("not_found", "no object named 'bal'", "name")},
    ),
    "get_status": Examples({"no fields": {}}, _STATUS),
    "start": Examples({"no fields": {}}, {**_STATUS, "time": 0.0, "step": 0}),
    "stop": Examples({"no fields": {}}, {**_STATUS, "state": "stopped", "time": 0.0, "step": 0}),
    "pause": Examples(
        {"no fields": {}},
        {**_STATUS, "state": "paused"},
        {"failed_precondition": CommandError("failed_precondition", "cannot pause while stopped")},
    ),
    "reset": Examples(
        {"reseed": {"seed": 287}, "keep the seed": {}},
        {**_STATUS, "time": 0.0, "step": 0},
    ),
    "set_synchronous": Examples({"on": {"enabled": True}}, {**_STATUS, "state": "stopped"}),
    "step": Examples(
        {
            "with joint targets": {
                "n": 20,
                "joint_targets": {"handles": JOINTS, "positions": _JOINTS["positions"]},
            },
            "one step": {},
            "with an end-effector target": {"n": 5, "ee_target": {"position": [0.45, 0.1, 1.0]}},
        },
        {
            "time": 0.05,
            "step": 5,
            "joints": _JOINTS,
            "ee_position": [0.476, 0.0674, 1.0995],
            "ik": _IK_NEAR,
            "tracker": [_SAMPLE],
            "events": [
                {
                    "type": "floor",
                    "time": 0.9325,
                    "step": 94,
                    "throw": 1,
                    "position": [-1.73, 0.5, 0.032],
                    "distance": 2.5076,
                }
            ],
        },
        {
            "failed_precondition": CommandError(
                "failed_precondition", "cannot step while stopped; send start"
            ),
            "not_found": CommandError(
                "not_found", "no object with handle 99", "joint_targets.handles.0"
            ),
        },
    ),
    "get_object_pose": Examples(
        {"ball": {"handle": BALL}},
        {"position": [3.6318, -0.3195, 1.6505], "orientation": [0.0, 0.0, 0.0, 1.0]},
        {"not_found": _NO_BALL, "permission_denied": _HIDDEN},
    ),
    "set_object_pose": Examples(
        {
            "ball": {"handle": BALL, "position": [2.0, 0.5, 1.5]},
            "with orientation": {
                "handle": BALL,
                "position": [2.0, 0.5, 1.5],
                "orientation": [0.0, 0.0, 0.0, 1.0],
            },
        },
        {"position": [2.0, 0.5, 1.5], "orientation": [0.0, 0.0, 0.0, 1.0]},
        {"not_found": _NO_BALL},
    ),
    "get_object_velocity": Examples(
        {"ball": {"handle": BALL}},
        {"linear": [-4.0, 0.0, 3.0], "angular": [0.0, 0.0, 0.0]},
        {"not_found": _NO_BALL, "permission_denied": _HIDDEN},
    ),
    "set_object_velocity": Examples(
        {"launch the ball": {"handle": BALL, "linear": [-4.0, 0.0, 3.0]}},
        {"linear": [-4.0, 0.0, 3.0], "angular": [0.0, 0.0, 0.0]},
        {"not_found": _NO_BALL},
    ),
    "get_joint_state": Examples(
        {"two joints": {"handles": JOINTS[:2]}, "all joints": {}},
        {
            "handles": JOINTS[:2],
            "positions": [0.2, -0.3],
            "velocities": [0.0, 0.0],
            "efforts": [0.0, -12.3841],
        },
        {"not_found": CommandError("not_found", "no object with handle 99", "handles.0")},
    ),
    "set_joint_targets": Examples(
        {
            "velocities": {"handles": JOINTS[:2], "velocities": [0.5, -9.0]},
            "positions": {"handles": JOINTS, "positions": _JOINTS["positions"]},
        },
        {"handles": JOINTS[:2], "positions": None, "velocities": [0.5, -3.14]},
        {"not_found": CommandError("not_found", "no object with handle 99", "handles.0")},
    ),
    "set_joint_positions": Examples(
        {"teleport two joints": {"handles": JOINTS[:2], "positions": [0.5, -0.3]}},
        {"handles": JOINTS[:2], "positions": [0.5, -0.3], "velocities": None},
        {"not_found": CommandError("not_found", "no object with handle 99", "handles.0")},
    ),
    "solve_ik": Examples(
        {
            "a path and a target out of reach": {
                "targets": [[0.45, 0.1, 1.0], [0.5, 0.1, 1.05], [3.0, 0.0, 1.0]]
            },
            "facing the ball": {"targets": [[0.45, 0.1, 1.0]], "approach": [-1.0, 0.0, 0.0]},
        },
        {
            "results": [
                _IK_NEAR,
                {
                    "positions": [0.1857, -0.0986, -0.8438, -0.0488, -0.3543, 0.0],
                    "residual": 0.0,
                    "reachable": True,
                    "iterations": 4,
                    "approach_angle": None,
                },
                {
                    "positions": [0.004, 1.272, -2.5732, 0.0066, 0.0228, 0.1027],
                    "residual": 2.2006,
                    "reachable": False,
                    "iterations": 29,
                    "approach_angle": None,
                },
            ],
            "joint_handles": JOINTS,
        },
    ),
    "set_signal": Examples(
        {"float": {"name": "gain", "value": 2.5}, "string": {"name": "label", "value": "left"}},
        {"name": "gain", "value": 2.5, "cleared": None},
        {
            "failed_precondition": CommandError(
                "failed_precondition", "at most 1024 signals", "name"
            )
        },
    ),
    "get_signal": Examples(
        {"gain": {"name": "gain"}},
        {"name": "gain", "value": 2.5, "cleared": None},
        {"not_found": CommandError("not_found", "no signal 'gain'", "name")},
    ),
    "clear_signal": Examples(
        {"gain": {"name": "gain"}}, {"name": "gain", "value": None, "cleared": True}
    ),
    "acquire_control": Examples({"no fields": {}}, _LEASE),
    "release_control": Examples({"no fields": {}}, {"holder": None, "expires_in": 0.0}),
    "get_lease": Examples({"no fields": {}}, _LEASE),
    "throw": Examples(
        {
            "by seed": {"seed": 7},
            "next of the seed stream": {},
            "explicit release": {
                "release": {"position": [3.3, -0.2, 1.4], "velocity": [-6.2, 0.8, 1.1]}
            },
        },
        {
            "throw_id": 1,
            "seed": 7,
            "start_time": 0.0,
            "release_time": 0.5838,
            "throw": _THROW,
        },
        {
            "failed_precondition": CommandError(
                "failed_precondition",
                "throw 1 is still in flight; wait for its catch or landing",
            )
        },
    ),
    "get_tracker_samples": Examples(
        {"since step 4": {"since_step": 4}, "all kept": {}},
        {"samples": [_SAMPLE], "step": 5},
    ),
    "get_camera_image": Examples(
        {
            "rgb only": {"depth": False},
            "rgb and depth": {},
            "observer at 640x480": {
                "width": 640,
                "height": 480,
                "eye": [-0.8, -3.2, 2.0],
                "target": [1.6, 0.0, 1.1],
                "depth": False,
            },
        },
        {
            "name": "depth_camera",
            "width": 160,
            "height": 120,
            "time": 0.0,
            "step": 0,
            "rate_hz": 30.0,
            "rgb": "iVBORw0KGgoAAAANSUhEUgAAAKAAAAB4CAIAAAD6...",
            "depth": None,
            "near": 0.4,
            "far": 8.0,
            "intrinsics": {
                "width": 160,
                "height": 120,
                "fx": 152.3189,
                "fy": 152.3189,
                "cx": 80.0,
                "cy": 60.0,
            },
            "view_matrix": [1.0, 0.0, 0.0, 0.0, 0.0, 0.0499, -0.9988, 0.0]
            + [0.0, 0.9988, 0.0499, 0.0, -2.0, -1.2984, -4.0699, 1.0],
            "projection_matrix": [1.904, 0.0, 0.0, 0.0, 0.0, 2.5386, 0.0, 0.0]
            + [0.0, 0.0, -1.1053, -1.0, 0.0, 0.0, -0.8421, 0.0],
        },
        {
            "not_found": CommandError(
                "not_found", "no camera named 'cam' (have 'depth_camera')", "name"
            ),
            "failed_precondition": CommandError(
                "failed_precondition", "camera 'depth_camera' is disabled", "name"
            ),
            "internal": CommandError("internal", "PNG encoding failed"),
        },
    ),
    "get_link_poses": Examples(
        {"no fields": {}},
        {
            "time": 0.5,
            "step": 50,
            "links": [
                {"name": "world", "position": [0.0, 0.0, 0.6], "orientation": [0, 0, 0, 1.0]},
                {"name": "link1", "position": [0.0, 0.0, 0.867], "orientation": [0, 0, 0, 1.0]},
                {
                    "name": "link6",
                    "position": [0.4091, 0.0, 1.1815],
                    "orientation": [0.6967, 0.0, 0.7174, 0.0],
                },
            ],
            "ball": [3.6318, -0.3195, 1.6505],
            "hand": [3.6318, -0.3195, 1.6035],
            "ee_position": [0.4591, 0.0, 1.183],
        },
    ),
    "get_ground_truth": Examples(
        {"no fields": {}},
        {
            "time": 0.5,
            "step": 50,
            "phase": "phase_a",
            "ball": {"position": [3.7743, -0.2817, 1.2907], "velocity": [-4.7835, 0.5702, 0.9665]},
            "hand": {"position": [3.7743, -0.2817, 1.2907], "velocity": [-4.7835, 0.5702, 0.9665]},
            "throw_id": 1,
            "throw_seed": 7,
            "start_time": 0.0,
            "release_time": 0.5838,
            "throw": _THROW,
        },
        {
            "permission_denied": CommandError(
                "permission_denied", "scene catch_6dof does not allow privileged reads"
            )
        },
    ),
    "add_log": Examples(
        {"a note": {"message": "throw 3: aiming at x = 0.45 m"}},
        {"logged": True},
    ),
    "batch": Examples(
        {
            "two joint targets and a signal": {
                "commands": [
                    {
                        "command": "set_joint_targets",
                        "request": {"handles": [JOINTS[0]], "positions": [0.2]},
                    },
                    {
                        "command": "set_joint_targets",
                        "request": {"handles": [JOINTS[1]], "positions": [-0.3]},
                    },
                    {"command": "set_signal", "request": {"name": "phase", "value": 2}},
                ]
            }
        },
        {
            "replies": [
                {"handles": [JOINTS[0]], "positions": [0.2], "velocities": None},
                {"handles": [JOINTS[1]], "positions": [-0.3], "velocities": None},
                {"name": "phase", "value": 2, "cleared": None},
            ]
        },
        {
            "not_found": CommandError(
                "not_found",
                "commands.1 (set_joint_targets): no object with handle 99",
                "commands.1.request.handles.0",
            ),
            "failed_precondition": CommandError(
                "failed_precondition",
                "commands.2 (set_signal): at most 1024 signals",
                "commands.2.request.name",
            ),
        },
    ),
}

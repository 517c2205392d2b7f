"""The studies of docs/method.md, each one module with ``add_arguments(parser)`` and ``run(args)``.

``EXPERIMENTS`` maps the name used on the command line (``catchsim experiment NAME``) to the
module that holds it and one sentence on what it measures, the ``--help`` text, so the
parser has it without importing the module; modules are imported only when chosen so torch
stays out of start-up.
"""

EXPERIMENTS: dict[str, tuple[str, str]] = {
    "anticipation": (
        "catchsim_client.experiments.anticipation",
        "Measures the release-state test error of the one-, two- and four-network archetypes "
        "against hidden neurons, and 3R catching success of the classical, anticipation and "
        "oracle methods.",
    ),
    "lcurve": (
        "catchsim_client.experiments.lcurve",
        "Measures the release-state error against the number L of phase-A samples fed to the "
        "network.",
    ),
    "snr": (
        "catchsim_client.experiments.snr",
        "Measures the catching success of each method against the sensor's signal-to-noise "
        "ratio (20 to 60 dB).",
    ),
    "switching": (
        "catchsim_client.experiments.switching",
        "Measures the catching success against the classical start sample m and the "
        "anticipation method's switch sample k.",
    ),
    "joint_speed": (
        "catchsim_client.experiments.joint_speed",
        "Measures the catching success of each method against the arm's maximum joint speed (1 "
        "to 6 rad/s).",
    ),
    "window": (
        "catchsim_client.experiments.window",
        "Measures the test error and catching success with 20 against 30 phase-A hand samples "
        "as input.",
    ),
    "clusters": (
        "catchsim_client.experiments.clusters",
        "Measures the test error and catching success per k-means cluster of the throws (by "
        "release velocity and by landing point), one network per cluster.",
    ),
    "static_thrower": (
        "catchsim_client.experiments.static_thrower",
        "Measures how a network trained on a thrower at one fixed spot does on its own and on "
        "varied throws, against one trained on varied throws.",
    ),
    "fused": (
        "catchsim_client.experiments.fused_study",
        "Measures the fused estimator's consistency (NEES of its prior and posterior), its "
        "catch-point error against time since release beside the other methods, and its "
        "success against the better of anticipation and classical.",
    ),
    "server_catch": (
        "catchsim_client.experiments.server_catch",
        "Measures the catching success of the 3R methods closed over the wire against a served "
        "catch_3r scene (PyBullet, tracker at 40 dB, the server judges each catch).",
    ),
    "catch6": (
        "catchsim_client.experiments.catch6",
        "Measures the 6-DOF xArm6's catching success over the wire with the Cartesian DMP "
        "and the depth camera, for the classical, anticipation and oracle methods.",
    ),
    "results": (
        "catchsim_client.experiments.results_page",
        "Measures nothing new: rebuilds docs/results.md from the studies' output folders "
        "and publishes their per-trial outcomes in docs/data/.",
    ),
    "dmp": (
        "catchsim_client.experiments.dmp_figures",
        "Measures how well dynamic movement primitives learned from one minimum-jerk "
        "demonstration reproduce it and reach new goals, time scales and final velocities "
        "(figures).",
    ),
    "tracker": (
        "catchsim_client.experiments.tracker_pictures",
        "Draws the depth-camera tracker at work: a depth frame with its detections and one "
        "tracked throw against the truth.",
    ),
}

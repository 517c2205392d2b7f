"""The studies of METHOD.md, each one module with ``add_arguments(parser)`` and ``run(args)``.

``EXPERIMENTS`` maps the name used on the command line (``catchsim experiment NAME``) to the
module that holds it; modules are imported only when chosen so torch stays out of start-up.
"""

EXPERIMENTS: dict[str, str] = {
    "anticipation": "catchsim_client.experiments.anticipation",
    "lcurve": "catchsim_client.experiments.lcurve",
    "snr": "catchsim_client.experiments.snr",
    "switching": "catchsim_client.experiments.switching",
    "joint_speed": "catchsim_client.experiments.joint_speed",
    "window": "catchsim_client.experiments.window",
    "clusters": "catchsim_client.experiments.clusters",
    "static_thrower": "catchsim_client.experiments.static_thrower",
    "server_catch": "catchsim_client.experiments.server_catch",
    # The xArm6 catches over the wire with the Cartesian DMP and the camera, per method.
    "catch6": "catchsim_client.experiments.catch6",
    "results": "catchsim_client.experiments.results_page",
    "dmp": "catchsim_client.experiments.dmp_figures",
    "tracker": "catchsim_client.experiments.tracker_pictures",
}

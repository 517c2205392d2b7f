"""The studies of METHOD.md, each one module with ``add_arguments(parser)`` and ``run(args)``.

``EXPERIMENTS`` maps the name used on the command line (``catchsim experiment NAME``) to the
module that holds it; modules are imported only when chosen so torch stays out of start-up.
"""

EXPERIMENTS: dict[str, str] = {
    "anticipation": "catchsim_client.experiments.anticipation",
    "dmp": "catchsim_client.experiments.dmp_figures",
    "tracker": "catchsim_client.experiments.tracker_pictures",
}

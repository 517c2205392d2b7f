"""catchsim scene server: headless PyBullet world served over zenoh and HTTP."""

__version__ = "0.1.0"

SHARED_MODULES = (
    "catchsim_server.constants",
    "catchsim_server.thrower",
    "catchsim_server.scene",
    "catchsim_server.tracker.config",
    "catchsim_server.tracker.camera",
    "catchsim_server.tracker.noise",
    "catchsim_server.tracker.ideal",
    "catchsim_server.catching",
    "catchsim_server.transports.zenoh_config",
)
"""The modules the client may import from the server package: PyBullet-free, with no
server state (gravity and field types, the throw model, the scene schema, the camera model,
the noise models, kinematic tracks, the catch rule, the zenoh session config). Everything
else of the server is reached only over the wire; ``tests/test_boundaries.py`` holds both
sides to this."""

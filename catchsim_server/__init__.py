"""catchsim scene server: headless PyBullet world served over zenoh and HTTP."""

__version__ = "0.1.0"

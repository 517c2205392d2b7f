"""catchsim client: the MATLAB-remote-API-shaped client, predictors, controllers, experiments.

Installed under the import name ``catchsim_client`` (source folder ``clients/matlab_like``).
"""

__version__ = "0.1.0"

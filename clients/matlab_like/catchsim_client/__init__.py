"""catchsim client: the MATLAB-remote-API-shaped client, predictors, controllers, experiments.

Imported as ``catchsim_client`` from ``clients/matlab_like/catchsim_client/``: the folder
and the import name agree, so tools that follow imports statically find every module.
"""

__version__ = "0.1.0"

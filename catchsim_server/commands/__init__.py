"""The commands: typed request/response models and one handler each, by concept.

Units are SI (m, s, rad, m/s, rad/s); frames are world; quaternions are (x, y, z, w); time
is simulation time in seconds plus the integer control-step count. Handlers parse, call
the service's verbs and convert; every one checks all of its request before changing
anything, so a refused command changes nothing.

Importing this package registers every command in
:data:`catchsim_server.registry.REGISTRY`, in the order of the modules below (the order of
docs/api.md).
"""

# isort: off
# the order registers the commands in the order of docs/api.md
from catchsim_server.commands import simulation  # noqa: F401
from catchsim_server.commands import objects  # noqa: F401
from catchsim_server.commands import joints  # noqa: F401
from catchsim_server.commands import ik  # noqa: F401
from catchsim_server.commands import signals  # noqa: F401
from catchsim_server.commands import lease  # noqa: F401
from catchsim_server.commands import perception  # noqa: F401
from catchsim_server.commands import log  # noqa: F401
from catchsim_server.commands import batch  # noqa: F401
# isort: on

#!/usr/bin/env bash
# Quick start, command 1: set up, then run the headline experiment (quick version):
# 1. the dissertation's anticipation study (docs/method.md sections 2-3, kinematic 3R arm, no
#    server), printing the success table of the classical, anticipation and oracle methods;
# 2. the same study closed over the wire: an embedded catch_3r scene server (started on
#    free loopback ports and stopped afterwards) throws, tracks and judges the catches;
# 3. the 6-DOF catch on the default scene catch_6dof (docs/catch6.md): the xArm6 driven by
#    a DMP re-targeted to the server's IK posture of each new catch point, seeing the ball
#    only through the rendered depth camera (and, as a comparison row, the ideal tracker).
# Results land in results/anticipation/, results/server_catch/ and results/catch6/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh" learn
cd "$root"
"$root/.venv/bin/catchsim" experiment anticipation --quick --out results/anticipation "$@"
"$root/.venv/bin/catchsim" experiment server_catch --quick --out results/server_catch "$@"
"$root/.venv/bin/catchsim" experiment catch6 --quick --out results/catch6 "$@"

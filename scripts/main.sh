#!/usr/bin/env bash
# Quick start, command 1: set up, then run the headline experiment (quick version):
# 1. the dissertation's anticipation study (docs/method.md sections 2-3, kinematic 3R arm, no
#    server), printing the success table of the classical, anticipation and oracle methods;
# 2. the same study closed over the wire: an embedded catch_3r scene server (started on
#    free loopback ports and stopped afterwards) throws, tracks and judges the catches.
# Results land in results/anticipation/ and results/server_catch/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
cd "$root"
"$root/.venv/bin/catchsim" experiment anticipation --quick --out results/anticipation "$@"
"$root/.venv/bin/catchsim" experiment server_catch --quick --out results/server_catch "$@"

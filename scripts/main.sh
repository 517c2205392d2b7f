#!/usr/bin/env bash
# Quick start, command 1: set up, then run the headline experiment (quick version): the
# dissertation's anticipation study (METHOD.md chapter 3), printing the success table of
# the classical, anticipation and oracle methods. Results land in results/anticipation/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
cd "$root"
"$root/.venv/bin/catchsim" experiment anticipation --quick --out results/anticipation "$@"

#!/usr/bin/env bash
# Quick start, command 1: set up, then run the headline experiment on the built-in default scene.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
exec "$root/.venv/bin/catchsim" demo "$@"

#!/usr/bin/env bash
# Creates .venv (Python 3.11) and installs catchsim with the extras given as the first
# argument, by default learn,dev,cluster,gym,view (the test suite's: the Ray, Gymnasium and
# rerun tests run in it; Ray ~80 MB, rerun ~170 MB); main.sh asks for learn only, as the
# headline run needs none of them.
# Run by main.sh and test.sh; safe to run again (pip skips what is already there).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
py="${PYTHON:-}"
if [ -z "$py" ]; then
    for cand in python3.11 python3; do
        if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
            py="$cand"; break
        fi
    done
fi
[ -n "$py" ] || { echo "catchsim needs Python 3.11 (PyBullet's wheel exists for 3.11); set PYTHON=..." >&2; exit 1; }
if [ ! -x "$root/.venv/bin/python" ]; then
    "$py" -m venv "$root/.venv"
fi
"$root/.venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    -c "$root/constraints.txt" -e "$root[${1:-learn,dev,cluster,gym,view}]"

#!/usr/bin/env bash
# Refresh requirements.lock: every transitive dependency of fes-bench (with the test extra) at
# the newest release pyproject.toml allows, resolved by uv for CPython 3.11 on Linux, the
# interpreter CI tests. uv comes from PyPI into a throw-away virtual environment.
#
#   tools/refresh_lock.sh            # newest allowed releases
#   tools/refresh_lock.sh --dry-run  # print the lock it would write
#
# Then run README.md's test command (it installs through the new lock) and commit the lock only
# if the suite passes: the lock is a list of versions the suite passed with.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install --quiet 'uv>=0.5'
out=requirements.lock
[ "${1:-}" = "--dry-run" ] && out="$tmp/requirements.lock"
"$tmp/venv/bin/uv" pip compile pyproject.toml --extra test --upgrade \
  --python-version 3.11 --python-platform x86_64-unknown-linux-gnu \
  --no-emit-package fes-bench --custom-compile-command "tools/refresh_lock.sh" \
  --output-file "$out" --quiet
[ "${1:-}" = "--dry-run" ] && cat "$out"
echo "wrote $out"

#!/usr/bin/env bash
# Run the test suite (default: everything configured in pyproject.toml, doctests included).
#   bash scripts/test.sh                       # whole suite
#   bash scripts/test.sh tests/test_convert.py -x   # any pytest arguments, paths relative to the repo root
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup-env.sh

rc=0
OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" python -m pytest "$@" || rc=$?
if [ "$rc" -eq 5 ]; then
    echo "test.sh: FAILED: pytest collected no tests (exit code 5); the suite must exist -" \
        "check the paths given (${*:-testpaths in pyproject.toml})" >&2
    exit 1
fi
exit "$rc"

#!/usr/bin/env bash
# Set up (fast when already done) and run the whole test suite: scripts/test.sh [pytest args]
# pytest exits 5 when it collects no test; that is a failure here too, never a pass.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$ROOT/scripts/setup.sh"
set +u
# shellcheck disable=SC1091
source "$ROOT/env.sh"
set -u
cd "$ROOT"
exec python -m pytest "$@"

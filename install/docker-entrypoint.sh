#!/usr/bin/env bash
# Container entry point: `demo NAME [ARGS]` runs demos/NAME.py (or demos/NAME.toml) with its
# outputs in /outputs/NAME; anything else is run as a command (morphofold ..., bash, mpirun ...).
set -euo pipefail
if [ "${1:-}" = "demo" ]; then
    name="${2:-default}"
    shift $(( $# >= 2 ? 2 : 1 ))
    exec morphofold demo "$name" --out "${MORPHOFOLD_OUTPUT_ROOT:-/outputs}/$name" "$@"
fi
exec "$@"

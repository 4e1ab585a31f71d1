#!/usr/bin/env bash
# Build the Zenoh router, zenohd, from crates.io once per machine and cache it.
#
# The version matches the eclipse-zenoh wheel (1.10.x line). A fresh machine takes about 9
# minutes on 2 cores; afterwards this script only checks the cached binary. Prints its path.
# BROOKS_ZENOHD_ROOT overrides the cache folder; `brooks` finds the binary there too.
set -euo pipefail
VERSION="${BROOKS_ZENOHD_VERSION:-1.10.2}"
ROOT="${BROOKS_ZENOHD_ROOT:-${XDG_CACHE_HOME:-$HOME/.cache}/brooks/zenohd-$VERSION}"
BIN="$ROOT/bin/zenohd"

if [ -x "$BIN" ] && "$BIN" --version 2>/dev/null | grep -q "v$VERSION"; then
    echo "$BIN"
    exit 0
fi
if ! command -v cargo >/dev/null; then
    echo "install-zenohd: cargo not found; install Rust (https://rustup.rs) or set BROOKS_ZENOHD" >&2
    exit 1
fi
echo "install-zenohd: building zenohd $VERSION into $ROOT (about 9 minutes on 2 cores)" >&2
mkdir -p "$ROOT"
CARGO_TARGET_DIR="$ROOT/target" cargo install zenohd --version "$VERSION" --locked \
    --root "$ROOT" --quiet >&2
rm -rf "$ROOT/target"
"$BIN" --version >&2
echo "$BIN"

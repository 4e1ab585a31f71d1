#!/usr/bin/env bash
# Installs Debian's Chromium for the dashboard's browser tests, once. Playwright drives it through
# executable_path=/usr/bin/chromium; `playwright install` (a browser download) is never used.
set -euo pipefail
if [ -x /usr/bin/chromium ]; then exit 0; fi
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq chromium >/dev/null

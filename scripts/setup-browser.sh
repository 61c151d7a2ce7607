#!/usr/bin/env bash
# Installs Debian's Chromium and ChromeDriver for the live view's browser test
# (python/tests/test_view.py), when they are missing. A no-op when both are on PATH.
#
# Needs apt-get and root (or sudo); elsewhere it says what to install and fails, rather than
# letting the test skip: the view is tested in a real browser or not at all.
set -euo pipefail
if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; then
  exit 0
fi
SUDO=()
if [[ $(id -u) -ne 0 ]]; then
  if command -v sudo >/dev/null 2>&1; then
    SUDO=(sudo)
  else
    echo "setup-browser: needs Chromium and ChromeDriver (Debian: apt-get install chromium chromium-driver) and is not root" >&2
    exit 1
  fi
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "setup-browser: install Chromium and its ChromeDriver (chromium, chromedriver on PATH), then rerun" >&2
  exit 1
fi
echo "setup-browser: installing chromium and chromium-driver (Debian packages) ..." >&2
"${SUDO[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${SUDO[@]}" apt-get install -y -qq chromium chromium-driver >/dev/null
chromium --version >&2

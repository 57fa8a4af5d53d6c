#!/usr/bin/env bash
# Installs surfels with its test dependencies (and Debian's chromium for the UI tests
# when it is missing), then runs the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install -q -e '.[test]'
if ! command -v chromium >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
      || echo "warning: could not install chromium; UI tests will be skipped" >&2
  fi
fi
python -m pytest -q "$@"

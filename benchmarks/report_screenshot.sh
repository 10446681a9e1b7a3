#!/usr/bin/env bash
# Screenshot a report.html in headless Chromium (a real browser check of the report).
#   bash benchmarks/report_screenshot.sh out/demo/report.html out/demo/report.png [WIDTH,HEIGHT]
# Needs Debian's chromium (apt-get install chromium). The window defaults to 1400,2600.
set -euo pipefail
report=$(realpath "$1"); shot=$(realpath -m "${2:-${1%.html}.png}"); size=${3:-1400,2600}
profile=$(mktemp -d)
trap 'rm -rf "$profile"' EXIT
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync --hide-scrollbars \
  --user-data-dir="$profile" --window-size="$size" --screenshot="$shot" "file://$report" 2>/dev/null
echo "$shot"

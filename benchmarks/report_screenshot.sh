#!/usr/bin/env bash
# Screenshot a run's report.html in headless Chromium (a real browser check of the report).
#   bash benchmarks/report_screenshot.sh out/demo/report.html out/demo/report.png
# Needs Debian's chromium (apt-get install chromium).
set -euo pipefail
report=$(realpath "$1"); shot=$(realpath -m "${2:-${1%.html}.png}")
profile=$(mktemp -d)
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync \
  --user-data-dir="$profile" --window-size=1400,2600 --screenshot="$shot" "file://$report" 2>/dev/null
rm -rf "$profile"
echo "$shot"

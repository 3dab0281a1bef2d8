#!/usr/bin/env bash
# Install the system packages the project needs, only when they are missing (Debian/Ubuntu): the libraries
# the Python wheels load, and Chromium, the real browser the operator page's test drives (Playwright runs
# the system's Chromium; it downloads no browser).
set -euo pipefail
missing=()
for pkg in libusb-1.0-0 libgl1 libgomp1 chromium; do
  dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "Installing system libraries: ${missing[*]}"
sudo_cmd=""
[ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
$sudo_cmd apt-get update -q
$sudo_cmd apt-get install -y -q --no-install-recommends "${missing[@]}"

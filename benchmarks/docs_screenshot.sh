#!/usr/bin/env bash
# Screenshot of the grasp server's /docs rendered by headless Chromium with its network features off:
# the page must render from the server's own assets, with no CDN.
#   bash benchmarks/docs_screenshot.sh [MODEL.onnx] [OUT.png]
# Needs chromium (Debian: apt-get install -y chromium). Not part of the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
model="${1:-models/adqn.onnx}"
out="${2:-benchmarks/figures/serve-docs-offline.png}"
adqn="${ADQN:-.venv/bin/adqn}"
port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
profile="$(mktemp -d)"
log="$(mktemp)"
"$adqn" serve --model "$model" --port "$port" --threads 1 >"$log" 2>&1 &
server=$!
trap 'kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; rm -rf "$profile" "$log"' EXIT
for _ in $(seq 120); do
    if python3 -c "import sys, urllib.request; urllib.request.urlopen('http://127.0.0.1:$port/readyz', timeout=1)" 2>/dev/null; then
        break
    fi
    kill -0 "$server" 2>/dev/null || { cat "$log"; exit 1; }
    sleep 0.5
done
mkdir -p "$(dirname "$out")"
chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking \
    --disable-component-update --disable-sync --user-data-dir="$profile" --window-size=1280,900 \
    --virtual-time-budget=5000 --screenshot="$out" "http://127.0.0.1:$port/docs" 2>/dev/null
grep -E "server.app|uvicorn.access" "$log" || true
echo "wrote $out"

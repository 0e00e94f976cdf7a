#!/usr/bin/env bash
# Prepares, on the development machine, what the GPU check on a lent device machine needs
# (that machine reaches no network, so it cannot fetch crates): stripped release builds of
# `pdesync` and of the GPU test binary, and Debian's Vulkan loader, in .device/ (ignored by
# git; the device tool's `carry` takes it along, about 16 MB).
#
#   bash scripts/device/prepare.sh
#   device run: carry [".device"], command "bash scripts/device/check.sh", timeout_s 480
set -euo pipefail
cd "$(dirname "$0")/../.."
grep -qx '/.device/' .git/info/exclude 2>/dev/null || echo '/.device/' >> .git/info/exclude
rm -rf .device && mkdir -p .device/deb
cargo build --release
tests=$(cargo test --release --test gpu --no-run 2>&1 | grep -o 'target/release/deps/gpu-[0-9a-f]*' | tail -n 1)
[ -x "$tests" ] || { echo "no GPU test binary found" >&2; exit 1; }
strip -o .device/pdesync target/release/pdesync
strip -o .device/gpu-tests "$tests"
git rev-parse --short=12 HEAD > .device/commit
(cd .device/deb && apt-get download libvulkan1 >/dev/null)
du -sh .device

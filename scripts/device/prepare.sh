#!/usr/bin/env bash
# Prepares, on the development machine, what the GPU check on a lent device machine needs
# (that machine reaches no network, so it cannot fetch crates): stripped release builds of
# `pdesync` and of the GPU test binary, Debian's Vulkan loader, and the peers of
# ../shared/peers/ (the JAX peer is the GPU peer check.sh times on the same card), in .device/
# (ignored by git; the device tool's `carry` takes it along, about 16 MB).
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
# the peers' sources (no results, no virtual environment, no C build)
peers=../shared/peers
if [ -d "$peers" ]; then
  mkdir -p .device/peers
  (cd "$peers" && find . -maxdepth 1 -name '*.py' -exec cp {} "$OLDPWD/.device/peers/" \; \
    && cp requirements.txt "$OLDPWD/.device/peers/")
else
  echo "no $peers: check.sh will skip the JAX peer" >&2
fi
du -sh .device

#!/usr/bin/env bash
# The browser half of the test suite (tools/test.sh calls it): the wasm
# crate under node and headless Chromium (wasm-pack test), the node tests of
# the npm package, production builds of a small app that uses the package
# (Vite, webpack 5), and the Playwright end-to-end test of the demo. It
# installs what it needs, once, and never lets a tool download a browser or
# a binary:
#   - the rustup target wasm32-unknown-unknown;
#   - wasm-bindgen-cli at exactly the version in Cargo.lock, and wasm-pack,
#     with `cargo install` into ~/.cache/nexus/tools (only when missing);
#   - Debian's chromium and chromium-driver (apt-get, only when missing);
#   - web/node_modules from web/package-lock.json (npm ci, when stale).
# Builds go to $CARGO_TARGET_DIR (default ~/.cache/nexus/target, as in
# tools/test.sh), so a second run rebuilds only what changed.
set -euo pipefail
cd "$(dirname "$0")/.."

export CARGO_TERM_COLOR=never
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/nexus/target}"
# One release profile for the tests and the package, so tract is built once;
# the wasm needs no debug info.
export CARGO_PROFILE_RELEASE_DEBUG=0
tools="$HOME/.cache/nexus/tools"
export PATH="$tools/bin:$PATH"

step() { printf '\n==> %s\n' "$*"; }

step "web toolchain: wasm32 target, wasm-bindgen-cli, wasm-pack, chromium, npm packages"
rustup target add wasm32-unknown-unknown
wbg_version=$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)
if [ "$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" != "$wbg_version" ]; then
    echo "installing wasm-bindgen-cli $wbg_version (the version in Cargo.lock) into $tools"
    cargo install --root "$tools" wasm-bindgen-cli --version "=$wbg_version"
fi
if ! command -v wasm-pack >/dev/null; then
    echo "installing wasm-pack into $tools"
    cargo install --root "$tools" wasm-pack
fi
if [ ! -x /usr/bin/chromium ] || [ ! -x /usr/bin/chromedriver ]; then
    sudo=""
    [ "$(id -u)" -eq 0 ] || sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends chromium chromium-driver
fi
if ! cmp -s web/package-lock.json web/node_modules/.package-lock.json.source 2>/dev/null; then
    (cd web && npm ci --no-audit --no-fund && cp package-lock.json node_modules/.package-lock.json.source)
fi

step "build the package wasm (release, +simd128) into web/dist"
bash web/scripts/build-wasm.sh

# Model tests run well past wasm-bindgen-test's default 20 s timeout.
export WASM_BINDGEN_TEST_TIMEOUT=600
export CHROMEDRIVER=/usr/bin/chromedriver

step "wasm-pack test --node (the wasm crate, with the shipped bundle)"
wasm-pack test --mode no-install --node --release wasm

step "wasm-pack test --headless --chrome"
# The same suite in the browser (it has no run_in_browser, so that node runs it too).
WASM_BINDGEN_USE_BROWSER=1 wasm-pack test --mode no-install --headless --chrome --release wasm

step "node tests of the npm package"
(cd web && node --test test/)

step "production builds of an app with the package (Vite, webpack 5), run in Debian's chromium"
node web/e2e/bundlers.e2e.js

step "Playwright end-to-end test of the demo (Debian's chromium)"
node web/e2e/demo.e2e.js

step "web checks passed"

#!/usr/bin/env bash
# Builds the wasm of nexus-web: nexus-wasm in release for
# wasm32-unknown-unknown (+simd128, from .cargo/config.toml), then the
# wasm-bindgen glue (--target web: an ES module whose init takes a URL,
# bytes or a compiled module) into web/dist/. wasm-bindgen must be the
# version of the wasm-bindgen in Cargo.lock (tools/test-web.sh installs it).
set -euo pipefail
cd "$(dirname "$0")/../.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/nexus/target}"
# The workspace's release profile keeps line tables for native profiling;
# the wasm does not need them (wasm-bindgen strips them anyway).
export CARGO_PROFILE_RELEASE_DEBUG="${CARGO_PROFILE_RELEASE_DEBUG:-0}"
cargo build --release --target wasm32-unknown-unknown -p nexus-wasm
# Function names are 2 MB of the wasm and matter only to stack traces.
wasm-bindgen --target web --out-dir web/dist --out-name nexus_wasm \
    --remove-name-section --remove-producers-section \
    "$CARGO_TARGET_DIR/wasm32-unknown-unknown/release/nexus_wasm.wasm"
ls -l web/dist/nexus_wasm_bg.wasm

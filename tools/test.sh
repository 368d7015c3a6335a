#!/usr/bin/env bash
# The whole test suite: formatting, lints (warnings are errors), all Rust
# tests, the Python training tests, the no_std proof for nexus-core, golden
# vectors up to date, the fuzz targets still compiling, and the browser
# tests (tools/test-web.sh). CI (.ci/run) runs exactly this; so can you.
set -euo pipefail
cd "$(dirname "$0")/.."

# Reuse builds across runs on the same machine; an empty cache works too.
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/nexus/target}"
export CARGO_TERM_COLOR=never
# The workspace's crates bake their own path in (env!("CARGO_MANIFEST_DIR"),
# for fixtures and the bundle), and cargo does not rebuild them when the
# checkout moves: rebuild them (not the dependencies) when it has.
stamp="$CARGO_TARGET_DIR/.nexus-checkout"
mkdir -p "$CARGO_TARGET_DIR"
if [ "$(cat "$stamp" 2>/dev/null)" != "$PWD" ]; then
    cargo clean -p nexus-core -p nexus-formats -p nexus-engine -p nexus-cli
    printf '%s\n' "$PWD" > "$stamp"
fi

step() { printf '\n==> %s\n' "$*"; }

step "toolchain: no_std targets, rustfmt, clippy"
if ! rustup target add thumbv7em-none-eabihf wasm32v1-none; then
    echo "error: rustup could not add thumbv7em-none-eabihf and wasm32v1-none; the no_std proof needs them" >&2
    exit 1
fi
rustup component add rustfmt clippy

step "cargo fmt --check"
cargo fmt --all --check

step "cargo clippy (warnings are errors)"
cargo clippy --workspace --all-targets -- -D warnings

step "cargo test"
cargo test --workspace

step "training: pytest (installs torch and the package into a cached venv)"
venv="${NEXUS_VENV:-$HOME/.cache/nexus/venv}"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check -e "training[test]"
(cd training && "$venv/bin/python" -m pytest -q)

step "tools: pytest of the evaluation's pure parts (numpy only; the render test needs matplotlib)"
"$venv/bin/python" -m pytest -q tools/tests

step "no_std proof: nexus-core without default features"
for target in thumbv7em-none-eabihf wasm32v1-none; do
    cargo build -p nexus-core --no-default-features --target "$target"
done

step "golden vectors are what make_golden writes"
cargo run -q -p nexus-core --example make_golden >/dev/null
if [ -d .git ] || git rev-parse --git-dir >/dev/null 2>&1; then
    git diff --exit-code -- tests/golden
fi

step "fuzz targets compile"
cargo check --manifest-path fuzz/Cargo.toml --bins

step "the browser: wasm crate, npm package and demo (tools/test-web.sh)"
bash tools/test-web.sh

step "all checks passed"

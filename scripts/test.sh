#!/usr/bin/env bash
# The test command (README, .ci/run): installs what the tests need (scripts/setup.sh, cached),
# checks formatting and lints (rustfmt, clippy with warnings as errors), builds the workspace
# in release mode (the tests drive real models and physics) and runs every test. Extra
# arguments go to `cargo test` (e.g. scripts/test.sh -p shared-types).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
scripts/setup.sh
source scripts/env.sh
cargo fmt --all -- --check
# The optional OpenVINO backend (pose-node feature `openvino`) is built, linted and tested
# with everything else; the default build (ONNX Runtime only) must still compile.
features=(--features pose-node/openvino)
cargo clippy --release --workspace --all-targets --locked "${features[@]}" -- -D warnings
cargo check --release -p pose-node --locked
# The system tests in tests/ run the stage binaries themselves: build them first.
cargo build --release --workspace --locked "${features[@]}"
cargo test --release --workspace --locked "${features[@]}" "$@"

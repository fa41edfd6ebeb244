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
# The default build (OpenVINO and ONNX Runtime in the pose node) is linted, built and tested;
# a pose node without OpenVINO (ONNX Runtime only) must still compile without warnings.
cargo clippy --release --workspace --all-targets --locked -- -D warnings
cargo clippy --release -p pose-node --no-default-features --all-targets --locked -- -D warnings
# The system tests in tests/ run the stage binaries themselves: build them first.
cargo build --release --workspace --locked
cargo test --release --workspace --locked "$@"

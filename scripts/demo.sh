#!/usr/bin/env bash
# The main job on the embedded default (no camera, no robot): the scripted operator made of real
# hand photos calibrates the operator frame and picks up the cube through the whole pipeline
# (camera-node -> pose-node -> correspondence-node -> arm-bridge's simulated xArm7), recorded to
# MCAP. Installs what it needs, builds in release mode. Extra arguments go to `teleop demo`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
scripts/setup.sh
source scripts/env.sh
# The default build, as scripts/test.sh builds it (one set of build artifacts).
cargo build --release --workspace --locked
exec target/release/teleop demo "$@"

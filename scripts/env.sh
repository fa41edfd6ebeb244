# Sourced by the scripts: checks the Rust toolchain. (Cargo finds the libraries setup.sh
# installed through .cargo/config.toml; nothing else needs setting.)
# shellcheck shell=bash
if ! command -v cargo >/dev/null; then
  echo "error: cargo not found: install Rust >= 1.95 with rustup (Debian's cargo is too old)" >&2
  exit 1
fi
rustc_minor=$(rustc --version | sed -E 's/^rustc 1\.([0-9]+).*/\1/')
if [[ ! $rustc_minor =~ ^[0-9]+$ ]] || ((rustc_minor < 95)); then
  echo "error: $(rustc --version) is too old: rgbd-teleop needs Rust >= 1.95 (mujoco-rs 7)" >&2
  exit 1
fi

//! Records where this checkout is, for the programs to find its `scripts/` at run time.
//!
//! `env!("CARGO_MANIFEST_DIR")` alone is not enough: cargo keeps a workspace's artifacts when
//! the checkout moves (its fingerprints are relative to the workspace), so a target directory
//! shared by two checkouts (CI's cache) would hand out programs that look in the first one. A
//! file outside this package, watched by its absolute path, reruns this script, and rebuilds
//! the crate with the new path, whenever the checkout it was built in is gone or changed.

fn main() {
    let manifest = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let checkout = std::path::Path::new(&manifest)
        .parent()
        .expect("stage-runtime lives in the workspace's root folder");
    println!("cargo:rustc-env=RGBD_TELEOP_CHECKOUT={}", checkout.display());
    println!("cargo:rerun-if-changed={}", checkout.join("Cargo.toml").display());
    println!("cargo:rerun-if-changed=build.rs");
}

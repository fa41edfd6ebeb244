//! Lets the binaries find libmujoco.so where scripts/setup.sh installed it, with no
//! LD_LIBRARY_PATH: an rpath to that folder (mujoco-rs links against it through
//! MUJOCO_DYNAMIC_LINK_DIR, which .cargo/config.toml sets to the set-up's link).
fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") else {
        println!("cargo:warning=MUJOCO_DYNAMIC_LINK_DIR is not set (.cargo/config.toml sets it): run cargo from the checkout");
        return;
    };
    if !std::path::Path::new(&dir).join("libmujoco.so").exists() {
        println!("cargo:warning=libmujoco.so not found in {dir}: run scripts/setup.sh (it installs MuJoCo and links it there)");
    }
    // The link's target, not the link: a target directory shared by two checkouts (CI keeps
    // one under the cache) must not give binaries that look in a checkout since removed.
    let dir = std::fs::canonicalize(&dir).map_or(dir, |d| d.display().to_string());
    println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
}

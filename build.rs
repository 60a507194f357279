//! Lets mjslam's binaries, tests and benches find libmujoco.so at run time without
//! LD_LIBRARY_PATH: the folder mujoco-rs linked against goes into their rpath.

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}

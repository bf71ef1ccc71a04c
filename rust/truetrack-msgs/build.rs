//! Generate the message types from the workspace's `.lcm` files. Nothing
//! generated is committed.

use std::path::PathBuf;

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap()).join("../..");
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    for (dir, file, module_root) in [
        ("lcmtypes", "lcmtypes.rs", "crate"),
        ("tests/lcmtypes", "testschema.rs", "crate::testschema"),
    ] {
        let dir = root.join(dir);
        println!("cargo:rerun-if-changed={}", dir.display());
        for e in std::fs::read_dir(&dir).unwrap().flatten() {
            println!("cargo:rerun-if-changed={}", e.path().display());
        }
        match lcmgen::generate_dir(&dir, module_root) {
            Ok(code) => std::fs::write(out.join(file), code).unwrap(),
            Err(e) => panic!("lcmgen: {e}"),
        }
    }
}

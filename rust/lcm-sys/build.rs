//! Bindings for `/usr/include/lcm/{lcm,eventlog}.h`, allowlisted to
//! `lcm_.*`, linked against `liblcm` directly (Debian's `lcm.pc` would
//! drag in glib's -dev package for nothing). Needs `libclang-dev` and
//! `liblcm-dev`.

fn main() {
    println!("cargo:rerun-if-changed=wrapper.h");
    println!("cargo:rustc-link-lib=lcm");
    let bindings = bindgen::Builder::default()
        .header("wrapper.h")
        .allowlist_function("lcm_.*")
        .allowlist_type("lcm_.*")
        .allowlist_var("LCM_.*")
        .derive_default(true)
        .layout_tests(true)
        .generate()
        .unwrap_or_else(|e| panic!("bindgen on <lcm/lcm.h> failed ({e}); install liblcm-dev and libclang-dev (tools/setup)"));
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR").unwrap());
    bindings.write_to_file(out.join("bindings.rs")).unwrap();
}

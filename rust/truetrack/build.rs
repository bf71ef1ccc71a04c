//! Names the git commit in `truetrack --version`: `git describe` of the
//! tree the binary was built from (with `-dirty` for uncommitted changes),
//! or `TRUETRACK_GIT_COMMIT` when building outside a git tree (a source
//! package).

use std::process::Command;

fn main() {
    println!("cargo:rerun-if-env-changed=TRUETRACK_GIT_COMMIT");
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    for f in [".git/HEAD", ".git/index", ".git/refs/heads"] {
        let p = format!("{root}/{f}");
        if std::path::Path::new(&p).exists() {
            println!("cargo:rerun-if-changed={p}");
        }
    }
    let commit = std::env::var("TRUETRACK_GIT_COMMIT").ok().or_else(|| {
        let out = Command::new("git")
            .args(["-C", root, "describe", "--always", "--dirty", "--abbrev=12"])
            .output()
            .ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    });
    println!(
        "cargo:rustc-env=TRUETRACK_VERSION={} (commit {})",
        env!("CARGO_PKG_VERSION"),
        commit.unwrap_or_else(|| "unknown".into())
    );
}

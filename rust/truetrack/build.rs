//! Names the git commit in `truetrack --version`: the tree the binary was
//! built from (with `-dirty` for uncommitted changes to tracked files),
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
    let git = |args: &[&str]| {
        let out = Command::new("git")
            .arg("-C")
            .arg(root)
            .args(args)
            .output()
            .ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    let commit = std::env::var("TRUETRACK_GIT_COMMIT").ok().or_else(|| {
        let head = git(&["rev-parse", "--short=12", "HEAD"])?;
        let dirty =
            git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
        Some(if dirty { format!("{head}-dirty") } else { head })
    });
    println!(
        "cargo:rustc-env=TRUETRACK_VERSION={} (commit {})",
        env!("CARGO_PKG_VERSION"),
        commit.unwrap_or_else(|| "unknown".into())
    );
}

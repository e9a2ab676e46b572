//! Records the git revision the binaries were built from, for `summary.json`
//! and `report.html` (`unknown` outside a git checkout).

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let revision = match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(rev) if !rev.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
            if dirty { format!("{rev}-modified") } else { rev }
        }
        _ => "unknown".to_string(),
    };
    println!("cargo:rustc-env=LABELFUSE_GIT_REVISION={revision}");
    // A new commit or a staged change moves these (the crate sits below the
    // repository's root, so git says where its directory is).
    if let Some(dir) = git(&["rev-parse", "--absolute-git-dir"]) {
        for path in ["HEAD", "index", "refs/heads"] {
            println!("cargo:rerun-if-changed={dir}/{path}");
        }
    }
}

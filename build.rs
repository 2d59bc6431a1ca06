//! Two things the build sets up:
//! - the git commit pkmctl is built from, for `--version` and the logs' metadata:
//!   `PKMCTL_GIT_COMMIT` (`unknown` when built outside a git checkout or without git);
//! - release binaries keep file:line backtraces (`debug = "line-tables-only"`) with their
//!   debug sections compressed: std ships full debug info, which was 39 of the 48 MB; zlib
//!   (which std's backtrace reads) brings the binary under 20 MB.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let s = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!s.is_empty()).then_some(s)
}

fn main() {
    let commit = git(&["rev-parse", "--short=12", "HEAD"]).map_or_else(
        || "unknown".to_string(),
        |c| {
            // A build with uncommitted changes says so.
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"]).is_some();
            if dirty { format!("{c}-dirty") } else { c }
        },
    );
    println!("cargo:rustc-env=PKMCTL_GIT_COMMIT={commit}");
    // Rebuilt when HEAD moves (a commit, a checkout); the worktree's own git dir.
    if let Some(dir) = git(&["rev-parse", "--git-dir"]) {
        println!("cargo:rerun-if-changed={dir}/HEAD");
        println!("cargo:rerun-if-changed={dir}/logs/HEAD");
        println!("cargo:rerun-if-changed={dir}/index");
    }
    println!("cargo:rerun-if-changed=build.rs");
    // The profile's own name (PROFILE says only debug or release, `opt` included): the
    // folder under target/ that holds build/<crate>/out.
    let profile = std::env::var("OUT_DIR").ok().and_then(|out| {
        let p = std::path::Path::new(&out).ancestors().nth(3)?.to_path_buf();
        Some(p.file_name()?.to_str()?.to_string())
    });
    println!(
        "cargo:rustc-env=PKMCTL_BUILD_PROFILE={}",
        profile.as_deref().unwrap_or("unknown")
    );
    let release = std::env::var("PROFILE").as_deref() == Ok("release");
    let linux = std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux");
    if release && linux {
        println!("cargo:rustc-link-arg-bins=-Wl,--compress-debug-sections=zlib");
    }
}

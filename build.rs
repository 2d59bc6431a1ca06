//! Release binaries keep file:line backtraces (`debug = "line-tables-only"`) with their debug
//! sections compressed: std ships full debug info, which was 39 of the 48 MB; zlib (which std's
//! backtrace reads) brings the binary under 20 MB.
fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let release = std::env::var("PROFILE").as_deref() == Ok("release");
    let linux = std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux");
    if release && linux {
        println!("cargo:rustc-link-arg-bins=-Wl,--compress-debug-sections=zlib");
    }
}

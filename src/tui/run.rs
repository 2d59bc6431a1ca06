//! The terminal loop: placeholder until written.
use crate::console::session::SessionHandle;
use std::path::PathBuf;

#[derive(Debug, Clone)]
pub struct TuiOptions {
    pub tasks_dir: PathBuf,
    pub log_dir: PathBuf,
}

pub async fn run(_handle: SessionHandle, _opts: TuiOptions) -> anyhow::Result<()> {
    Ok(())
}

//! `pkmctl sim --serve slcan+tcp:HOST:PORT`: the simulated rig of a profile (its drives
//! and the manipulator they move) served on an slcan TCP hub, for any master to drive.

use super::ProfileArg;
use clap::Args;
use pkmctl::can::CanUri;
use pkmctl::sim::{Mechanism, SimOptions, SimServer};
use std::io::Write;

#[derive(Args, Debug)]
pub struct SimArgs {
    /// Where to serve the rig: slcan+tcp:HOST:PORT[@BITRATE] (port 0: any free port; the
    /// address taken is printed). Masters connect as to a TCP slcan adapter (pkmctl
    /// --bus slcan+tcp:HOST:PORT, python-can slcan on socket://HOST:PORT).
    #[arg(long, value_name = "URI")]
    pub serve: String,
    #[command(flatten)]
    pub profile: ProfileArg,
    /// The drives alone, as on a test bench: no linkage, so no load and no jam.
    #[arg(long)]
    pub detached: bool,
}

/// Serves until SIGINT, SIGTERM or SIGHUP; a signal is a normal end (exit 0). A bad
/// `--serve` URI is bad input (exit 2), refused before anything starts.
pub fn sim(a: SimArgs) -> anyhow::Result<i32> {
    let (addr, bitrate) = match CanUri::parse(&a.serve) {
        Ok(CanUri::SlcanTcp { addr, bitrate }) => (addr, bitrate),
        Ok(_) => {
            eprintln!(
                "pkmctl: --serve {}: the simulated rig is served over slcan TCP only; \
                 expected slcan+tcp:HOST:PORT[@BITRATE]",
                a.serve
            );
            return Ok(2);
        }
        Err(e) => {
            eprintln!("pkmctl: --serve: {e}");
            return Ok(2);
        }
    };
    let profile = super::load_profile(&a.profile.profile)?;
    let mut opts = SimOptions::from_profile(&profile);
    if a.detached {
        opts.mechanism = Mechanism::Detached;
    }
    let rt = pkmctl::wiring::console_runtime()?;
    rt.block_on(async move {
        use tokio::signal::unix::{SignalKind, signal};
        // Signals first: one that arrives while the hub starts is not lost.
        let mut int = signal(SignalKind::interrupt())?;
        let mut term = signal(SignalKind::terminate())?;
        let mut hup = signal(SignalKind::hangup())?;
        let server = SimServer::bind(&profile, opts, &addr, bitrate).await?;
        let nodes: Vec<String> = server
            .rig()
            .nodes()
            .iter()
            .map(|n| n.get().to_string())
            .collect();
        let mut out = std::io::stdout().lock();
        // The first line is the address, alone, for scripts that started us on port 0.
        let _ = writeln!(out, "listening on {}", server.uri());
        let _ = writeln!(
            out,
            "simulated rig \"{}\": nodes {} ({}), {} mechanism; stop with Ctrl-C",
            profile.name,
            nodes.join(", "),
            families(&profile),
            if a.detached { "detached" } else { "attached" },
        );
        let _ = out.flush();
        drop(out);
        let why = tokio::select! {
            _ = int.recv() => "SIGINT",
            _ = term.recv() => "SIGTERM",
            _ = hup.recv() => "SIGHUP",
        };
        drop(server);
        eprintln!("pkmctl sim: {why}: stopped serving");
        Ok(0)
    })
}

/// The drive families on the rig, e.g. `EPOS2`.
fn families(profile: &pkmctl::profile::Profile) -> String {
    let mut names: Vec<&str> = profile
        .axis
        .iter()
        .map(|a| a.drive.firmware().name)
        .collect();
    names.sort_unstable();
    names.dedup();
    names.join(", ")
}

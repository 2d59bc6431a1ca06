//! The TUI in a real pseudo-terminal (issue 17, point 11): `pkmctl tui` is started on the slave
//! side of a pty (its controlling terminal, 80x24), driven by keys written to the master, and
//! its screen read back through a small terminal model. Needs no terminal of its own (CI).

use std::io::{Read, Write};
use std::os::fd::{FromRawFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const ROWS: usize = 24;
const COLS: usize = 80;

/// What a terminal shows after `bytes`: cursor moves (CSI row;col H), clears (CSI J, CSI K),
/// CR/LF and printed characters; every other sequence (colours, modes) changes no cell.
fn screen(bytes: &[u8]) -> Vec<String> {
    let text = String::from_utf8_lossy(bytes);
    let mut grid = vec![vec![' '; COLS]; ROWS];
    let (mut row, mut col) = (0usize, 0usize);
    let mut it = text.chars().peekable();
    while let Some(c) = it.next() {
        match c {
            '\x1b' => match it.next() {
                Some('[') => {
                    let mut params = String::new();
                    let mut fin = '\0';
                    for d in it.by_ref() {
                        if ('\x40'..='\x7e').contains(&d) {
                            fin = d;
                            break;
                        }
                        params.push(d);
                    }
                    let nums: Vec<usize> = params
                        .trim_start_matches('?')
                        .split(';')
                        .map(|p| p.parse().unwrap_or(0))
                        .collect();
                    match fin {
                        'H' | 'f' => {
                            row = nums.first().copied().unwrap_or(1).max(1) - 1;
                            col = nums.get(1).copied().unwrap_or(1).max(1) - 1;
                        }
                        'J' => grid = vec![vec![' '; COLS]; ROWS],
                        'K' if row < ROWS => grid[row][col.min(COLS)..].fill(' '),
                        _ => {}
                    }
                }
                // ESC ( B and the like: one more character.
                Some('(' | ')') => {
                    it.next();
                }
                _ => {}
            },
            '\r' => col = 0,
            '\n' => row += 1,
            c if !c.is_control() => {
                if row < ROWS && col < COLS {
                    grid[row][col] = c;
                }
                col += 1;
            }
            _ => {}
        }
    }
    grid.into_iter().map(|r| r.into_iter().collect()).collect()
}

struct Tui {
    child: Child,
    master: std::fs::File,
    out: Arc<Mutex<Vec<u8>>>,
}

impl Tui {
    fn start(log_dir: &std::path::Path) -> Tui {
        let (mut m, mut s) = (0, 0);
        let ws = libc::winsize {
            ws_row: ROWS as u16,
            ws_col: COLS as u16,
            ws_xpixel: 0,
            ws_ypixel: 0,
        };
        // SAFETY: openpty writes two fds into the locals; the winsize is read only.
        let rc =
            unsafe { libc::openpty(&mut m, &mut s, std::ptr::null_mut(), std::ptr::null(), &ws) };
        assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
        // SAFETY: both fds are fresh from openpty and owned here alone.
        let (master, slave) = unsafe { (OwnedFd::from_raw_fd(m), OwnedFd::from_raw_fd(s)) };
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_pkmctl"));
        cmd.args(["tui", "--log-dir"])
            .arg(log_dir)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .env("TERM", "xterm-256color")
            .env("NO_COLOR", "1")
            .stdin(Stdio::from(slave.try_clone().unwrap()))
            .stdout(Stdio::from(slave.try_clone().unwrap()))
            .stderr(Stdio::from(slave));
        // SAFETY: between fork and exec only async-signal-safe calls: a new session whose
        // controlling terminal is the pty (crossterm opens /dev/tty).
        unsafe {
            cmd.pre_exec(|| {
                if libc::setsid() < 0 || libc::ioctl(0, libc::TIOCSCTTY, 0) < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().expect("pkmctl tui starts");
        let master = std::fs::File::from(master);
        let out = Arc::new(Mutex::new(Vec::new()));
        let (mut reader, mut answer) = (master.try_clone().unwrap(), master.try_clone().unwrap());
        let sink = out.clone();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = reader.read(&mut buf) {
                if n == 0 {
                    break;
                }
                // crossterm asks for the keyboard protocol and the device attributes: this
                // terminal answers the latter only (no key-release reports).
                if buf[..n].windows(3).any(|w| w == b"\x1b[c") {
                    let _ = answer.write_all(b"\x1b[?62;22c");
                }
                sink.lock().unwrap().extend_from_slice(&buf[..n]);
            }
        });
        Tui { child, master, out }
    }

    fn bytes(&self) -> Vec<u8> {
        self.out.lock().unwrap().clone()
    }

    fn keys(&mut self, k: &[u8]) {
        self.master.write_all(k).unwrap();
    }

    /// The screen once `what` shows on it (at most 60 s: a debug build on a busy machine).
    fn wait_for(&mut self, what: &str) -> Vec<String> {
        let end = Instant::now() + Duration::from_secs(60);
        loop {
            let s = screen(&self.bytes());
            if s.iter().any(|l| l.contains(what)) {
                return s;
            }
            if Instant::now() > end || self.child.try_wait().unwrap().is_some() {
                let _ = self.child.kill();
                panic!(
                    "`{what}` never showed; screen:\n{}\nraw: {:?}",
                    s.join("\n"),
                    String::from_utf8_lossy(&self.bytes())
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

#[test]
fn the_tui_runs_in_a_pseudo_terminal_and_is_driven_by_keys() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("tui_pty");
    let _ = std::fs::remove_dir_all(&dir);
    let mut tui = Tui::start(&dir);
    let first = tui.wait_for("q quit");
    assert!(
        first[0].starts_with("Setup|Optimisation"),
        "{}",
        first.join("\n")
    );
    assert!(
        first.iter().any(|l| l.contains("paper-line")),
        "{}",
        first.join("\n")
    );
    // F3: the Workspace view; `?`: the help overlay, scrolled by Down; Esc closes it.
    tui.keys(b"\x1bOR");
    tui.wait_for("workspace (to scale)");
    tui.keys(b"?");
    tui.wait_for("help: ? or Esc closes");
    tui.keys(b"\x1b[B");
    tui.wait_for("2-");
    tui.keys(b"\x1b");
    tui.wait_for("workspace (to scale)");
    // F1, axis 1 unlocked, then `:` and a command completed by Tab: the scheme changes.
    tui.keys(b"\x1bOP");
    tui.wait_for("tasks (Up Down, Enter)");
    tui.keys(b"1");
    tui.wait_for("[x] axis 1");
    tui.keys(b":scheme pre\t");
    tui.wait_for(":scheme prepositioning");
    tui.keys(b"\r");
    tui.wait_for("prepositioning  (s)");
    // q quits at once while not connected, and the terminal is given back.
    tui.keys(b"q");
    let end = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = tui.child.try_wait().unwrap() {
            break s;
        }
        if Instant::now() > end {
            let _ = tui.child.kill();
            panic!("pkmctl tui did not quit on q");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    std::thread::sleep(Duration::from_millis(100));
    let raw = String::from_utf8_lossy(&tui.bytes()).into_owned();
    // Alternate screen and mouse reports asked for, and given back at the end.
    for on in ["\x1b[?1049h", "\x1b[?1000h"] {
        assert!(raw.contains(on), "{on:?} never asked for");
    }
    let last_on = raw.rfind("\x1b[?1000h").unwrap();
    let off = raw.rfind("\x1b[?1000l").expect("mouse capture given back");
    assert!(off > last_on);
    assert!(raw.rfind("\x1b[?1049l").expect("alternate screen left") > last_on);
}

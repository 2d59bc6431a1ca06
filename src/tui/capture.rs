//! Rendering into ratatui's TestBackend as text: for the tests, the bench and the README.

use super::app::App;
use super::render::draw;
use crate::console::session::Snapshot;
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::buffer::Buffer;

/// The buffer's symbols, one line per row, trailing spaces trimmed.
pub fn buffer_text(buf: &Buffer) -> String {
    let a = buf.area;
    let mut out = String::new();
    for y in a.top()..a.bottom() {
        let mut line = String::new();
        for x in a.left()..a.right() {
            line.push_str(buf[(x, y)].symbol());
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

/// Draw one frame at `width` x `height` and return it as text.
pub fn capture(app: &App, snap: &Snapshot, width: u16, height: u16) -> String {
    let mut term = match Terminal::new(TestBackend::new(width, height)) {
        Ok(t) => t,
        Err(e) => match e {},
    };
    match term.draw(|f| draw(f, app, snap)) {
        Ok(_) => {}
        Err(e) => match e {},
    }
    buffer_text(term.backend().buffer())
}

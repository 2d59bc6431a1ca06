//! The footer: the `:` line while it is open, else the key hints, cut to whole entries so that
//! it fits the width (e-stop and quit first, at every size).

use crate::console::session::Snapshot;
use crate::console::{Console, State};
use crate::tui::app::App;
use crate::tui::keymap::{self, Action, KEYMAP, Scope};
use crate::tui::theme::Theme;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

/// Whether a rig key is worth a footer entry in this state: the console may still refuse it
/// (and says why), the footer only leaves out what cannot apply now, so the keys that can fit
/// at 80 columns.
fn rig_key_applies(action: Action, c: &Console) -> bool {
    let moving = c.state.is_motion();
    let faulted = matches!(c.state, State::Faulted | State::EStopped);
    let standing = c.connected && !moving && !faulted;
    match action {
        Action::Stop => moving,
        Action::Connect => !c.connected,
        Action::Disconnect => c.connected && !moving,
        Action::Home => standing,
        Action::GoToStart | Action::Execute => standing && c.homed && c.plan.is_some(),
        Action::Reset => faulted,
        _ => true,
    }
}

/// The key hints as (keys, word) entries, most important first: e-stop, quit, help, the
/// command line, the rig's keys that apply now (in the rig's views), then the view's keys.
pub(crate) fn hints(app: &App, c: &Console) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = [
        ("Space", "e-stop"),
        ("q", "quit"),
        ("?", "help"),
        (":", "command"),
    ]
    .iter()
    .map(|(k, w)| (k.to_string(), w.to_string()))
    .collect();
    let rig_view = keymap::RIG_FOOTER_VIEWS.contains(&app.view);
    // Keys of one hint merged: "1/2/3 axes".
    let mut merged: Vec<(&str, Vec<String>)> = Vec::new();
    for b in KEYMAP.iter().filter(|b| {
        let here = match b.scope {
            Scope::Global => rig_view && rig_key_applies(b.action, c),
            Scope::Views(_) => b.scope.applies(app.view),
        };
        here && !b.hint.is_empty()
    }) {
        let k = b.keys[0].label();
        match merged.iter_mut().find(|(h, _)| *h == b.hint) {
            Some((_, ks)) => ks.push(k),
            None => merged.push((b.hint, vec![k])),
        }
    }
    out.extend(
        merged
            .into_iter()
            .map(|(h, ks)| (ks.join("/"), h.to_string())),
    );
    out
}

/// The entries that fit in `width` columns, in order: an entry that does not fit is left
/// out whole (never cut mid-word); the first two (e-stop, quit) are always kept.
pub(crate) fn fit(entries: &[(String, String)], width: usize) -> Vec<&(String, String)> {
    let mut used = 0;
    let mut out = Vec::new();
    for (i, e) in entries.iter().enumerate() {
        let w = e.0.chars().count() + 1 + e.1.chars().count();
        let sep = if out.is_empty() { 0 } else { 2 };
        if i < 2 || used + sep + w <= width {
            used += sep + w;
            out.push(e);
        }
    }
    out
}

/// The `:` line while open (with the parse error's column marked), else key hints.
pub(crate) fn draw_footer(
    frame: &mut Frame,
    area: Rect,
    app: &App,
    snap: &Snapshot,
    theme: &Theme,
) {
    if let Some(cl) = &app.command_line {
        let mut spans = vec![
            Span::styled(":", theme.title()),
            Span::raw(cl.buffer.clone()),
        ];
        if let Some(e) = &cl.error {
            spans.push(Span::styled(
                format!("  ^ column {}: {}", e.column, e.message),
                theme.bad(),
            ));
        } else if let Some(h) = &cl.hint {
            spans.push(Span::styled(format!("  Tab: {h}"), theme.dim()));
        }
        frame.render_widget(Paragraph::new(Line::from(spans)), area);
        if let Some(e) = &cl.error {
            // Underline the offending column in place.
            let x = area.x.saturating_add(e.column as u16);
            if x < area.right() && area.height > 0 {
                let cell = &mut frame.buffer_mut()[(x, area.y)];
                cell.set_style(theme.bad().add_modifier(Modifier::UNDERLINED));
            }
        }
        let cx = area
            .x
            .saturating_add(1 + cl.buffer.chars().count() as u16)
            .min(area.right().saturating_sub(1));
        frame.set_cursor_position((cx, area.y));
        return;
    }
    let entries = hints(app, &snap.console);
    let mut spans = Vec::new();
    for (i, (k, w)) in fit(&entries, area.width as usize).into_iter().enumerate() {
        if i > 0 {
            spans.push(Span::raw("  "));
        }
        let key_style: Style = if i == 0 { theme.bad() } else { theme.title() };
        spans.push(Span::styled(k.clone(), key_style));
        spans.push(Span::raw(format!(" {w}")));
    }
    frame.render_widget(Paragraph::new(Line::from(spans)), area);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(k: &str, w: &str) -> (String, String) {
        (k.into(), w.into())
    }

    #[test]
    fn whole_entries_that_fit_and_always_e_stop_and_quit() {
        let entries = [
            e("Space", "e-stop"),
            e("q", "quit"),
            e("?", "help"),
            e("x", "stop"),
        ];
        let words = |w| {
            fit(&entries, w)
                .iter()
                .map(|(k, _)| k.as_str())
                .collect::<Vec<_>>()
        };
        // "Space e-stop  q quit  ? help  x stop" is 36 columns.
        assert_eq!(words(36), ["Space", "q", "?", "x"]);
        assert_eq!(words(35), ["Space", "q", "?"]);
        assert_eq!(words(5), ["Space", "q"]);
        // A long entry left out does not hide a short one after it ("..  x y": 25 columns).
        let entries = [
            e("Space", "e-stop"),
            e("q", "quit"),
            e("PgUp/PgDn", "log"),
            e("x", "y"),
        ];
        let kept: Vec<_> = fit(&entries, 25).iter().map(|(k, _)| k.clone()).collect();
        assert_eq!(kept, ["Space", "q", "x"]);
    }
}

//! The help overlay: every binding of the one key map and every command of the `:` line (or
//! one command, `:help CMD`), wrapped to the screen's width and scrolled by the keys.

use super::centered;
use crate::console::COMMAND_USAGE;
use crate::tui::app::App;
use crate::tui::keymap::{self, KEYMAP, Scope};
use crate::tui::theme::Theme;
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph};

/// `text` in lines of at most `width` characters, broken at spaces (a longer word is cut).
pub(crate) fn wrap(text: &str, width: usize) -> Vec<String> {
    let width = width.max(1);
    let mut out = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            let have = line.chars().count();
            let need = if have == 0 {
                word.len()
            } else {
                have + 1 + word.len()
            };
            if need <= width {
                if have > 0 {
                    line.push(' ');
                }
                line.extend(word.iter());
                break;
            }
            if have > 0 {
                out.push(std::mem::take(&mut line));
                continue;
            }
            // A word longer than the line: cut after its last `|` that fits, else at the width.
            let cut = word[..width]
                .iter()
                .rposition(|&c| c == '|')
                .map_or(width, |i| i + 1);
            let rest = word.split_off(cut);
            out.push(word.iter().collect());
            word = rest;
        }
    }
    if !line.is_empty() || out.is_empty() {
        out.push(line);
    }
    out
}

/// A label column and its text, the text wrapped under itself.
fn row<'a>(label: &str, kw: usize, text: &str, width: usize, theme: &Theme) -> Vec<Line<'a>> {
    let kw = kw.min(width / 2);
    wrap(text, width.saturating_sub(kw + 1))
        .into_iter()
        .enumerate()
        .map(|(i, t)| {
            let l = if i == 0 { label } else { "" };
            Line::from(vec![
                Span::styled(format!("{l:>kw$} "), theme.title()),
                Span::raw(t),
            ])
        })
        .collect()
}

/// Every line of the overlay at `width` columns: the keys, then the commands; or only the
/// forms of one command.
pub(crate) fn help_lines(topic: Option<&str>, width: usize, theme: &Theme) -> Vec<Line<'static>> {
    let width = width.max(1);
    let mut lines = Vec::new();
    let command = |lines: &mut Vec<Line<'static>>, form: &str, does: &str| {
        for (i, t) in wrap(&format!(":{form}"), width).into_iter().enumerate() {
            let t = if i == 0 { t } else { format!("  {t}") };
            lines.push(Line::styled(t, theme.title()));
        }
        lines.extend(
            wrap(does, width.saturating_sub(4))
                .into_iter()
                .map(|t| Line::from(format!("    {t}"))),
        );
    };
    if let Some(word) = topic {
        if word == "help" {
            command(
                &mut lines,
                "help [CMD]",
                "this help: every key and command, or one command",
            );
        }
        for (form, does) in COMMAND_USAGE {
            if form.split_whitespace().next() == Some(word) {
                command(&mut lines, form, does);
            }
        }
        lines.push(Line::from(""));
        lines.extend(
            wrap(":help lists every key and command", width)
                .into_iter()
                .map(|t| Line::styled(t, theme.dim())),
        );
        return lines;
    }
    let views = "[S]etup [O]ptimisation [W]orkspace [T]orque [E]xecution: where a key applies";
    lines.extend(
        wrap(views, width)
            .into_iter()
            .map(|t| Line::styled(t, theme.dim())),
    );
    let kw = KEYMAP
        .iter()
        .map(|b| keymap::keys_label(b).chars().count())
        .max()
        .unwrap_or(0);
    for b in KEYMAP {
        let scope = match b.scope {
            Scope::Global => String::new(),
            Scope::Views(vs) => format!(
                "[{}] ",
                vs.iter().map(|v| &v.title()[..1]).collect::<String>()
            ),
        };
        lines.extend(row(
            &keymap::keys_label(b),
            kw,
            &format!("{scope}{}", b.help),
            width,
            theme,
        ));
    }
    lines.push(Line::from(""));
    let head = "commands of the : line (Tab completes, Up/Down recall, :help CMD for one):";
    lines.extend(
        wrap(head, width)
            .into_iter()
            .map(|t| Line::styled(t, theme.dim())),
    );
    command(&mut lines, "help [CMD]", "this help, or one command's");
    for (form, does) in COMMAND_USAGE {
        command(&mut lines, form, does);
    }
    lines
}

/// The overlay over the whole screen (up to 100 columns wide), scrolled to `app.help_scroll`.
pub fn draw_help(frame: &mut Frame, area: Rect, app: &App, theme: &Theme) {
    let popup = centered(area, area.width.saturating_sub(2).min(100), area.height);
    frame.render_widget(Clear, popup);
    let inner = Block::default().borders(Borders::ALL).inner(popup);
    let lines = help_lines(app.help_topic.as_deref(), inner.width as usize, theme);
    let shown = inner.height as usize;
    let max = lines.len().saturating_sub(shown);
    let at = app.help_scroll.min(max);
    app.help_view.set((max, shown));
    let title = match &app.help_topic {
        Some(w) => format!(" help {w}: ? or Esc closes "),
        None => " help: ? or Esc closes ".to_string(),
    };
    let mut block = Block::default()
        .borders(Borders::ALL)
        .title(Span::styled(title, theme.title()));
    if max > 0 {
        block = block.title_bottom(
            Line::from(format!(
                " Up/Down PgUp/PgDn: {}-{} of {} ",
                at + 1,
                (at + shown).min(lines.len()),
                lines.len()
            ))
            .right_aligned(),
        );
    }
    let visible: Vec<Line> = lines.into_iter().skip(at).take(shown).collect();
    frame.render_widget(Paragraph::new(visible).block(block), popup);
}

#[cfg(test)]
mod tests {
    use super::wrap;

    #[test]
    fn wrap_breaks_at_spaces_and_cuts_long_words() {
        assert_eq!(wrap("a bb ccc", 4), vec!["a bb", "ccc"]);
        assert_eq!(wrap("abcdefgh", 3), vec!["abc", "def", "gh"]);
        assert_eq!(wrap("", 3), vec![""]);
        assert_eq!(wrap("a|bb|c", 5), vec!["a|bb|", "c"]);
    }
}

//! Drawing: reads the `App` and the session's `Snapshot`, changes neither. One module per view,
//! each a `render(frame, area, app, snap, theme)`; the frame around them (tabs, banner, status,
//! footer, overlays) is here.

mod execution;
mod footer;
mod help;
mod optimisation;
mod setup;
mod status;
mod torque;
mod workspace;

use super::app::{App, View};
use super::theme::Theme;
use crate::console::State;
use crate::console::session::Snapshot;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Tabs, Wrap};

/// Draw the whole screen.
/// The smallest terminal every view is laid out for (its header, tabs and axis names whole).
pub const MIN_WIDTH: u16 = 40;
pub const MIN_HEIGHT: u16 = 12;

pub fn draw(frame: &mut Frame, app: &App, snap: &Snapshot) {
    let theme = Theme::new(app.no_color);
    let area = frame.area();
    if area.width == 0 || area.height == 0 {
        return;
    }
    let banner = App::banner(snap);
    let banner_h = if banner.is_some() {
        if area.height >= 12 { 3 } else { 1 }
    } else {
        0
    };
    let gauge = status::gauge(&snap.console);
    // The gauge row only while something long runs, and only where the body keeps some room.
    let gauge_h = u16::from(gauge.is_some() && area.height >= 8);
    let [header, banner_area, body, gauge_area, status, footer] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(banner_h),
        Constraint::Min(0),
        Constraint::Length(gauge_h),
        Constraint::Length(1),
        Constraint::Length(1),
    ])
    .areas(area);
    draw_header(frame, header, app, snap, &theme);
    if let Some((state, reason)) = banner {
        draw_banner(frame, banner_area, state, &reason, &theme);
    }
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        // Below the smallest layout the views serve, say so rather than draw them cut;
        // the header, the e-stop banner, the status and the footer still show.
        if body.height > 0 {
            let msg = format!(
                "terminal too small: need {MIN_WIDTH}x{MIN_HEIGHT}, have {}x{}",
                area.width, area.height
            );
            frame.render_widget(
                ratatui::widgets::Paragraph::new(msg).wrap(ratatui::widgets::Wrap { trim: true }),
                body,
            );
        }
    } else if body.height > 0 {
        match app.view {
            View::Setup => setup::render(frame, body, app, snap, &theme),
            View::Optimisation => optimisation::render(frame, body, app, snap, &theme),
            View::Workspace => workspace::render(frame, body, app, snap, &theme),
            View::Torque => torque::render(frame, body, app, snap, &theme),
            View::Execution => execution::render(frame, body, app, snap, &theme),
        }
    }
    if let (Some(g), true) = (&gauge, gauge_h > 0) {
        status::draw_gauge(frame, gauge_area, g, &theme);
    }
    status::draw_status(frame, status, app, snap, &theme);
    footer::draw_footer(frame, footer, app, snap, &theme);
    if app.help {
        help::draw_help(frame, area, app, &theme);
    }
    if app.confirm_quit {
        draw_confirm(frame, area, snap, &theme);
    }
    if let Some(c) = &app.confirm {
        draw_confirm_motion(frame, area, c, &theme);
    }
}

/// What `g`, `e` or `h` will move, and the keys: the answer line first, so that it stays
/// on screen however small the terminal.
fn draw_confirm_motion(frame: &mut Frame, area: Rect, c: &super::app::Confirm, theme: &Theme) {
    let p = &c.preview;
    let mut lines = vec![
        Line::from(vec![
            Span::styled("y", theme.title()),
            Span::raw("/"),
            Span::styled("Enter", theme.title()),
            Span::raw(" go   any other key: cancel   "),
            Span::styled("Space", theme.bad()),
            Span::raw(" e-stop"),
        ]),
        Line::from(""),
    ];
    lines.extend(p.summary.iter().map(|l| Line::from(l.clone())));
    if !p.axes.is_empty() {
        lines.push(Line::from(Span::styled("moves:", theme.title())));
        lines.extend(p.axes.iter().map(|l| Line::from(format!("  {l}"))));
    }
    let w = lines
        .iter()
        .map(|l| l.width() as u16)
        .max()
        .unwrap_or(0)
        .saturating_add(4)
        .max(40);
    let h = lines.len() as u16 + 2;
    let popup = centered(area, w, h);
    frame.render_widget(Clear, popup);
    let para = Paragraph::new(lines).wrap(Wrap { trim: false }).block(
        Block::default()
            .borders(Borders::ALL)
            .title(Span::styled(format!(" {}? ", p.title), theme.warn())),
    );
    frame.render_widget(para, popup);
}

fn draw_header(frame: &mut Frame, area: Rect, app: &App, snap: &Snapshot, theme: &Theme) {
    let c = &snap.console;
    let right = format!(" {} | {} ", c.machine().machine_name(), c.state.name());
    let rw = (right.chars().count() as u16).min(area.width / 2);
    let [tabs_area, right_area] =
        Layout::horizontal([Constraint::Min(0), Constraint::Length(rw)]).areas(area);
    let titles: Vec<Line> = View::ALL.iter().map(|v| Line::from(v.title())).collect();
    let tabs = Tabs::new(titles)
        .select(app.view.index())
        .divider("|")
        .padding("", "")
        .style(theme.dim())
        .highlight_style(theme.title().add_modifier(Modifier::REVERSED));
    frame.render_widget(tabs, tabs_area);
    let state_style = match c.state {
        State::EStopped | State::Faulted => theme.bad(),
        s if s.is_motion() => theme.warn(),
        _ => theme.good(),
    };
    frame.render_widget(Paragraph::new(Span::styled(right, state_style)), right_area);
}

fn draw_banner(frame: &mut Frame, area: Rect, state: State, reason: &str, theme: &Theme) {
    let what = if state == State::EStopped {
        "E-STOPPED"
    } else {
        "FAULTED"
    };
    let text = format!("{what}: {reason} | R or :reset to reset");
    let mut lines = Vec::new();
    if area.height >= 3 {
        lines.push(Line::from(""));
    }
    lines.push(Line::from(text).centered());
    frame.render_widget(Clear, area);
    frame.render_widget(
        Paragraph::new(lines)
            .style(theme.banner())
            .wrap(Wrap { trim: true }),
        area,
    );
}

pub(crate) fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    )
}

fn draw_confirm(frame: &mut Frame, area: Rect, snap: &Snapshot, theme: &Theme) {
    let popup = centered(area, 52, 6);
    frame.render_widget(Clear, popup);
    let what = if snap.console.state.is_motion() {
        "The rig is moving: quitting e-stops it and disconnects."
    } else {
        "The rig is connected: quitting disconnects it."
    };
    let p = Paragraph::new(vec![
        Line::from(what),
        Line::from(""),
        Line::from(vec![
            Span::styled("y", theme.title()),
            Span::raw(" quit   "),
            Span::styled("n", theme.title()),
            Span::raw(" stay"),
        ]),
    ])
    .wrap(Wrap { trim: true })
    .block(
        Block::default()
            .borders(Borders::ALL)
            .title(Span::styled(" quit? ", theme.warn())),
    );
    frame.render_widget(p, popup);
}

/// A number for the screen: fixed precision, or what it is when it is not finite.
pub(crate) fn num(v: f64, prec: usize) -> String {
    if v.is_nan() {
        "—".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:.prec$}")
    }
}

/// A bordered block with a styled title.
pub(crate) fn block<'a>(title: &'a str, theme: &Theme) -> Block<'a> {
    Block::default()
        .borders(Borders::ALL)
        .title(Span::styled(format!(" {title} "), theme.title()))
}

/// Finite bounds with some room, never empty (Chart needs min < max).
pub(crate) fn bounds(values: impl Iterator<Item = f64>, pad: f64) -> [f64; 2] {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return [0.0, 1.0];
    }
    let span = hi - lo;
    let p = if span > 0.0 {
        span * pad
    } else {
        lo.abs().max(1.0) * 0.1
    };
    [lo - p, hi + p]
}

/// At most `n` evenly spread finite points of a series (charts do not need 1001).
pub(crate) fn thin(
    points: impl Iterator<Item = (f64, f64)>,
    len: usize,
    n: usize,
) -> Vec<(f64, f64)> {
    let stride = len.div_ceil(n.max(1)).max(1);
    points
        .enumerate()
        .filter(|(i, _)| i % stride == 0 || *i + 1 == len)
        .map(|(_, p)| p)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect()
}

pub(crate) fn axis_labels(b: [f64; 2], prec: usize) -> Vec<Line<'static>> {
    vec![
        Line::from(num(b[0], prec)),
        Line::from(num((b[0] + b[1]) / 2.0, prec)),
        Line::from(num(b[1], prec)),
    ]
}

/// Colours for up to six joints.
pub(crate) fn joint_color(theme: &Theme, j: usize) -> Style {
    const C: [Color; 6] = [
        Color::Cyan,
        Color::Yellow,
        Color::Magenta,
        Color::Green,
        Color::LightBlue,
        Color::LightRed,
    ];
    theme.fg(C[j % 6])
}

/// A line of the charts (Braille dots joined).
pub(crate) fn line_dataset<'a>(
    style: ratatui::style::Style,
    data: &'a [(f64, f64)],
) -> ratatui::widgets::Dataset<'a> {
    ratatui::widgets::Dataset::default()
        .marker(ratatui::symbols::Marker::Braille)
        .graph_type(ratatui::widgets::GraphType::Line)
        .style(style)
        .data(data)
}

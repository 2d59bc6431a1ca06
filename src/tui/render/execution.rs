//! Execution: the rig's axes (CiA 402 drive states, positions, setpoints, following errors),
//! the jog target, the rig status (bus, log), faults, the last execution and the session log.

use super::{block, num};
use crate::console::DriveState;
use crate::console::session::Snapshot;
use crate::tui::app::{App, JOG_TARGETS, JogTarget};
use crate::tui::theme::Theme;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Cell, Paragraph, Row, Table, Wrap};

pub fn render(frame: &mut Frame, area: Rect, app: &App, snap: &Snapshot, theme: &Theme) {
    let c = &snap.console;
    let [top, bottom] =
        Layout::vertical([Constraint::Length(12.min(area.height)), Constraint::Min(0)]).areas(area);
    let [axes_area, status_area] =
        Layout::horizontal([Constraint::Percentage(64), Constraint::Percentage(36)]).areas(top);

    let j = &c.joints;
    // The setpoint and velocity columns only where there is room for them.
    let wide = axes_area.width >= 66;
    // CiA 402's own names where they fit, else at most 10 columns.
    let long_names = axes_area.width >= 80;
    let drive_w = if long_names { 22 } else { 10 };
    // Rows mix rad and m: each row names its units where there is room for the column.
    let units = axes_area.width >= 76;
    let mut head = vec!["", "axis", "mode", "drive", "pos", "f.err", "tau N.m"];
    if wide {
        head.insert(5, "set");
        head.insert(7, "vel /s");
    }
    // The prismatic motors' torque is also the screw's axial force (eq. 22): in N.
    if wide {
        head.push("F N");
    }
    if units {
        head.push("units");
    }
    let header = Row::new(head).style(theme.title());
    let mut rows = Vec::new();
    for (ti, target) in JOG_TARGETS.iter().enumerate() {
        let mark = if ti == app.jog_target % JOG_TARGETS.len() {
            match app.jog {
                Some(h) if h.sign > 0.0 => ">+",
                Some(_) => ">-",
                None => "> ",
            }
        } else {
            "  "
        };
        let cells: Vec<Cell> = match *target {
            JogTarget::Joint(i) => {
                let active = i < 3 || c.machine().contains(i - 2);
                let (p, prec) = (j.position[i], if i < 3 { 3 } else { 4 });
                let live = c.connected;
                let show = |v: f64| if live { num(v, prec) } else { "—".into() };
                let drive = j.drive_state[i].filter(|_| live);
                let mut cells = vec![
                    Cell::from(mark),
                    Cell::from(target.name()),
                    Cell::from(if active { "on" } else { "lock" }).style(if active {
                        theme.good()
                    } else {
                        theme.dim()
                    }),
                    Cell::from(
                        drive.map_or("—", |d| if long_names { d.name() } else { drive_label(d) }),
                    )
                    .style(match drive {
                        Some(DriveState::OperationEnabled) => theme.good(),
                        Some(DriveState::Fault | DriveState::FaultReactionActive) => theme.bad(),
                        Some(DriveState::QuickStopActive) => theme.warn(),
                        _ => theme.dim(),
                    }),
                    Cell::from(show(p)),
                    Cell::from(show(j.setpoint[i] - p)),
                    Cell::from(if live {
                        num(j.torque_nm[i], 3)
                    } else {
                        "—".into()
                    }),
                ];
                if wide {
                    cells.insert(5, Cell::from(show(j.setpoint[i])));
                    cells.insert(7, Cell::from(show(j.velocity[i])));
                }
                if wide {
                    cells.push(Cell::from(if i >= 3 && live {
                        num(c.profile.transmission.axial_force_n(j.torque_nm[i]), 1)
                    } else {
                        String::new()
                    }));
                }
                if units {
                    cells.push(Cell::from(if i < 3 { "rad" } else { "m" }).style(theme.dim()));
                }
                cells
            }
            JogTarget::Platform(_) => vec![
                Cell::from(mark),
                Cell::from(target.name()),
                Cell::from("pose").style(theme.dim()),
                Cell::from("jog speed").style(theme.dim()),
                Cell::from(num(target.speed(), 3)),
                Cell::from(target.unit()),
            ],
        };
        let style = if ti == app.jog_target % JOG_TARGETS.len() {
            theme.highlight()
        } else {
            ratatui::style::Style::default()
        };
        rows.push(Row::new(cells).style(style));
    }
    let mut widths = vec![
        Constraint::Length(2),
        Constraint::Length(6),
        Constraint::Length(4),
        Constraint::Length(drive_w),
        Constraint::Length(7),
        Constraint::Length(7),
        Constraint::Length(7),
    ];
    if wide {
        widths.insert(5, Constraint::Length(7));
        widths.insert(7, Constraint::Length(7));
    }
    if wide {
        widths.push(Constraint::Length(6));
    }
    if units {
        widths.push(Constraint::Length(5));
    }
    let table = Table::new(rows, widths)
        .header(header)
        .column_spacing(1)
        .block(block("axes (Up Down select, +/- jog held)", theme));
    frame.render_widget(table, axes_area);

    let yes = |b: bool| if b { "yes" } else { "no" };
    let mut st = vec![
        Line::from(vec![
            Span::raw("state     "),
            Span::styled(c.state.name(), theme.title()),
        ]),
        Line::from(format!(
            "connected {}  homed {}",
            yes(c.connected),
            yes(c.homed)
        )),
    ];
    // Most important first: a narrow panel cuts the last lines.
    st.push(Line::from(format!(
        "plan      {}",
        c.plan.as_ref().map_or("none".to_string(), |p| format!(
            "{} {} {} s",
            p.machine_name(),
            p.scheme,
            num(p.duration_s(), 2)
        ))
    )));
    if let Some(e) = &c.last_execution {
        let worst = |a: &[f64; 6]| a.iter().copied().fold(0.0, f64::max);
        st.push(Line::from(format!(
            "last run  {} s, peak {} N.m (pred {})",
            num(e.duration_s, 2),
            num(worst(&e.measured_peak_nm), 3),
            num(worst(&e.predicted_peak_nm), 3)
        )));
    }
    st.push(Line::from(format!("bus       {}", snap.bus_uri)));
    st.push(Line::from(format!("log       {}", snap.log_status)));
    if let Some(p) = &snap.log_path {
        // The folder is the session's log folder; the file names the run.
        let name = p.file_name().map_or_else(
            || p.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        st.push(Line::from(format!("file      {name}")));
    }
    st.push(Line::styled(
        "c connect  h home  g start  e execute  x stop  d disconnect",
        theme.dim(),
    ));
    frame.render_widget(
        Paragraph::new(st)
            .wrap(Wrap { trim: true })
            .block(block("rig", theme)),
        status_area,
    );

    let [faults_area, log_area] =
        Layout::horizontal([Constraint::Percentage(40), Constraint::Percentage(60)]).areas(bottom);
    // Faults newest first, then what a reset acknowledged, marked: wrapped to the panel and
    // scrolled by [ and ] (0: the newest at the top).
    let mut entries: Vec<(String, ratatui::style::Style)> = if c.faults.is_empty() {
        vec![("none active".into(), theme.good())]
    } else {
        c.faults
            .iter()
            .rev()
            .map(|f| (f.clone(), theme.bad()))
            .collect()
    };
    entries.extend(
        c.cleared_faults
            .iter()
            .rev()
            .map(|f| (format!("cleared: {f}"), theme.dim())),
    );
    let fw = faults_area.width.saturating_sub(2) as usize;
    let faults: Vec<Line> = entries
        .iter()
        .flat_map(|(t, st)| {
            super::help::wrap(t, fw)
                .into_iter()
                .map(|l| Line::styled(l, *st))
        })
        .collect();
    let fh = faults_area.height.saturating_sub(2) as usize;
    let fmax = faults.len().saturating_sub(fh);
    let fat = app.fault_scroll.min(fmax);
    let ftitle = if fmax > 0 {
        format!("faults, newest first ([ ] {}/{})", fat + 1, fmax + 1)
    } else {
        "faults (newest first)".to_string()
    };
    let faults: Vec<Line> = faults.into_iter().skip(fat).take(fh).collect();
    frame.render_widget(
        Paragraph::new(faults).block(block(&ftitle, theme)),
        faults_area,
    );
    // The session log, newest at the bottom; PgUp/PgDn go back through what it keeps.
    let h = log_area.height.saturating_sub(2) as usize;
    let n = snap.log_lines.len();
    let lmax = n.saturating_sub(h);
    let lat = app.log_scroll.min(lmax);
    app.logs_view.set([(lmax, h), (fmax, fh)]);
    let end = n - lat;
    let log: Vec<Line> = snap.log_lines[end.saturating_sub(h)..end]
        .iter()
        .map(|l| Line::from(l.clone()))
        .collect();
    let ltitle = if lat > 0 {
        format!("session log: {lat} lines back (PgDn, End: newest)")
    } else if lmax > 0 {
        "session log (PgUp: older)".to_string()
    } else {
        "session log".to_string()
    };
    frame.render_widget(Paragraph::new(log).block(block(&ltitle, theme)), log_area);
}

/// A CiA 402 state in at most 10 columns.
pub(crate) fn drive_label(s: DriveState) -> &'static str {
    match s {
        DriveState::NotReadyToSwitchOn => "not-ready",
        DriveState::SwitchOnDisabled => "sw-on-dis",
        DriveState::ReadyToSwitchOn => "ready-swon",
        DriveState::SwitchedOn => "switched",
        DriveState::OperationEnabled => "op-enabled",
        DriveState::QuickStopActive => "quick-stop",
        DriveState::FaultReactionActive => "fault-reac",
        DriveState::Fault => "fault",
    }
}

//! Setup: the prismatic axes (locked or driven), the machine they make, the tasks, the
//! scheme, objective and weights, and the plan's verdict.

use super::{block, num};
use crate::console::session::Snapshot;
use crate::tui::app::App;
use crate::tui::theme::Theme;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{List, ListItem, ListState, Paragraph, Wrap};

pub fn render(frame: &mut Frame, area: Rect, app: &App, snap: &Snapshot, theme: &Theme) {
    let [left, right] =
        Layout::horizontal([Constraint::Percentage(55), Constraint::Percentage(45)]).areas(area);
    let [axes_area, sel_area, plan_area] = Layout::vertical([
        Constraint::Length(6),
        Constraint::Length(7),
        Constraint::Min(0),
    ])
    .areas(left);
    let c = &snap.console;
    let g = &c.profile.geometry;
    let sel = &c.selection;

    let mut lines = Vec::new();
    for i in 1..=3 {
        // The rig's pattern while connected (it is what moves), else the selection's.
        let unlocked = c.machine().contains(i);
        let (mark, word, style, detail) = if unlocked {
            (
                "[x]",
                "unlocked",
                theme.good(),
                format!("{}..{} m", num(g.stroke_m[0], 3), num(g.stroke_m[1], 3)),
            )
        } else {
            (
                "[ ]",
                "locked  ",
                theme.dim(),
                format!("held at {} m", num(g.locked_delta_m[i - 1], 3)),
            )
        };
        lines.push(Line::from(vec![
            Span::styled(format!("{i} "), theme.title()),
            Span::raw(format!("{mark} axis {i} ")),
            Span::styled(word, style),
            Span::raw(format!(" {detail}")),
        ]));
    }
    lines.push(Line::from(vec![
        Span::raw("machine "),
        Span::styled(c.machine().machine_name(), theme.title()),
    ]));
    frame.render_widget(
        Paragraph::new(lines).block(block("prismatic axes (1 2 3)", theme)),
        axes_area,
    );

    let w = &sel.weights;
    let sel_lines = vec![
        Line::from(vec![
            Span::raw("task      "),
            Span::styled(sel.task.clone(), theme.title()),
        ]),
        Line::from(vec![
            Span::raw("scheme    "),
            Span::styled(sel.scheme.to_string(), theme.title()),
            Span::styled("  (s)", theme.dim()),
        ]),
        Line::from(vec![
            Span::raw("objective "),
            Span::styled(sel.objective.to_string(), theme.title()),
            Span::styled("  (o)", theme.dim()),
        ]),
        Line::from(vec![
            Span::raw(format!(
                "weights   w1 {} w2 {}",
                num(w.w_torque, 2),
                num(w.w_kappa, 2)
            )),
            Span::styled("  (w W)", theme.dim()),
        ]),
        Line::from(format!(
            "norms     tau {}  kappa {}  seed {}",
            num(w.torque_norm_nm, 3),
            num(w.kappa_norm, 2),
            sel.seed
        )),
    ];
    frame.render_widget(
        Paragraph::new(sel_lines).block(block("selection", theme)),
        sel_area,
    );

    let mut plan_lines = Vec::new();
    match &c.plan {
        None => plan_lines.push(Line::styled(
            "no plan: p optimises the selection",
            theme.dim(),
        )),
        Some(p) => {
            let e = &p.evaluation;
            plan_lines.push(Line::from(format!(
                "{} {} {} on {}",
                p.machine_name(),
                p.scheme,
                p.objective,
                p.task
            )));
            plan_lines.push(Line::from(format!(
                "cost {}  max tau {} N.m  max kappa {}",
                num(p.cost.cost, 4),
                num(e.max_torque_nm, 4),
                num(e.max_kappa, 3)
            )));
            let vars: Vec<String> = p
                .var_names
                .iter()
                .zip(&p.x)
                .map(|(n, v)| format!("{n}={}", num(*v, 4)))
                .collect();
            plan_lines.push(Line::from(vars.join(" ")));
            if c.checks.is_empty() {
                plan_lines.push(Line::styled("checks passed", theme.good()));
            } else {
                for f in &c.checks {
                    plan_lines.push(Line::styled(format!("check: {f}"), theme.bad()));
                }
            }
        }
    }
    frame.render_widget(
        Paragraph::new(plan_lines)
            .wrap(Wrap { trim: true })
            .block(block("plan", theme)),
        plan_area,
    );

    // Tasks: the cursor highlighted, the selected one marked.
    let [list_area, info_area] =
        Layout::vertical([Constraint::Min(3), Constraint::Length(4)]).areas(right);
    let items: Vec<ListItem> = app
        .tasks
        .iter()
        .map(|t| {
            let chosen = t.name == sel.task;
            let mark = if chosen { "* " } else { "  " };
            let style = if t.error.is_some() {
                theme.bad()
            } else if chosen {
                theme.title()
            } else {
                ratatui::style::Style::default()
            };
            ListItem::new(Line::styled(format!("{mark}{}", t.name), style))
        })
        .collect();
    let list = if items.is_empty() {
        List::new(vec![ListItem::new(Line::styled(
            "no tasks found (profiles/tasks/*.toml)",
            theme.bad(),
        ))])
    } else {
        List::new(items)
    }
    .block(block("tasks (Up Down, Enter)", theme))
    .highlight_style(theme.highlight());
    let mut state = ListState::default();
    if !app.tasks.is_empty() {
        state.select(Some(app.task_cursor.min(app.tasks.len() - 1)));
    }
    frame.render_stateful_widget(list, list_area, &mut state);

    let info = match app.tasks.get(app.task_cursor) {
        Some(t) => match (&t.task, &t.error) {
            (Some(k), _) => {
                let start = k.at(0.0).x;
                let end = k.at(k.duration_s).x;
                vec![
                    Line::from(format!(
                        "{} s, {} time law",
                        num(k.duration_s, 2),
                        k.time_law
                    )),
                    Line::from(format!(
                        "({}, {}) -> ({}, {}) m",
                        num(start[0], 3),
                        num(start[1], 3),
                        num(end[0], 3),
                        num(end[1], 3)
                    )),
                ]
            }
            (None, Some(e)) => vec![Line::styled(e.to_string(), theme.bad())],
            _ => vec![],
        },
        None => vec![],
    };
    frame.render_widget(
        Paragraph::new(info)
            .wrap(Wrap { trim: true })
            .block(block("task", theme)),
        info_area,
    );
}

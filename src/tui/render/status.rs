//! The two lines above the footer: the gauge of the long operation under way (elapsed and
//! remaining time) and the status line, which names the next step in the keys of the key map.

use super::super::app::App;
use super::super::theme::Theme;
use crate::console::session::Snapshot;
use crate::console::{Console, State};
use crate::resolve::{OptimiseOptions, Phase};
use ratatui::Frame;
use ratatui::layout::Rect;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;

/// What runs, how far it is (0..=1 when known) and its elapsed and remaining time in words.
#[derive(Debug, Clone, PartialEq)]
pub struct GaugeText {
    pub what: String,
    pub ratio: Option<f64>,
    pub times: String,
}

/// The gauge of the operation under way, if any.
pub fn gauge(c: &Console) -> Option<GaugeText> {
    match c.state {
        State::Planning if c.pareto.running => {
            let done = c.pareto.points.len();
            let total = c.pareto.total.max(1);
            let times = c.progress.as_ref().map_or_else(String::new, |p| {
                format!("this optimum {:.1} s elapsed", p.elapsed_s)
            });
            Some(GaugeText {
                what: format!("Pareto sweep: {done} of {total} optima"),
                ratio: Some(done as f64 / total as f64),
                times,
            })
        }
        State::Planning => {
            let p = c.progress.as_ref();
            let max = OptimiseOptions::default().max_generations;
            let (ratio, times) = match p {
                None => (None, "starting".to_string()),
                Some(p) if p.phase == Phase::Global && p.iteration > 0 => {
                    let r = (p.iteration as f64 / max as f64).min(1.0);
                    // The global phase ends at `max` generations or earlier on a stall: the
                    // remaining time is a bound.
                    let left =
                        p.elapsed_s / p.iteration as f64 * (max - p.iteration.min(max)) as f64;
                    (
                        Some(r),
                        format!("{:.1} s elapsed, at most {:.0} s left", p.elapsed_s, left),
                    )
                }
                Some(p) => (
                    None,
                    format!("{} phase, {:.1} s elapsed", p.phase, p.elapsed_s),
                ),
            };
            Some(GaugeText {
                what: "optimising".into(),
                ratio,
                times,
            })
        }
        State::Moving | State::Executing => {
            let what = if c.state == State::Moving {
                "move to the start"
            } else {
                "execution"
            };
            Some(match c.motion {
                Some(m) if m.total_s > 0.0 => GaugeText {
                    what: what.into(),
                    ratio: Some((m.t_s / m.total_s).clamp(0.0, 1.0)),
                    times: format!(
                        "{:.1} s elapsed, {:.1} s left of {:.1} s",
                        m.t_s,
                        (m.total_s - m.t_s).max(0.0),
                        m.total_s
                    ),
                },
                _ => GaugeText {
                    what: what.into(),
                    ratio: None,
                    times: match c.move_to_start_s {
                        Some(d) if c.state == State::Moving => format!("planned: {d:.1} s"),
                        _ => "starting".into(),
                    },
                },
            })
        }
        State::Homing => Some(GaugeText {
            what: "homing".into(),
            ratio: None,
            times: "until every drive reports its home".into(),
        }),
        _ => None,
    }
}

/// The rig stands at the plan's start, within the profile's start tolerances.
fn at_start(c: &Console) -> bool {
    let Some(plan) = &c.plan else { return false };
    let start = plan.start_position();
    let l = &c.profile.limits;
    (0..6).all(|j| {
        let tol = if j < 3 {
            l.start_tolerance_rad
        } else {
            l.start_tolerance_m
        };
        (c.joints.position[j] - start[j]).abs() <= tol
    })
}

/// The next step, in the keys that take it.
pub fn next_step(c: &Console) -> String {
    match c.state {
        State::Idle => "p to optimise (P: the Pareto front)".into(),
        State::Planning => "x cancels".into(),
        State::Planned if !c.checks.is_empty() => {
            "the plan fails its checks (F2): change the selection and p again".into()
        }
        State::Planned => "F5, then c to connect".into(),
        State::Connecting => "wait for the drives".into(),
        State::Connected => "h to home".into(),
        State::Ready | State::Done => match &c.plan {
            None => "p to optimise".into(),
            Some(_) if !c.checks.is_empty() => "the plan fails its checks (F2)".into(),
            Some(_) if at_start(c) => "e to execute".into(),
            Some(_) => "g to go to the start, then e to execute".into(),
        },
        State::Homing | State::Jogging | State::Moving | State::Executing => {
            "x stops, Space e-stops".into()
        }
        State::Stopping => "wait for the axes to stand".into(),
        State::Faulted | State::EStopped => "R to reset".into(),
    }
}

pub fn draw_gauge(frame: &mut Frame, area: Rect, g: &GaugeText, theme: &Theme) {
    let w = area.width as usize;
    let head = format!("{} ", g.what);
    let tail = format!(" {}", g.times);
    // The bar takes what the words leave, at least 10 cells (else the words alone).
    let room = w.saturating_sub(head.chars().count() + tail.chars().count() + 7);
    let mut spans = vec![Span::styled(head, theme.title())];
    if let Some(r) = g.ratio
        && room >= 10
    {
        let filled = ((r * room as f64).round() as usize).min(room);
        spans.push(Span::raw(format!(
            "[{}{}] {:>3.0}%",
            "█".repeat(filled),
            "·".repeat(room - filled),
            r * 100.0
        )));
    } else if let Some(r) = g.ratio {
        spans.push(Span::raw(format!("{:.0}%", r * 100.0)));
    }
    if g.ratio.is_some() {
        spans.push(Span::raw(tail));
    } else {
        spans.push(Span::raw(g.times.clone()));
    }
    frame.render_widget(Paragraph::new(Line::from(spans)), area);
}

/// The TUI's note, else the last refusal, else the next step and what the console last said.
pub fn draw_status(frame: &mut Frame, area: Rect, app: &App, snap: &Snapshot, theme: &Theme) {
    let c = &snap.console;
    let state = Span::styled(format!("{} ", c.state.name()), theme.title());
    let line = if let Some(n) = &app.note {
        Line::from(vec![state, Span::raw(n.clone())])
    } else if let Some(r) = &snap.last_refusal {
        Line::from(vec![
            Span::styled("refused ", theme.bad()),
            Span::raw(r.to_string()),
        ])
    } else {
        let said = snap
            .log_lines
            .last()
            .cloned()
            .or_else(|| c.messages.last().cloned())
            .unwrap_or_else(|| c.reason.clone());
        let mut spans = vec![
            state,
            Span::styled(format!("next: {}", next_step(c)), theme.good()),
        ];
        if !said.is_empty() {
            spans.push(Span::raw(format!(" | {said}")));
        }
        Line::from(spans)
    };
    frame.render_widget(Paragraph::new(line), area);
}

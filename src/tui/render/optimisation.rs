//! Optimisation: the optimiser's progress, the convergence curve, and the Pareto sweep as a
//! scatter of max torque against max kappa (front and dominated optima apart).

use super::{axis_labels, block, bounds, num, thin};
use crate::console::State;
use crate::console::session::Snapshot;
use crate::tui::app::App;
use crate::tui::theme::Theme;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Color;
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Chart, Dataset, GraphType, Paragraph};

pub fn render(frame: &mut Frame, area: Rect, app: &App, snap: &Snapshot, theme: &Theme) {
    let c = &snap.console;
    let [stats_area, bottom] =
        Layout::vertical([Constraint::Length(area.height.min(9)), Constraint::Min(0)]).areas(area);
    // The Pareto scatter beside the convergence once a sweep has been asked for.
    let (bottom, pareto_area) = if c.pareto.total > 0 {
        let [l, r] = Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)])
            .areas(bottom);
        (l, Some(r))
    } else {
        (bottom, None)
    };

    let mut lines = vec![Line::from(vec![
        Span::raw("state       "),
        Span::styled(
            c.state.name(),
            if c.state == State::Planning {
                theme.warn()
            } else {
                theme.title()
            },
        ),
        Span::styled(
            if c.state == State::Planning {
                "  (x cancels)"
            } else {
                "  (p optimises, P sweeps the Pareto front)"
            },
            theme.dim(),
        ),
    ])];
    let sweep = &c.pareto;
    match &c.progress {
        _ if sweep.running => {
            lines.push(Line::from(format!(
                "sweep       {} of {} weight pairs done",
                sweep.points.len(),
                sweep.total
            )));
            if let Some(p) = sweep.points.last() {
                lines.push(Line::from(format!(
                    "last        w1 {} w2 {}",
                    num(p.w_torque, 2),
                    num(p.w_kappa, 2)
                )));
                lines.push(Line::from(format!(
                    "  max tau   {} N.m   kappa {}",
                    num(p.max_torque_nm, 4),
                    num(p.max_kappa, 3)
                )));
            }
        }
        Some(p) => {
            lines.push(Line::from(format!("phase       {}", p.phase)));
            lines.push(Line::from(format!(
                "iteration   {}   evaluations {}",
                p.iteration, p.evaluations
            )));
            // The phases resample the task, so the phase's best may rise a little: the panel
            // shows the best so far, which never rises.
            let best = best_so_far(c).unwrap_or(p.best_cost);
            lines.push(Line::from(vec![
                Span::raw("best so far "),
                Span::styled(num(best, 5), theme.title()),
                Span::raw(format!(" (unitless; this phase {})", num(p.best_cost, 5))),
            ]));
            lines.push(Line::from(format!(
                "  terms     w1 tau/tau_max {}   w2 kappa/kappa_max {}",
                num(p.torque_term, 5),
                num(p.kappa_term, 5)
            )));
            let xs: Vec<String> = p.best_x.iter().map(|v| num(*v, 4)).collect();
            lines.push(Line::from(format!("best x      [{}] m", xs.join(", "))));
            lines.push(Line::from(format!("elapsed     {} s", num(p.elapsed_s, 1))));
        }
        None => lines.push(Line::styled("no optimisation yet", theme.dim())),
    }
    frame.render_widget(
        Paragraph::new(lines).block(block("optimiser", theme)),
        stats_area,
    );

    if let Some(a) = pareto_area {
        pareto(frame, a, app, snap, theme);
    }

    // Convergence: best cost against evaluations.
    let cblock = block("convergence: best cost vs evaluations", theme);
    let mut low = f64::INFINITY;
    let hist: Vec<(f64, f64)> = thin(
        c.history.iter().map(|&(e, cost)| {
            low = low.min(cost);
            (e as f64, low)
        }),
        c.history.len(),
        400,
    );
    if hist.is_empty() || bottom.height < 5 || bottom.width < 16 {
        frame.render_widget(
            Paragraph::new(Line::styled("no history yet", theme.dim())).block(cblock),
            bottom,
        );
        return;
    }
    let xb = bounds(hist.iter().map(|p| p.0), 0.0);
    let yb = bounds(hist.iter().map(|p| p.1), 0.05);
    let ds = super::line_dataset(theme.fg(Color::Cyan), &hist);
    let chart = Chart::new(vec![ds])
        .block(cblock)
        .x_axis(
            Axis::default()
                .title("evals")
                .bounds(xb)
                .labels(axis_labels(xb, 0)),
        )
        .y_axis(
            Axis::default()
                .title("cost")
                .bounds(yb)
                .labels(axis_labels(yb, 3)),
        );
    frame.render_widget(chart, bottom);
}

/// The sweep's optima: max kappa across, max torque up; the front as dots, the dominated ones
/// as fine braille (told apart without colour).
fn pareto(frame: &mut Frame, area: Rect, app: &App, snap: &Snapshot, theme: &Theme) {
    let sweep = &snap.console.pareto;
    // Once the sweep is done, a line under the chart: the marked optimum, Enter plans it.
    let marked = app.marked_optimum(&snap.console);
    let area = if !sweep.running && sweep.points.iter().any(|p| p.feasible()) && area.height >= 7 {
        let [chart, line] =
            Layout::vertical([Constraint::Min(0), Constraint::Length(1)]).areas(area);
        let text = match marked.map(|k| (k, &sweep.points[k])) {
            Some((k, p)) => {
                let what = format!(
                    " w1 {} tau {} N.m kappa {}",
                    num(p.w_torque, 2),
                    num(p.max_torque_nm, 3),
                    num(p.max_kappa, 2)
                );
                let mut spans = vec![Span::styled(format!("#{}", k + 1), theme.title())];
                let used = what.chars().count() + 4;
                spans.push(Span::raw(what));
                // The key where it fits: the footer names it too.
                if used + 15 <= line.width as usize {
                    spans.push(Span::styled(" Enter plans it", theme.dim()));
                }
                Line::from(spans)
            }
            None => Line::styled("Left/Right mark an optimum of the front", theme.dim()),
        };
        frame.render_widget(Paragraph::new(text), line);
        chart
    } else {
        area
    };
    let title = if sweep.total == 0 {
        "Pareto: max tau vs max kappa".to_string()
    } else {
        format!(
            "Pareto {}/{}: max tau vs max kappa",
            sweep.points.len(),
            sweep.total
        )
    };
    let pblock = block(&title, theme);
    let front = sweep.front();
    let (mut on, mut off) = (Vec::new(), Vec::new());
    for (p, f) in sweep.points.iter().zip(&front) {
        if p.feasible() {
            if *f { &mut on } else { &mut off }.push((p.max_kappa, p.max_torque_nm));
        }
    }
    if on.is_empty() || area.height < 5 || area.width < 16 {
        let text = if sweep.running {
            "sweeping ..."
        } else if sweep.total > 0 {
            "no feasible optimum"
        } else {
            "no sweep yet (P sweeps)"
        };
        frame.render_widget(
            Paragraph::new(Line::styled(text, theme.dim())).block(pblock),
            area,
        );
        return;
    }
    let all = || on.iter().chain(&off);
    // Room around the points: the axis titles sit in the chart's corners.
    let xb = bounds(all().map(|p| p.0), 0.1);
    let yb = bounds(all().map(|p| p.1), 0.25);
    let mark: Vec<(f64, f64)> = marked
        .map(|k| (sweep.points[k].max_kappa, sweep.points[k].max_torque_nm))
        .into_iter()
        .collect();
    let datasets = vec![
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Scatter)
            .style(theme.dim())
            .data(&off),
        Dataset::default()
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(theme.fg(Color::Yellow))
            .data(&on),
        // The marked optimum as a whole cell, told apart without colour.
        Dataset::default()
            .marker(Marker::Block)
            .graph_type(GraphType::Scatter)
            .style(theme.title())
            .data(&mark),
    ];
    let chart = Chart::new(datasets)
        .block(pblock)
        .x_axis(
            Axis::default()
                .title("max kappa")
                .bounds(xb)
                .labels(axis_labels(xb, 2)),
        )
        .y_axis(
            Axis::default()
                .title("max tau N.m")
                .bounds(yb)
                .labels(axis_labels(yb, 3)),
        );
    frame.render_widget(chart, area);
}

/// The lowest cost of the run so far (finite), over its history and its latest progress.
fn best_so_far(c: &crate::console::Console) -> Option<f64> {
    c.history
        .iter()
        .map(|h| h.1)
        .chain(c.progress.as_ref().map(|p| p.best_cost))
        .filter(|v| v.is_finite())
        .reduce(f64::min)
}

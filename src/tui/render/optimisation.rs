//! Optimisation: the optimiser's progress, the convergence curve and a Pareto scatter.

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
    let [top, bottom] =
        Layout::vertical([Constraint::Length(area.height.min(9)), Constraint::Min(0)]).areas(area);
    let [stats_area, pareto_area] =
        Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).areas(top);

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
                "  (c cancels)"
            } else {
                "  (p optimises)"
            },
            theme.dim(),
        ),
    ])];
    match &c.progress {
        Some(p) => {
            lines.push(Line::from(format!("phase       {}", p.phase)));
            lines.push(Line::from(format!(
                "iteration   {}   evaluations {}",
                p.iteration, p.evaluations
            )));
            lines.push(Line::from(vec![
                Span::raw("best cost   "),
                Span::styled(num(p.best_cost, 5), theme.title()),
            ]));
            lines.push(Line::from(format!(
                "  torque    {}   kappa {}",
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

    // Pareto: max kappa across, max torque up.
    let pblock = block("Pareto: max tau vs max kappa", theme);
    let pts: Vec<(f64, f64)> = app
        .pareto
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    if pts.is_empty() || pareto_area.height < 5 || pareto_area.width < 16 {
        frame.render_widget(
            Paragraph::new(Line::styled("no front computed", theme.dim())).block(pblock),
            pareto_area,
        );
    } else {
        let xb = bounds(pts.iter().map(|p| p.0), 0.05);
        let yb = bounds(pts.iter().map(|p| p.1), 0.05);
        let ds = Dataset::default()
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(theme.fg(Color::Yellow))
            .data(&pts);
        let chart = Chart::new(vec![ds])
            .block(pblock)
            .x_axis(
                Axis::default()
                    .title("kappa")
                    .bounds(xb)
                    .labels(axis_labels(xb, 2)),
            )
            .y_axis(
                Axis::default()
                    .title("N.m")
                    .bounds(yb)
                    .labels(axis_labels(yb, 3)),
            );
        frame.render_widget(chart, pareto_area);
    }

    // Convergence: best cost against evaluations.
    let cblock = block("convergence: best cost vs evaluations", theme);
    let hist: Vec<(f64, f64)> = thin(
        c.history.iter().map(|&(e, cost)| (e as f64, cost)),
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
    let ds = Dataset::default()
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(theme.fg(Color::Cyan))
        .data(&hist);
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

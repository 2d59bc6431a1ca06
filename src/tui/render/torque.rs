//! Torque: a signed gauge per active joint (predicted bar, measured marker, nominal and tau_max
//! ticks) and the plan's tau(t) and kappa(t) with their limits.

use super::{axis_labels, block, bounds, joint_color, num, thin};
use crate::console::session::Snapshot;
use crate::console::{MeasuredRun, State};
use crate::plan::Plan;
use crate::tui::app::App;
use crate::tui::theme::Theme;
use crate::tui::widgets::SignedGauge;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Color;
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Chart, Dataset, GraphType, Paragraph};

/// theta1..3 -> 0..2, delta1..3 -> 3..5 (the JointView order).
pub(crate) fn joint_index(name: &str) -> Option<usize> {
    let (base, n) = if let Some(n) = name.strip_prefix("theta") {
        (0, n)
    } else {
        (3, name.strip_prefix("delta")?)
    };
    let i: usize = n.parse().ok()?;
    (1..=3).contains(&i).then_some(base + i - 1)
}

/// The plan sample shown: while the plan executes, the plan time the rig is at (the rig's
/// own progress, not its clock since connect), so measured is beside predicted at that time;
/// else the scrub index.
pub(crate) fn sample_index(app: &App, snap: &Snapshot, plan: &Plan) -> usize {
    let n = plan.trace.t_s.len();
    let c = &snap.console;
    if let (State::Executing, Some(m), true) = (c.state, c.motion, n > 1) {
        let dt = plan.duration_s() / (n - 1) as f64;
        if dt > 0.0 && m.t_s.is_finite() {
            return ((m.t_s / dt).round().max(0.0) as usize).min(n - 1);
        }
    }
    app.scrub_index(n)
}

/// The measured run of this plan, once it is over (during it the live joints are measured).
fn finished_run<'a>(
    c: &'a crate::console::Console,
    plan: Option<&Plan>,
) -> Option<&'a MeasuredRun> {
    let run = c.measured_run.as_ref()?;
    let same = plan.is_some_and(|p| std::ptr::eq(p, run.plan.as_ref()));
    (same && c.state != State::Executing && !run.samples.is_empty()).then_some(run)
}

pub fn render(frame: &mut Frame, area: Rect, app: &App, snap: &Snapshot, theme: &Theme) {
    let c = &snap.console;
    let plan = c.plan.as_deref();
    let run = finished_run(c, plan);
    let names: Vec<String> = match plan {
        Some(p) => p.joint_names.clone(),
        None => (1..=3)
            .map(|i| format!("theta{i}"))
            .chain(c.machine().chains().map(|i| format!("delta{i}")))
            .collect(),
    };
    let nominal = c.profile.motor.nominal_torque_nm;
    let tau_max = c.profile.cost.torque_norm_nm;
    let range = {
        let r = nominal.abs().max(tau_max.abs()) * 1.25;
        if r.is_finite() && r > 0.0 { r } else { 1.0 }
    };
    let k = plan.map(|p| sample_index(app, snap, p));

    let gauges_h = (names.len() as u16 + 3).min(area.height);
    let [gauges_area, charts_area] =
        Layout::vertical([Constraint::Length(gauges_h), Constraint::Min(0)]).areas(area);
    let gb = block(
        if run.is_some() {
            "torque per joint: bar predicted, ◆ measured in the last run"
        } else {
            "torque per joint: bar predicted, ◆ measured"
        },
        theme,
    );
    let inner = gb.inner(gauges_area);
    frame.render_widget(gb, gauges_area);
    if inner.height > 0 {
        let when = match (plan, k) {
            (Some(p), Some(k)) => format!(
                "t {} s ({}/{})",
                num(p.t_s(k), 3),
                k,
                p.trace.t_s.len().saturating_sub(1)
            ),
            _ => "no plan".into(),
        };
        let head = Line::from(vec![
            Span::raw(format!("±{} N.m  ", num(range, 2))),
            Span::styled("┃", theme.warn()),
            Span::raw(format!(" nominal {}  ", num(nominal, 2))),
            Span::styled("┊", theme.dim()),
            Span::raw(format!(" tau_max {}  ", num(tau_max, 2))),
            Span::raw(when),
        ]);
        frame.render_widget(Paragraph::new(head), Rect { height: 1, ..inner });
        let ticks = [(tau_max, '┊'), (nominal, '┃')];
        for (row, name) in names.iter().enumerate() {
            let y = inner.y + 1 + row as u16;
            if y >= inner.bottom() {
                break;
            }
            let predicted = match (plan, k) {
                (Some(p), Some(k)) => p
                    .trace
                    .tau_nm
                    .get(k)
                    .and_then(|t| t.get(row).copied())
                    .unwrap_or(f64::NAN),
                _ => f64::NAN,
            };
            // After the run: what it measured at this plan time; else the live joints.
            let measured = joint_index(name).and_then(|j| match (run, plan, k) {
                (Some(r), Some(p), Some(k)) => r.at(p.t_s(k)).map(|m| m[j]),
                _ => c.connected.then(|| c.joints.torque_nm[j]),
            });
            let text_w = 28.min(inner.width / 2);
            let [label_a, gauge_a, text_a] = Layout::horizontal([
                Constraint::Length(8.min(inner.width / 4)),
                Constraint::Min(0),
                Constraint::Length(text_w),
            ])
            .areas(Rect::new(inner.x, y, inner.width, 1));
            frame.render_widget(
                Paragraph::new(Span::styled(name.clone(), joint_color(theme, row))),
                label_a,
            );
            let over = predicted.abs() > nominal;
            frame.render_widget(
                SignedGauge {
                    value: predicted,
                    marker: measured,
                    range,
                    ticks: &ticks,
                    bar_style: if over {
                        theme.bad()
                    } else {
                        joint_color(theme, row)
                    },
                    over_style: theme.bad(),
                    marker_style: theme.title(),
                    tick_style: theme.dim(),
                },
                gauge_a,
            );
            // + 0.0: a measured -0.0 reads +0.000.
            let meas = measured.map_or_else(|| "—".to_string(), |m| format!("{:+.3}", m + 0.0));
            let pred = if predicted.is_finite() {
                format!("{predicted:+.3}")
            } else {
                num(predicted, 3)
            };
            frame.render_widget(Paragraph::new(format!(" pred {pred} meas {meas}")), text_a);
        }
    }

    let Some(p) = plan else {
        frame.render_widget(
            Paragraph::new(Line::styled("no plan: the charts need one", theme.dim()))
                .block(block("tau(t), kappa(t)", theme)),
            charts_area,
        );
        return;
    };
    let [tau_area, kappa_area] =
        Layout::horizontal([Constraint::Percentage(60), Constraint::Percentage(40)])
            .areas(charts_area);
    let t_now = k.map_or(f64::NAN, |k| p.t_s(k));
    let n = p.trace.t_s.len();
    let tb = bounds(p.trace.t_s.iter().copied(), 0.0);

    // tau(t)
    let series: Vec<Vec<(f64, f64)>> = (0..names.len())
        .map(|j| {
            thin(
                p.trace
                    .t_s
                    .iter()
                    .zip(&p.trace.tau_nm)
                    .map(|(&t, tau)| (t, tau.get(j).copied().unwrap_or(f64::NAN))),
                n,
                300,
            )
        })
        .collect();
    let peak = series
        .iter()
        .flatten()
        .map(|p| p.1.abs())
        .fold(nominal.max(tau_max), f64::max);
    let yb = if peak.is_finite() && peak > 0.0 {
        [-peak * 1.1, peak * 1.1]
    } else {
        [-1.0, 1.0]
    };
    let hline = |v: f64| vec![(tb[0], v), (tb[1], v)];
    let lines_data = [
        hline(nominal),
        hline(-nominal),
        hline(tau_max),
        hline(-tau_max),
    ];
    let cursor = vec![(t_now, yb[0]), (t_now, yb[1])];
    let mut ds: Vec<Dataset> = series
        .iter()
        .enumerate()
        .map(|(j, s)| {
            Dataset::default()
                .name(names[j].clone())
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(joint_color(theme, j))
                .data(s)
        })
        .collect();
    // The last run's measured torques, as dots in each joint's colour.
    let measured: Vec<Vec<(f64, f64)>> = match run {
        Some(r) => names
            .iter()
            .map(|name| match joint_index(name) {
                Some(j) => thin(
                    r.samples.iter().map(|(t, m)| (*t, m[j])),
                    r.samples.len(),
                    200,
                ),
                None => Vec::new(),
            })
            .collect(),
        None => Vec::new(),
    };
    for (j, m) in measured.iter().enumerate() {
        ds.push(
            Dataset::default()
                .marker(Marker::Dot)
                .graph_type(GraphType::Scatter)
                .style(joint_color(theme, j))
                .data(m),
        );
    }
    for (i, l) in lines_data.iter().enumerate() {
        ds.push(
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(if i < 2 { theme.warn() } else { theme.dim() })
                .data(l),
        );
    }
    if t_now.is_finite() {
        ds.push(
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(theme.fg(Color::White))
                .data(&cursor),
        );
    }
    if tau_area.width >= 16 && tau_area.height >= 5 {
        let chart = Chart::new(ds)
            .block(block(
                if run.is_some() {
                    "tau(t) N.m: plan, dots last run"
                } else {
                    "tau(t) N.m, limits nominal and tau_max"
                },
                theme,
            ))
            .x_axis(
                Axis::default()
                    .title("s")
                    .bounds(tb)
                    .labels(axis_labels(tb, 2)),
            )
            .y_axis(Axis::default().bounds(yb).labels(axis_labels(yb, 2)));
        frame.render_widget(chart, tau_area);
    }

    // kappa(t)
    let limit = c.profile.limits.kappa_limit;
    let kap = thin(
        p.trace
            .t_s
            .iter()
            .copied()
            .zip(p.trace.kappa.iter().copied()),
        n,
        300,
    );
    let kmax = kap.iter().map(|p| p.1).fold(limit, f64::max);
    let kb = if kmax.is_finite() && kmax > 1.0 {
        [1.0, kmax * 1.1]
    } else {
        [0.0, 10.0]
    };
    let lim = hline(limit);
    let kcursor = vec![(t_now, kb[0]), (t_now, kb[1])];
    let mut kds = vec![
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(theme.fg(Color::Cyan))
            .data(&kap),
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(theme.bad())
            .data(&lim),
    ];
    if t_now.is_finite() {
        kds.push(
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(theme.fg(Color::White))
                .data(&kcursor),
        );
    }
    if kappa_area.width >= 16 && kappa_area.height >= 5 {
        let title = format!("kappa(t), limit {}", num(limit, 1));
        let chart = Chart::new(kds)
            .block(block(&title, theme))
            .x_axis(
                Axis::default()
                    .title("s")
                    .bounds(tb)
                    .labels(axis_labels(tb, 2)),
            )
            .y_axis(Axis::default().bounds(kb).labels(axis_labels(kb, 1)));
        frame.render_widget(chart, kappa_area);
    }
}

//! Torque: a signed gauge per active joint (predicted bar, measured marker, nominal and tau_max
//! ticks) and the plan's tau(t) and kappa(t) with their limits. Revolute joints in their motor
//! torque (N.m), prismatic ones in the axial force their screw pushes with (N, eq. 22).

use super::{axis_labels, block, bounds, joint_color, line_dataset, num, thin};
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
pub(crate) fn finished_run<'a>(
    c: &'a crate::console::Console,
    plan: Option<&Plan>,
) -> Option<&'a MeasuredRun> {
    let run = c.measured_run.as_ref()?;
    let same = plan.is_some_and(|p| std::ptr::eq(p, run.plan.as_ref()));
    (same && c.state != State::Executing && !run.samples.is_empty()).then_some(run)
}

/// How a joint's row is shown: revolute in its motor torque, prismatic in the screw's axial
/// force (the same bar, its scale in N).
#[derive(Clone, Copy)]
struct Unit {
    scale: f64,
    name: &'static str,
    prec: usize,
}

fn unit_of(name: &str, c: &crate::console::Console) -> Unit {
    if name.starts_with("delta") {
        Unit {
            scale: c.profile.transmission.axial_force_n(1.0),
            name: "N",
            prec: 1,
        }
    } else {
        Unit {
            scale: 1.0,
            name: "N.m",
            prec: 3,
        }
    }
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
    let units: Vec<Unit> = names.iter().map(|n| unit_of(n, c)).collect();
    let prismatic = names.iter().any(|n| n.starts_with("delta"));
    let nominal = c.profile.motor.nominal_torque_nm;
    let tau_max = c.profile.cost.torque_norm_nm;
    let range = {
        let r = nominal.abs().max(tau_max.abs()) * 1.25;
        if r.is_finite() && r > 0.0 { r } else { 1.0 }
    };
    let k = plan.map(|p| sample_index(app, snap, p));

    // A scale line for the revolute joints, and one in N for the prismatic ones.
    let heads = 1 + u16::from(prismatic);
    let gauges_h = (names.len() as u16 + 2 + heads).min(area.height);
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
        let scale_line = |who: &str, u: Unit, tail: String| {
            let v = |x: f64| num(x * u.scale, if u.scale == 1.0 { 2 } else { 0 });
            Line::from(vec![
                Span::raw(format!("{who} ±{} {}  ", v(range), u.name)),
                Span::styled("┃", theme.warn()),
                Span::raw(format!(" nominal {}  ", v(nominal))),
                Span::styled("┊", theme.dim()),
                Span::raw(format!(" tau_max {}  ", v(tau_max))),
                Span::raw(tail),
            ])
        };
        let revolute = unit_of("theta", c);
        let mut head = vec![scale_line("theta", revolute, when)];
        if prismatic {
            head.push(scale_line(
                "delta",
                unit_of("delta", c),
                "screw force, eq. 22".into(),
            ));
        }
        let head_h = (head.len() as u16).min(inner.height);
        frame.render_widget(
            Paragraph::new(head),
            Rect {
                height: head_h,
                ..inner
            },
        );
        for (row, name) in names.iter().enumerate() {
            let y = inner.y + heads + row as u16;
            if y >= inner.bottom() {
                break;
            }
            let u = units[row];
            let ticks = [(tau_max * u.scale, '┊'), (nominal * u.scale, '┃')];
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
                (Some(r), Some(p), Some(k)) => r.at(p.t_s(k)).map(|m| m.torque_nm[j]),
                _ => c.connected.then(|| c.joints.torque_nm[j]),
            });
            let text_w = 30.min(inner.width / 2);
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
                    value: predicted * u.scale,
                    marker: measured.map(|m| m * u.scale),
                    range: range * u.scale,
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
            let meas = measured.map_or_else(
                || "—".to_string(),
                |m| format!("{:+.*}", u.prec, m * u.scale + 0.0),
            );
            let pred = if predicted.is_finite() {
                format!("{:+.*}", u.prec, predicted * u.scale)
            } else {
                num(predicted, 3)
            };
            frame.render_widget(
                Paragraph::new(format!(" pred {pred} meas {meas} {}", u.name)),
                text_a,
            );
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
    let t_now = k.map_or(f64::NAN, |k| p.t_s(k));
    let cx = ChartCtx {
        plan: p,
        run,
        names: &names,
        nominal,
        tau_max,
        t_now,
        theme,
    };
    let kappa_area = if prismatic {
        let [tau_area, force_area, kappa_area] = Layout::horizontal([
            Constraint::Percentage(36),
            Constraint::Percentage(36),
            Constraint::Percentage(28),
        ])
        .areas(charts_area);
        cx.joints(frame, tau_area, false, revolute_unit());
        cx.joints(frame, force_area, true, unit_of("delta", c));
        kappa_area
    } else {
        let [tau_area, kappa_area] =
            Layout::horizontal([Constraint::Percentage(60), Constraint::Percentage(40)])
                .areas(charts_area);
        cx.joints(frame, tau_area, false, revolute_unit());
        kappa_area
    };
    let n = p.trace.t_s.len();
    let tb = bounds(p.trace.t_s.iter().copied(), 0.0);
    let hline = |v: f64| vec![(tb[0], v), (tb[1], v)];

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
        line_dataset(theme.fg(Color::Cyan), &kap),
        line_dataset(theme.bad(), &lim),
    ];
    if t_now.is_finite() {
        kds.push(line_dataset(theme.fg(Color::White), &kcursor));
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

fn revolute_unit() -> Unit {
    Unit {
        scale: 1.0,
        name: "N.m",
        prec: 3,
    }
}

/// What the joint charts draw from.
struct ChartCtx<'a> {
    plan: &'a Plan,
    run: Option<&'a MeasuredRun>,
    names: &'a [String],
    nominal: f64,
    tau_max: f64,
    t_now: f64,
    theme: &'a Theme,
}

impl ChartCtx<'_> {
    /// The plan's tau(t) of the revolute joints (N.m) or the prismatic ones' F(t) (N), with
    /// the nominal and tau_max limits in that unit, the last run's measured as dots.
    fn joints(&self, frame: &mut Frame, area: Rect, prismatic: bool, u: Unit) {
        let (p, theme) = (self.plan, self.theme);
        let rows: Vec<usize> = (0..self.names.len())
            .filter(|&j| self.names[j].starts_with("delta") == prismatic)
            .collect();
        let n = p.trace.t_s.len();
        let tb = bounds(p.trace.t_s.iter().copied(), 0.0);
        let series: Vec<Vec<(f64, f64)>> =
            rows.iter()
                .map(|&j| {
                    thin(
                        p.trace.t_s.iter().zip(&p.trace.tau_nm).map(|(&t, tau)| {
                            (t, tau.get(j).copied().unwrap_or(f64::NAN) * u.scale)
                        }),
                        n,
                        300,
                    )
                })
                .collect();
        let (nominal, tau_max) = (self.nominal * u.scale, self.tau_max * u.scale);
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
        let cursor = vec![(self.t_now, yb[0]), (self.t_now, yb[1])];
        let mut ds: Vec<Dataset> = series
            .iter()
            .zip(&rows)
            .map(|(s, &j)| {
                Dataset::default()
                    .name(self.names[j].clone())
                    .marker(Marker::Braille)
                    .graph_type(GraphType::Line)
                    .style(joint_color(theme, j))
                    .data(s)
            })
            .collect();
        // The last run's measured values, as dots in each joint's colour.
        let measured: Vec<(usize, Vec<(f64, f64)>)> = match self.run {
            Some(r) => rows
                .iter()
                .filter_map(|&row| {
                    let j = joint_index(&self.names[row])?;
                    let dots = thin(
                        r.samples
                            .iter()
                            .map(|m| (m.t_plan_s, m.torque_nm[j] * u.scale)),
                        r.samples.len(),
                        200,
                    );
                    Some((row, dots))
                })
                .collect(),
            None => Vec::new(),
        };
        for (row, m) in &measured {
            ds.push(
                Dataset::default()
                    .marker(Marker::Dot)
                    .graph_type(GraphType::Scatter)
                    .style(joint_color(theme, *row))
                    .data(m),
            );
        }
        for (i, l) in lines_data.iter().enumerate() {
            ds.push(line_dataset(
                if i < 2 { theme.warn() } else { theme.dim() },
                l,
            ));
        }
        if self.t_now.is_finite() {
            ds.push(line_dataset(theme.fg(Color::White), &cursor));
        }
        if area.width >= 16 && area.height >= 5 {
            let what = if prismatic { "F(t)" } else { "tau(t)" };
            let title = match (self.run.is_some(), prismatic) {
                (true, _) => format!("{what} {}, dots: run", u.name),
                (false, true) => format!("{what} {}, delta", u.name),
                (false, false) => format!("{what} {}, theta", u.name),
            };
            let prec = if prismatic { 0 } else { 2 };
            let chart = Chart::new(ds)
                .block(block(&title, theme))
                .x_axis(
                    Axis::default()
                        .title("s")
                        .bounds(tb)
                        .labels(axis_labels(tb, 2)),
                )
                .y_axis(Axis::default().bounds(yb).labels(axis_labels(yb, prec)));
            frame.render_widget(chart, area);
        }
    }
}

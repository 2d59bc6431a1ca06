//! Workspace: the machine to scale on a braille canvas (guides with their strokes, arms A-B-C,
//! the platform, the task path) and where kappa exceeds its limit for the current delta.

use super::torque::{finished_run, sample_index};
use super::{block, num};
use crate::console::session::Snapshot;
use crate::model::Manipulator;
use crate::tui::app::App;
use crate::tui::geometry::{
    Configuration, KappaRegion, RegionKey, configuration, forward_kinematics,
};
use crate::tui::theme::Theme;
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::Color;
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use ratatui::widgets::canvas::{Canvas, Line as CLine, Points};

/// Grid of the kappa region: coarse on purpose (it is recomputed when delta or alpha change).
const GRID: (usize, usize) = (64, 40);

/// What the view draws the machine at, and where that came from.
struct Shown {
    config: Option<Configuration>,
    source: String,
    /// After a run, scrubbed: the planned pose at that time beside the measured one, and the
    /// platform's measured path over the whole run.
    planned: Option<Configuration>,
    measured_path: Vec<(f64, f64)>,
}

/// The platform path the run's measured joints put it on (forward kinematics of at most
/// `n` samples, each from the planned pose at its time).
fn measured_path(
    m: &Manipulator,
    run: &crate::console::MeasuredRun,
    task: Option<&crate::model::Task>,
    n: usize,
) -> Vec<(f64, f64)> {
    let len = run.samples.len();
    let stride = len.div_ceil(n.max(1)).max(1);
    let mut last = None;
    run.samples
        .iter()
        .enumerate()
        .filter(|(i, _)| i % stride == 0 || *i + 1 == len)
        .filter_map(|(_, s)| {
            let guess = task.map(|t| t.at(s.t_plan_s).x).or(last)?;
            let x = forward_kinematics(m, theta_of(&s.position), delta_of(&s.position), guess)?;
            last = Some(x);
            Some((x[0], x[1]))
        })
        .collect()
}

fn theta_of(q: &[f64; 6]) -> [f64; 3] {
    [q[0], q[1], q[2]]
}

fn delta_of(q: &[f64; 6]) -> [f64; 3] {
    [q[3], q[4], q[5]]
}

fn shown(app: &App, snap: &Snapshot, m: &Manipulator) -> Shown {
    let c = &snap.console;
    let locked = c.profile.geometry.locked_delta_m;
    // The plan's pose at the scrub index (or the selected task's start) is also the guess for
    // the forward kinematics of measured joints.
    let (plan_pose, plan_delta, plan_label) = match c.plan.as_deref() {
        Some(p) if !p.trace.t_s.is_empty() => {
            let k = sample_index(app, snap, p);
            let pose = app.task(&p.task).map(|t| t.at(p.t_s(k)).x);
            let d = p.trace.delta_m.get(k).copied().unwrap_or(locked);
            (pose, d, format!("plan {} s ({k})", num(p.t_s(k), 3)))
        }
        _ => (
            app.task(&c.selection.task).map(|t| t.at(0.0).x),
            locked,
            "task start, locked deltas".to_string(),
        ),
    };
    // After the run of this plan: where its measured joints were at the scrubbed plan time
    // (not the live pose, where the rig now stands), beside the planned pose.
    if let (Some(run), Some(p)) = (finished_run(c, c.plan.as_deref()), c.plan.as_deref())
        && !p.trace.t_s.is_empty()
    {
        let k = sample_index(app, snap, p);
        let task = app.task(&p.task);
        let planned = plan_pose.and_then(|x| configuration(m, x, plan_delta));
        let config = run.at(p.t_s(k)).and_then(|s| {
            let delta = delta_of(&s.position);
            let guess = plan_pose.unwrap_or([0.0, 0.0, 0.0]);
            forward_kinematics(m, theta_of(&s.position), delta, guess)
                .and_then(|x| configuration(m, x, delta))
        });
        let found = if config.is_some() {
            ""
        } else {
            ", no pose found"
        };
        return Shown {
            config,
            source: format!("run {} s ({k}){found}", num(p.t_s(k), 3)),
            planned,
            measured_path: measured_path(m, run, task, 100),
        };
    }
    if c.connected {
        let j = &c.joints;
        let delta = delta_of(&j.position);
        let guess = plan_pose.unwrap_or([0.0, 0.0, 0.0]);
        let config = forward_kinematics(m, theta_of(&j.position), delta, guess)
            .and_then(|x| configuration(m, x, delta));
        let source = if config.is_some() {
            "measured joints"
        } else {
            "measured joints (no pose found)"
        };
        return Shown {
            config,
            source: source.into(),
            planned: None,
            measured_path: Vec::new(),
        };
    }
    Shown {
        config: plan_pose.and_then(|x| configuration(m, x, plan_delta)),
        source: plan_label,
        planned: None,
        measured_path: Vec::new(),
    }
}

/// World bounds [x0, x1, y0, y1] holding the guides, stretched to the area so that x and y
/// have the same scale (a braille dot is as wide as it is tall: 2x4 per cell of 1:2).
fn world_bounds(m: &Manipulator, cols: u16, rows: u16) -> [f64; 4] {
    let [lo, hi] = m.stroke_m();
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    for i in 0..3 {
        for d in [lo, hi] {
            let p = m.guide_point(i, d);
            b[0] = b[0].min(p[0]);
            b[1] = b[1].max(p[0]);
            b[2] = b[2].min(p[1]);
            b[3] = b[3].max(p[1]);
        }
    }
    if b.iter().any(|v| !v.is_finite()) {
        b = [-0.5, 0.5, -0.5, 0.5];
    }
    let pad = 0.03;
    let (mut w, mut h) = (b[1] - b[0] + 2.0 * pad, b[3] - b[2] + 2.0 * pad);
    let (cx, cy) = ((b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0);
    let aspect = f64::from(cols.max(1)) / (2.0 * f64::from(rows.max(1)));
    if w / h < aspect {
        w = h * aspect;
    } else {
        h = w / aspect;
    }
    [cx - w / 2.0, cx + w / 2.0, cy - h / 2.0, cy + h / 2.0]
}

pub fn render(frame: &mut Frame, area: Rect, app: &App, snap: &Snapshot, theme: &Theme) {
    let c = &snap.console;
    let side_w = if area.width >= 100 { 34 } else { 26 }.min(area.width / 2);
    let [canvas_area, side] =
        Layout::horizontal([Constraint::Min(0), Constraint::Length(side_w)]).areas(area);
    let m = Manipulator::new(&c.profile, c.machine());
    let shown = shown(app, snap, &m);
    let cblock = block("workspace (to scale)", theme);
    let inner = cblock.inner(canvas_area);
    let wb = world_bounds(&m, inner.width, inner.height);
    let limit = c.profile.limits.kappa_limit;

    // The kappa region for this (delta, alpha): from the cache unless they changed.
    let region_pts: Vec<(f64, f64)> = match &shown.config {
        Some(cfg) => {
            let key = RegionKey::new(cfg.delta_m, cfg.pose[2], wb, limit, GRID);
            let mut cache = app.kappa_cache.borrow_mut();
            if cache.as_ref().is_none_or(|r| r.key != key) {
                *cache = Some(KappaRegion::compute(
                    &m,
                    cfg.delta_m,
                    cfg.pose[2],
                    wb,
                    limit,
                    GRID,
                ));
            }
            cache.as_ref().map(|r| r.points.clone()).unwrap_or_default()
        }
        None => Vec::new(),
    };
    let path: Vec<(f64, f64)> = c
        .plan
        .as_deref()
        .and_then(|p| app.task(&p.task))
        .or_else(|| app.task(&c.selection.task))
        .map(|t| {
            (0..=100)
                .map(|i| {
                    let x = t.at(t.duration_s * f64::from(i) / 100.0).x;
                    (x[0], x[1])
                })
                .collect()
        })
        .unwrap_or_default();
    let [lo, hi] = m.stroke_m();
    let guides: Vec<([f64; 2], [f64; 2])> = (0..3)
        .map(|i| (m.guide_point(i, lo), m.guide_point(i, hi)))
        .collect();
    let t = *theme;
    let cfg = shown.config;
    let planned = shown.planned;
    let run_path = shown.measured_path;
    let after_run = planned.is_some() || !run_path.is_empty();
    if inner.width >= 2 && inner.height >= 2 {
        let canvas = Canvas::default()
            .block(cblock)
            .marker(Marker::Braille)
            .x_bounds([wb[0], wb[1]])
            .y_bounds([wb[2], wb[3]])
            .paint(move |ctx| {
                ctx.draw(&Points {
                    coords: &region_pts,
                    color: t.color(Color::Red),
                });
                ctx.layer();
                for (i, (a, b)) in guides.iter().enumerate() {
                    ctx.draw(&CLine::new(
                        a[0],
                        a[1],
                        b[0],
                        b[1],
                        t.color(Color::DarkGray),
                    ));
                    ctx.print(b[0], b[1], Span::styled(format!("{}", i + 1), t.dim()));
                }
                for w in path.windows(2) {
                    ctx.draw(&CLine::new(
                        w[0].0,
                        w[0].1,
                        w[1].0,
                        w[1].1,
                        t.color(Color::Magenta),
                    ));
                }
                for w in run_path.windows(2) {
                    ctx.draw(&CLine::new(
                        w[0].0,
                        w[0].1,
                        w[1].0,
                        w[1].1,
                        t.color(Color::White),
                    ));
                }
                if let Some(pl) = &planned {
                    for i in 0..3 {
                        let p = pl.points[i][2];
                        let q = pl.points[(i + 1) % 3][2];
                        ctx.draw(&CLine::new(p[0], p[1], q[0], q[1], t.color(Color::Magenta)));
                    }
                }
                if let Some(cfg) = &cfg {
                    for ch in &cfg.points {
                        let [a, b, cpt] = *ch;
                        ctx.draw(&CLine::new(a[0], a[1], b[0], b[1], t.color(Color::Cyan)));
                        ctx.draw(&CLine::new(
                            b[0],
                            b[1],
                            cpt[0],
                            cpt[1],
                            t.color(Color::Yellow),
                        ));
                    }
                    for i in 0..3 {
                        let p = cfg.points[i][2];
                        let q = cfg.points[(i + 1) % 3][2];
                        ctx.draw(&CLine::new(p[0], p[1], q[0], q[1], t.color(Color::Green)));
                    }
                }
            });
        frame.render_widget(canvas, canvas_area);
    } else {
        frame.render_widget(cblock, canvas_area);
    }

    let mut lines = vec![
        Line::from(vec![
            Span::raw("at "),
            Span::styled(shown.source, theme.title()),
        ]),
        Line::from(format!("machine {}", c.machine().machine_name())),
    ];
    match &cfg {
        Some(cfg) => {
            lines.push(Line::from(format!(
                "x {} y {} m",
                num(cfg.pose[0], 4),
                num(cfg.pose[1], 4)
            )));
            lines.push(Line::from(format!("alpha {} rad", num(cfg.pose[2], 4))));
            if let Some(pl) = &planned {
                let off_mm = 1e3 * (cfg.pose[0] - pl.pose[0]).hypot(cfg.pose[1] - pl.pose[1]);
                lines.push(Line::from(format!(
                    "plan x {} y {}",
                    num(pl.pose[0], 4),
                    num(pl.pose[1], 4)
                )));
                lines.push(Line::from(format!("off the plan {} mm", num(off_mm, 2))));
            }
            for i in 0..3 {
                lines.push(Line::from(format!(
                    "delta{} {} m",
                    i + 1,
                    num(cfg.delta_m[i], 4)
                )));
            }
            let ks = if cfg.kappa > limit {
                theme.bad()
            } else {
                theme.good()
            };
            lines.push(Line::from(vec![
                Span::raw("kappa "),
                Span::styled(num(cfg.kappa, 3), ks),
                Span::raw(format!(" (limit {})", num(limit, 1))),
            ]));
        }
        None => lines.push(Line::styled("no reachable configuration", theme.bad())),
    }
    lines.push(Line::from(""));
    if app.no_color {
        // No colour words where there is no colour: say what the drawing holds.
        lines.push(Line::from("drawn: guides + strokes,"));
        lines.push(Line::from("links A-B and B-C, platform,"));
        lines.push(Line::from("task path (NO_COLOR: alike)"));
        if after_run {
            lines.push(Line::from("measured path of the run"));
            lines.push(Line::from("and the planned platform"));
        }
    } else {
        lines.push(Line::styled("guides + strokes  grey", theme.dim()));
        lines.push(Line::styled("A-B cyan, B-C yellow", theme.fg(Color::Cyan)));
        lines.push(Line::styled("platform green", theme.good()));
        lines.push(Line::styled("task path magenta", theme.fg(Color::Magenta)));
        if after_run {
            lines.push(Line::styled(
                "planned platform magenta",
                theme.fg(Color::Magenta),
            ));
            lines.push(Line::styled("measured path white", theme.fg(Color::White)));
        }
    }
    lines.push(Line::styled(
        format!("dots: kappa > {}", num(limit, 1)),
        theme.bad(),
    ));
    lines.push(Line::styled("Left Right PgUp PgDn: scrub", theme.dim()));
    frame.render_widget(Paragraph::new(lines).block(block("pose", theme)), side);
}

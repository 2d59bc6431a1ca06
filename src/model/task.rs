//! End-effector tasks: paths (line, arc, waypoints) run by a time law, sampled as pose,
//! velocity and acceleration at t_k = k T / (N - 1).

use super::PoseRates;
use crate::profile::{PathSpec, TaskFile, TimeLawSpec};

/// A rest-to-rest time law s(u), u = t/T in [0, 1], s(0) = 0, s(1) = 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeLaw {
    /// s = 10u^3 - 15u^4 + 6u^5: zero rate and acceleration at both ends (the paper's).
    Quintic,
    /// s = 3u^2 - 2u^3: zero rate at both ends.
    Cubic,
    /// Constant acceleration for a fraction of the time, cruise, constant deceleration.
    Trapezoidal { accel_fraction: f64 },
}

/// The law in words, as the task file names it (`quintic`, `cubic`, `trapezoidal, 25 %
/// accelerating`): the screen shows no Rust debug text.
impl std::fmt::Display for TimeLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TimeLaw::Quintic => f.write_str("quintic"),
            TimeLaw::Cubic => f.write_str("cubic"),
            TimeLaw::Trapezoidal { accel_fraction } => write!(
                f,
                "trapezoidal, {} % accelerating",
                crate::profile::readable(accel_fraction * 100.0)
            ),
        }
    }
}

impl TimeLaw {
    /// (s, ds/du, d2s/du2) at u (clamped to [0, 1]).
    #[inline]
    pub fn eval(&self, u: f64) -> (f64, f64, f64) {
        let u = u.clamp(0.0, 1.0);
        match *self {
            TimeLaw::Quintic => {
                let (u2, u3) = (u * u, u * u * u);
                (
                    u3 * (10.0 - 15.0 * u + 6.0 * u2),
                    30.0 * u2 * (1.0 - 2.0 * u + u2),
                    60.0 * u * (1.0 - 3.0 * u + 2.0 * u2),
                )
            }
            TimeLaw::Cubic => (u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u), 6.0 - 12.0 * u),
            TimeLaw::Trapezoidal { accel_fraction: f } => {
                let v = 1.0 / (1.0 - f);
                let a = v / f;
                if u < f {
                    (0.5 * a * u * u, a * u, a)
                } else if u <= 1.0 - f {
                    (0.5 * a * f * f + v * (u - f), v, 0.0)
                } else {
                    let r = 1.0 - u;
                    (1.0 - 0.5 * a * r * r, a * r, -a)
                }
            }
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Segment {
    /// Pose to pose: [x, y, alpha] linearly in the path parameter.
    Line { from: [f64; 3], to: [f64; 3] },
    /// Angle phi = start + p sweep, alpha linear in p.
    Arc {
        centre: [f64; 2],
        radius_m: f64,
        start_rad: f64,
        sweep_rad: f64,
        alpha: [f64; 2],
    },
    /// centre + sum_k s_k sin(2 pi k p) + c_k (1 - cos(2 pi k p)).
    Fourier {
        centre: [f64; 3],
        sine: Vec<[f64; 3]>,
        cosine: Vec<[f64; 3]>,
    },
}

impl Segment {
    /// Pose and its first two derivatives with respect to the path parameter p.
    fn at(&self, p: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        match self {
            Segment::Line { from, to } => {
                let d = [to[0] - from[0], to[1] - from[1], to[2] - from[2]];
                (
                    [from[0] + p * d[0], from[1] + p * d[1], from[2] + p * d[2]],
                    d,
                    [0.0; 3],
                )
            }
            Segment::Arc {
                centre,
                radius_m: r,
                start_rad,
                sweep_rad: w,
                alpha,
            } => {
                let (s, c) = (start_rad + p * w).sin_cos();
                let da = alpha[1] - alpha[0];
                (
                    [centre[0] + r * c, centre[1] + r * s, alpha[0] + p * da],
                    [-r * w * s, r * w * c, da],
                    [-r * w * w * c, -r * w * w * s, 0.0],
                )
            }
            Segment::Fourier {
                centre,
                sine,
                cosine,
            } => {
                let (mut x, mut dx, mut ddx) = (*centre, [0.0; 3], [0.0; 3]);
                let zero = [0.0; 3];
                for k in 0..sine.len().max(cosine.len()) {
                    let w = std::f64::consts::TAU * (k + 1) as f64;
                    let (sn, cs) = (w * p).sin_cos();
                    let a = sine.get(k).unwrap_or(&zero);
                    let b = cosine.get(k).unwrap_or(&zero);
                    for j in 0..3 {
                        x[j] += a[j] * sn + b[j] * (1.0 - cs);
                        dx[j] += w * (a[j] * cs + b[j] * sn);
                        ddx[j] += w * w * (-a[j] * sn + b[j] * cs);
                    }
                }
                (x, dx, ddx)
            }
        }
    }
}

/// A timed task: segments each run rest-to-rest by the time law, with rests between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    pub name: String,
    pub duration_s: f64,
    pub time_law: TimeLaw,
    /// (start time, duration, segment); rests fill the gaps.
    segments: Vec<(f64, f64, Segment)>,
}

impl Task {
    pub fn from_file(f: &TaskFile) -> Task {
        let time_law = match f.time_law {
            TimeLawSpec::Quintic => TimeLaw::Quintic,
            TimeLawSpec::Cubic => TimeLaw::Cubic,
            TimeLawSpec::Trapezoidal => TimeLaw::Trapezoidal {
                accel_fraction: f.accel_fraction.unwrap_or(0.25),
            },
        };
        let segments = match &f.path {
            PathSpec::Line {
                from,
                to,
                alpha_rad,
            } => {
                let [a0, a1] = alpha_rad.ends();
                vec![(
                    0.0,
                    f.duration_s,
                    Segment::Line {
                        from: [from[0], from[1], a0],
                        to: [to[0], to[1], a1],
                    },
                )]
            }
            PathSpec::Arc {
                centre,
                radius_m,
                start_rad,
                sweep_rad,
                alpha_rad,
            } => vec![(
                0.0,
                f.duration_s,
                Segment::Arc {
                    centre: *centre,
                    radius_m: *radius_m,
                    start_rad: *start_rad,
                    sweep_rad: *sweep_rad,
                    alpha: alpha_rad.ends(),
                },
            )],
            PathSpec::Fourier {
                centre,
                sine,
                cosine,
            } => vec![(
                0.0,
                f.duration_s,
                Segment::Fourier {
                    centre: *centre,
                    sine: sine.clone(),
                    cosine: cosine.clone(),
                },
            )],
            PathSpec::Waypoints { poses, rest_s } => {
                let n = poses.len() - 1;
                let moving = f.duration_s - rest_s * (n as f64 - 1.0);
                // Time in proportion to each segment's length (alpha weighed by 0.06 m per rad).
                let len: Vec<f64> = poses
                    .windows(2)
                    .map(|w| {
                        let d = [
                            w[1][0] - w[0][0],
                            w[1][1] - w[0][1],
                            0.06 * (w[1][2] - w[0][2]),
                        ];
                        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                    })
                    .collect();
                let total: f64 = len.iter().sum();
                let mut t = 0.0;
                let mut segs = Vec::with_capacity(n);
                for (k, w) in poses.windows(2).enumerate() {
                    let dur = if total > 0.0 {
                        moving * len[k] / total
                    } else {
                        moving / n as f64
                    };
                    segs.push((
                        t,
                        dur,
                        Segment::Line {
                            from: w[0],
                            to: w[1],
                        },
                    ));
                    t += dur + rest_s;
                }
                segs
            }
        };
        Task {
            name: f.name.clone(),
            duration_s: f.duration_s,
            time_law,
            segments,
        }
    }

    /// Pose, velocity and acceleration at time t (clamped to the task).
    pub fn at(&self, t: f64) -> PoseRates {
        let t = t.clamp(0.0, self.duration_s);
        // The segment running at t, or the one that last ended (a rest).
        let (start, dur, seg) = self
            .segments
            .iter()
            .rev()
            .find(|(s, _, _)| *s <= t)
            .unwrap_or(&self.segments[0]);
        if *dur <= 0.0 {
            let (x, _, _) = seg.at(1.0);
            return PoseRates {
                x,
                ..PoseRates::default()
            };
        }
        let u = ((t - start) / dur).min(1.0);
        let moving = t - start <= *dur;
        let (s, sd, sdd) = self.time_law.eval(u);
        let (x, dx, ddx) = seg.at(s);
        if !moving {
            return PoseRates {
                x,
                ..PoseRates::default()
            };
        }
        let (s_dot, s_ddot) = (sd / dur, sdd / (dur * dur));
        let mut p = PoseRates {
            x,
            ..PoseRates::default()
        };
        for k in 0..3 {
            p.x_dot[k] = dx[k] * s_dot;
            p.x_ddot[k] = ddx[k] * s_dot * s_dot + dx[k] * s_ddot;
        }
        p
    }

    /// N samples at t_k = k T / (N - 1) (N >= 2).
    pub fn sample(&self, n: usize) -> TaskSamples {
        let n = n.max(2);
        let t_s: Vec<f64> = (0..n)
            .map(|k| k as f64 * self.duration_s / (n - 1) as f64)
            .collect();
        let points = t_s.iter().map(|&t| self.at(t)).collect();
        TaskSamples { t_s, points }
    }
}

/// One sample of a task.
pub type TaskPoint = PoseRates;

/// A task sampled once and reused by every evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSamples {
    pub t_s: Vec<f64>,
    pub points: Vec<PoseRates>,
}

impl TaskSamples {
    pub fn len(&self) -> usize {
        self.t_s.len()
    }
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
    pub fn duration_s(&self) -> f64 {
        self.t_s.last().copied().unwrap_or(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_laws_are_rest_to_rest_and_consistent() {
        for law in [
            TimeLaw::Quintic,
            TimeLaw::Cubic,
            TimeLaw::Trapezoidal {
                accel_fraction: 0.2,
            },
        ] {
            let (s0, v0, _) = law.eval(0.0);
            let (s1, v1, _) = law.eval(1.0);
            assert!(s0.abs() < 1e-12 && (s1 - 1.0).abs() < 1e-12, "{law:?}");
            assert!(v0.abs() < 1e-12 && v1.abs() < 1e-12, "{law:?}");
            // Derivatives against central differences away from the trapezoid's corners.
            for u in [0.1, 0.37, 0.5, 0.73, 0.9] {
                let e = 1e-6;
                let (_, v, a) = law.eval(u);
                let fd_v = (law.eval(u + e).0 - law.eval(u - e).0) / (2.0 * e);
                let fd_a = (law.eval(u + e).1 - law.eval(u - e).1) / (2.0 * e);
                assert!((v - fd_v).abs() < 1e-6, "{law:?} rate at {u}");
                assert!((a - fd_a).abs() < 1e-4, "{law:?} accel at {u}");
            }
        }
    }

    #[test]
    fn fourier_path_rates_match_central_differences_and_it_ends_where_it_starts() {
        let task = Task {
            name: "fourier".into(),
            duration_s: 3.0,
            time_law: TimeLaw::Quintic,
            segments: vec![(
                0.0,
                3.0,
                Segment::Fourier {
                    centre: [0.0, 0.03, 0.0],
                    sine: vec![[0.02, 0.01, 0.1], [0.0, -0.01, 0.05]],
                    cosine: vec![[0.01, 0.0, -0.05]],
                },
            )],
        };
        let (a, b) = (task.at(0.0), task.at(3.0));
        for k in 0..3 {
            assert!((a.x[k] - b.x[k]).abs() < 1e-12 && b.x_dot[k].abs() < 1e-12);
        }
        let e = 1e-6;
        for t in [0.3, 1.1, 2.4] {
            let p = task.at(t);
            let (a, b) = (task.at(t + e), task.at(t - e));
            for k in 0..3 {
                assert!((p.x_dot[k] - (a.x[k] - b.x[k]) / (2.0 * e)).abs() < 1e-6);
                assert!((p.x_ddot[k] - (a.x_dot[k] - b.x_dot[k]) / (2.0 * e)).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn arc_rates_match_central_differences() {
        let task = Task {
            name: "arc".into(),
            duration_s: 2.0,
            time_law: TimeLaw::Quintic,
            segments: vec![(
                0.0,
                2.0,
                Segment::Arc {
                    centre: [0.01, -0.02],
                    radius_m: 0.05,
                    start_rad: 0.3,
                    sweep_rad: 2.0,
                    alpha: [0.0, 0.2],
                },
            )],
        };
        let e = 1e-6;
        for t in [0.2, 0.9, 1.5] {
            let p = task.at(t);
            let (a, b) = (task.at(t + e), task.at(t - e));
            for k in 0..3 {
                assert!((p.x_dot[k] - (a.x[k] - b.x[k]) / (2.0 * e)).abs() < 1e-7);
                assert!((p.x_ddot[k] - (a.x_dot[k] - b.x_dot[k]) / (2.0 * e)).abs() < 1e-5);
            }
        }
    }
}

//! Schemes: how the unlocked prismatic axes stand or move during the task.

use super::spline::{KnotWeights, MAX_POINTS, natural_spline, spline_extrema};
use crate::model::{DeltaRates, TimeLaw, UnlockSet};
use std::fmt;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SchemeKind {
    /// Nothing moves: the 3RRR, or unlocked axes held at the locked delta.
    None,
    /// One constant delta per unlocked axis (eq. 26).
    Prepositioning,
    /// Quintic from delta0 to deltaf with zero rate and acceleration at both ends (eq. 27-31).
    Ongoing,
    /// A natural cubic spline through delta0, `via` interior points and deltaf, run by the
    /// quintic time law: zero end rates and accelerations, C2 in between. `via = 0` is `Ongoing`.
    OngoingSpline { via: usize },
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "scheme `{0}`: expected none, prepositioning, ongoing or ongoing-spline[:K] (K = 1..8 via-points, default 2)"
)]
pub struct SchemeParseError(pub String);

impl FromStr for SchemeKind {
    type Err = SchemeParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim().to_ascii_lowercase();
        match t.as_str() {
            "none" => Ok(SchemeKind::None),
            "prepositioning" | "prep" => Ok(SchemeKind::Prepositioning),
            "ongoing" => Ok(SchemeKind::Ongoing),
            "ongoing-spline" | "spline" => Ok(SchemeKind::OngoingSpline { via: 2 }),
            _ => {
                if let Some(k) = t
                    .strip_prefix("ongoing-spline:")
                    .or_else(|| t.strip_prefix("spline:"))
                {
                    let via: usize = k.parse().map_err(|_| SchemeParseError(s.to_string()))?;
                    if (1..=8).contains(&via) {
                        return Ok(SchemeKind::OngoingSpline { via });
                    }
                }
                Err(SchemeParseError(s.to_string()))
            }
        }
    }
}

impl fmt::Display for SchemeKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SchemeKind::None => write!(f, "none"),
            SchemeKind::Prepositioning => write!(f, "prepositioning"),
            SchemeKind::Ongoing => write!(f, "ongoing"),
            SchemeKind::OngoingSpline { via } => write!(f, "ongoing-spline:{via}"),
        }
    }
}

/// A scheme for a machine (its unlocked axes) and a task duration.
#[derive(Debug, Clone, PartialEq)]
pub struct Scheme {
    pub kind: SchemeKind,
    pub unlocked: UnlockSet,
    pub duration_s: f64,
    /// Where locked axes stand (and unlocked ones under `SchemeKind::None`).
    pub locked_delta_m: [f64; 3],
    pub stroke_m: [f64; 2],
}

impl Scheme {
    /// Number of decision variables: M, 2M, (K+2)M or 0.
    pub fn n_vars(&self) -> usize {
        let m = self.unlocked.len();
        match self.kind {
            SchemeKind::None => 0,
            SchemeKind::Prepositioning => m,
            SchemeKind::Ongoing => 2 * m,
            SchemeKind::OngoingSpline { via } => (via + 2) * m,
        }
    }

    /// Whether the unlocked axes move (then their torques count in the maximum).
    pub fn moves_prismatic(&self) -> bool {
        matches!(
            self.kind,
            SchemeKind::Ongoing | SchemeKind::OngoingSpline { .. }
        ) && !self.unlocked.is_empty()
    }

    /// Names of the decision variables in order: `delta1`, or `delta0_1`.. then `deltaf_1`..,
    /// or per via-point `delta1@1/3`.
    pub fn var_names(&self) -> Vec<String> {
        let chains: Vec<usize> = self.unlocked.chains().collect();
        match self.kind {
            SchemeKind::None => vec![],
            SchemeKind::Prepositioning => chains.iter().map(|c| format!("delta{c}")).collect(),
            SchemeKind::Ongoing => chains
                .iter()
                .map(|c| format!("delta0_{c}"))
                .chain(chains.iter().map(|c| format!("deltaf_{c}")))
                .collect(),
            SchemeKind::OngoingSpline { via } => (0..via + 2)
                .flat_map(|p| {
                    chains
                        .iter()
                        .map(move |c| format!("delta{c}@{p}/{}", via + 1))
                })
                .collect(),
        }
    }

    /// The delta of every chain (locked ones fixed) at time t for decision variables x.
    /// x is laid out as in `var_names`: points major, unlocked chains minor.
    #[inline]
    pub fn deltas(&self, x: &[f64], t_s: f64) -> DeltaRates {
        let mut d = DeltaRates {
            delta_m: self.locked_delta_m,
            ..DeltaRates::default()
        };
        let m = self.unlocked.len();
        match self.kind {
            SchemeKind::None => {}
            SchemeKind::Prepositioning => {
                for (k, c) in self.unlocked.chains().enumerate() {
                    d.delta_m[c - 1] = x[k];
                }
            }
            SchemeKind::Ongoing => {
                // 1/T does not change from sample to sample: inlined in a loop, it is hoisted.
                let inv_t = 1.0 / self.duration_s;
                let (s, sd, sdd) = TimeLaw::Quintic.eval(t_s * inv_t);
                let (sdot, sddot) = (sd * inv_t, sdd * (inv_t * inv_t));
                for (k, c) in self.unlocked.chains().enumerate() {
                    let (d0, df) = (x[k], x[m + k]);
                    d.delta_m[c - 1] = d0 + (df - d0) * s;
                    d.delta_dot[c - 1] = (df - d0) * sdot;
                    d.delta_ddot[c - 1] = (df - d0) * sddot;
                }
            }
            SchemeKind::OngoingSpline { via } => {
                let w = KnotWeights::new(via + 2, self.duration_s, t_s);
                return self.spline_deltas(x, &w);
            }
        }
        d
    }

    /// A spline's deltas at the time of `w` (its knots' weights there): the same bits as
    /// `deltas` at that time.
    #[inline(always)]
    pub(crate) fn spline_deltas(&self, x: &[f64], w: &KnotWeights) -> DeltaRates {
        let mut d = DeltaRates {
            delta_m: self.locked_delta_m,
            ..DeltaRates::default()
        };
        let m = self.unlocked.len();
        for (k, c) in self.unlocked.chains().enumerate() {
            let (y, dy, ddy) = w.apply(|p| x[p * m + k]);
            d.delta_m[c - 1] = y;
            d.delta_dot[c - 1] = dy;
            d.delta_ddot[c - 1] = ddy;
        }
        d
    }

    /// A spline's largest excursion beyond the stroke between any two instants, not only at
    /// the samples (negative when within; -inf for the other schemes): from its extrema
    /// between the knots and the knots themselves. A plan feasible on one sampling is then
    /// feasible on every other.
    pub fn spline_excursion_m(&self, x: &[f64]) -> f64 {
        let SchemeKind::OngoingSpline { via } = self.kind else {
            return f64::NEG_INFINITY;
        };
        let m = self.unlocked.len();
        let points = via + 2;
        if m == 0 || x.len() != points * m {
            return f64::NEG_INFINITY;
        }
        let [lo, hi] = self.stroke_m;
        let mut out = f64::NEG_INFINITY;
        let mut at = Vec::new();
        let mut y = [0.0; MAX_POINTS];
        for k in 0..m {
            for (q, yq) in y.iter_mut().enumerate().take(points) {
                *yq = x[q * m + k];
            }
            let y = &y[..points];
            at.clear();
            spline_extrema(y, &mut at);
            let values = y.iter().copied().chain(at.iter().map(|a| a.1));
            for v in values {
                out = out.max(lo - v).max(v - hi);
            }
        }
        out
    }

    /// `deltas` for one x with everything that does not change from sample to sample worked out
    /// once (for a whole trajectory): then only the time law is evaluated per sample.
    pub fn sampler<'a>(&'a self, x: &'a [f64]) -> DeltaSampler<'a> {
        let m = self.unlocked.len();
        let mut lo = [f64::NEG_INFINITY; 3];
        let mut hi = [f64::INFINITY; 3];
        for c in self.unlocked.chains() {
            [lo[c - 1], hi[c - 1]] = self.stroke_m;
        }
        let kind = match self.kind {
            SchemeKind::None | SchemeKind::Prepositioning => {
                SamplerKind::Fixed(self.deltas(x, 0.0))
            }
            SchemeKind::Ongoing if self.duration_s > 0.0 && self.duration_s.is_finite() => {
                let mut d0 = self.locked_delta_m;
                let mut span = [0.0; 3];
                for (k, c) in self.unlocked.chains().enumerate() {
                    d0[c - 1] = x[k];
                    span[c - 1] = x[m + k] - x[k];
                }
                SamplerKind::Ongoing {
                    inv_t: 1.0 / self.duration_s,
                    d0,
                    span,
                }
            }
            _ => SamplerKind::General,
        };
        DeltaSampler {
            scheme: self,
            x,
            kind,
            lo,
            hi,
        }
    }

    /// The decision variables `x` of `from` (same machine, a scheme this one contains) as this
    /// scheme's, giving the same motion of every axis: prepositioning's delta as ongoing's
    /// delta0 = deltaf, ongoing's line as a spline's via points on it (a natural cubic spline
    /// through collinear, equally spaced points is that line), a spline's values at this
    /// spline's knots (the same spline where the knots of `from` are a subset, K+1 a multiple
    /// of J+1: a natural spline is also the natural spline of its values at finer knots).
    /// None where this scheme cannot hold `from`'s motion.
    pub fn lift(&self, from: &Scheme, x: &[f64]) -> Option<Vec<f64>> {
        self.lift_or_insert(from, x, false)
    }

    /// As [`lift`](Self::lift), also where this spline's knots are not a superset of `from`'s
    /// (spline:K from spline:K-1, knot insertion): then this scheme's knots take `from`'s
    /// values there, a close motion but not the same one (a continuation's start, not a bound).
    pub fn insert_knots(&self, from: &Scheme, x: &[f64]) -> Option<Vec<f64>> {
        self.lift_or_insert(from, x, true)
    }

    fn lift_or_insert(&self, from: &Scheme, x: &[f64], approximate: bool) -> Option<Vec<f64>> {
        let m = self.unlocked.len();
        if from.unlocked != self.unlocked || x.len() != from.n_vars() {
            return None;
        }
        // Each chain's delta as a function of the path parameter s in [0, 1].
        let at = |k: usize, s: f64| -> f64 {
            match from.kind {
                SchemeKind::Prepositioning => x[k],
                SchemeKind::Ongoing => x[k] + (x[m + k] - x[k]) * s,
                SchemeKind::OngoingSpline { via } => {
                    let mut pts = [0.0; 10];
                    for (p, v) in pts.iter_mut().enumerate().take(via + 2) {
                        *v = x[p * m + k];
                    }
                    natural_spline(&pts[..via + 2], s).0
                }
                SchemeKind::None => f64::NAN,
            }
        };
        let exact = match (from.kind, self.kind) {
            (a, b) if a == b => true,
            (SchemeKind::Prepositioning, _) => true,
            (SchemeKind::Ongoing, SchemeKind::OngoingSpline { .. }) => true,
            (SchemeKind::OngoingSpline { via: j }, SchemeKind::OngoingSpline { via: k }) => {
                (k + 1) % (j + 1) == 0 || approximate
            }
            _ => false,
        };
        if !exact || m == 0 {
            return None;
        }
        let points = match self.kind {
            SchemeKind::None => return None,
            SchemeKind::Prepositioning => 1,
            SchemeKind::Ongoing => 2,
            SchemeKind::OngoingSpline { via } => via + 2,
        };
        let mut out = vec![0.0; points * m];
        // Clamped to the stroke: a knot value computed one rounding past its end would make
        // the warm start infeasible.
        let [lo, hi] = self.stroke_m;
        for p in 0..points {
            let s = if points == 1 {
                0.0
            } else {
                p as f64 / (points - 1) as f64
            };
            for k in 0..m {
                out[p * m + k] = at(k, s).clamp(lo, hi);
            }
        }
        Some(out)
    }

    /// The schemes this one contains (their every motion is one of its own), whose optima warm
    /// start it: prepositioning in ongoing, ongoing in every spline, spline:J in spline:K
    /// wherever J+1 divides K+1 (its knots are a subset: spline:1 in 3, 5, 7; spline:2 in 5, 8;
    /// spline:3 in 7), the richest first.
    pub fn contained(&self) -> Vec<SchemeKind> {
        match self.kind {
            SchemeKind::None | SchemeKind::Prepositioning => vec![],
            SchemeKind::Ongoing => vec![SchemeKind::Prepositioning],
            SchemeKind::OngoingSpline { via } => {
                let mut v = vec![SchemeKind::Ongoing];
                v.extend(
                    (1..via)
                        .rev()
                        .filter(|j| (via + 1) % (j + 1) == 0)
                        .map(|j| SchemeKind::OngoingSpline { via: j }),
                );
                v
            }
        }
    }

    /// The schemes whose optima start this one besides those it contains: spline:K-1 for
    /// spline:K where K is not 2K'+1 of it (its knots inserted, `insert_knots`): a continuation
    /// on K, so each K starts from the one below it.
    pub fn continued_from(&self) -> Option<SchemeKind> {
        match self.kind {
            SchemeKind::OngoingSpline { via } if via >= 2 => {
                let below = SchemeKind::OngoingSpline { via: via - 1 };
                (!self.contained().contains(&below)).then_some(below)
            }
            _ => None,
        }
    }

    /// An initial guess: every variable at `delta`.
    pub fn constant(&self, delta: f64) -> Vec<f64> {
        vec![delta; self.n_vars()]
    }
}

/// `Scheme::deltas` for one x, prepared for a whole trajectory (`Scheme::sampler`).
#[derive(Debug, Clone, Copy)]
pub struct DeltaSampler<'a> {
    scheme: &'a Scheme,
    x: &'a [f64],
    kind: SamplerKind,
    /// The stroke of the unlocked axes; -inf/+inf for the locked ones.
    lo: [f64; 3],
    hi: [f64; 3],
}

#[derive(Debug, Clone, Copy)]
pub enum SamplerKind {
    /// Nothing depends on t (none, prepositioning).
    Fixed(DeltaRates),
    /// delta = d0 + span s(t/T), locked axes with span 0.
    Ongoing {
        inv_t: f64,
        d0: [f64; 3],
        span: [f64; 3],
    },
    /// Through `Scheme::deltas`.
    General,
}

impl DeltaSampler<'_> {
    pub fn kind(&self) -> &SamplerKind {
        &self.kind
    }

    /// The same as `Scheme::deltas(x, t_s)`.
    #[inline(always)]
    pub fn at(&self, t_s: f64) -> DeltaRates {
        match self.kind {
            SamplerKind::Fixed(d) => d,
            SamplerKind::Ongoing { inv_t, d0, span } => ongoing_deltas(inv_t, &d0, &span, t_s),
            SamplerKind::General => self.scheme.deltas(self.x, t_s),
        }
    }

    /// The largest excursion of d's unlocked axes beyond the stroke (negative when within).
    #[inline(always)]
    pub fn stroke_violation(&self, d: &DeltaRates) -> f64 {
        let mut out = f64::NEG_INFINITY;
        for ((&v, &lo), &hi) in d.delta_m.iter().zip(&self.lo).zip(&self.hi) {
            out = out.max(lo - v).max(v - hi);
        }
        out
    }
}

/// The ongoing scheme's deltas at t_s: delta = d0 + span s(t/T) with the quintic s (eq. 27-31),
/// the same operations in the same order as `Scheme::deltas`.
#[inline(always)]
pub fn ongoing_deltas(inv_t: f64, d0: &[f64; 3], span: &[f64; 3], t_s: f64) -> DeltaRates {
    let (s, sd, sdd) = TimeLaw::Quintic.eval(t_s * inv_t);
    let (sdot, sddot) = (sd * inv_t, sdd * (inv_t * inv_t));
    DeltaRates {
        delta_m: std::array::from_fn(|i| d0[i] + span[i] * s),
        delta_dot: std::array::from_fn(|i| span[i] * sdot),
        delta_ddot: std::array::from_fn(|i| span[i] * sddot),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scheme(kind: SchemeKind, chains: &[u8]) -> Scheme {
        Scheme {
            kind,
            unlocked: UnlockSet::from_chains(chains).unwrap(),
            duration_s: 1.0,
            locked_delta_m: [0.0; 3],
            stroke_m: [-0.3, 0.3],
        }
    }

    #[test]
    fn ongoing_is_quintic_with_rest_ends() {
        let s = scheme(SchemeKind::Ongoing, &[1, 3]);
        assert_eq!(s.n_vars(), 4);
        assert_eq!(
            s.var_names(),
            ["delta0_1", "delta0_3", "deltaf_1", "deltaf_3"]
        );
        let x = [0.1, -0.2, -0.1, 0.05];
        let d0 = s.deltas(&x, 0.0);
        let d1 = s.deltas(&x, 1.0);
        assert_eq!(d0.delta_m, [0.1, 0.0, -0.2]);
        assert!((d1.delta_m[0] + 0.1).abs() < 1e-12 && (d1.delta_m[2] - 0.05).abs() < 1e-12);
        assert!(
            d0.delta_dot
                .iter()
                .chain(d1.delta_ddot.iter())
                .all(|v| v.abs() < 1e-12)
        );
    }

    #[test]
    fn spline_passes_through_its_points_with_rest_ends_and_consistent_rates() {
        let s = scheme(SchemeKind::OngoingSpline { via: 2 }, &[2]);
        let x = [0.0, 0.1, -0.05, 0.02];
        // Via-points at s = 1/3, 2/3: quintic s(u) = 1/3 at some u; check ends and smoothness.
        let a = s.deltas(&x, 0.0);
        let b = s.deltas(&x, 1.0);
        assert!((a.delta_m[1] - 0.0).abs() < 1e-12 && (b.delta_m[1] - 0.02).abs() < 1e-12);
        assert!(a.delta_dot[1].abs() < 1e-12 && b.delta_ddot[1].abs() < 1e-9);
        let (v1, _, _) = natural_spline(&x, 1.0 / 3.0);
        let (v2, _, _) = natural_spline(&x, 2.0 / 3.0);
        assert!((v1 - 0.1).abs() < 1e-12 && (v2 + 0.05).abs() < 1e-12);
        let e = 1e-6;
        for t in [0.2, 0.5, 0.8] {
            let d = s.deltas(&x, t);
            let fd = (s.deltas(&x, t + e).delta_m[1] - s.deltas(&x, t - e).delta_m[1]) / (2.0 * e);
            let fdd =
                (s.deltas(&x, t + e).delta_dot[1] - s.deltas(&x, t - e).delta_dot[1]) / (2.0 * e);
            assert!((d.delta_dot[1] - fd).abs() < 1e-7, "rate at {t}");
            assert!((d.delta_ddot[1] - fdd).abs() < 1e-5, "acceleration at {t}");
        }
    }

    /// A spline whose knots are all within the stroke can pass beyond it between them: the
    /// excursion is the spline's, from its extrema, and a sampling of it never reads more.
    #[test]
    fn a_spline_passing_beyond_the_stroke_between_its_knots_is_beyond_it() {
        let s = scheme(SchemeKind::OngoingSpline { via: 2 }, &[1, 2]);
        // Chain 1 rises to its stroke end at two knots and rings past it between them; chain
        // 2 stays well within.
        let x = [0.0, 0.0, 0.3, 0.05, 0.3, 0.05, 0.0, 0.0];
        let excursion = s.spline_excursion_m(&x);
        let mut sampled = f64::NEG_INFINITY;
        for k in 0..=10_000 {
            let v = s.deltas(&x, f64::from(k) / 10_000.0).delta_m[0];
            sampled = sampled.max(v - 0.3);
        }
        assert!(excursion > 0.01, "{excursion}");
        assert!(
            sampled <= excursion + 1e-12 && sampled > excursion - 1e-6,
            "{sampled}"
        );
        // Within the stroke everywhere (the line of an ongoing motion), and not a spline.
        assert!(s.spline_excursion_m(&[0.0, 0.0, 0.1, 0.0, 0.2, 0.0, 0.29, 0.0]) < 0.0);
        let ongoing = scheme(SchemeKind::Ongoing, &[1]);
        assert_eq!(ongoing.spline_excursion_m(&[0.0, 0.4]), f64::NEG_INFINITY);
    }

    #[test]
    fn sampler_gives_the_same_deltas_and_stroke_excursion() {
        let cases: [(SchemeKind, &[u8], &[f64]); 5] = [
            (SchemeKind::None, &[1, 2, 3], &[]),
            (SchemeKind::Prepositioning, &[2], &[0.12]),
            (SchemeKind::Ongoing, &[1, 3], &[0.1, -0.2, -0.1, 0.35]),
            (
                SchemeKind::Ongoing,
                &[1, 2, 3],
                &[0.1, 0.0, -0.2, -0.1, 0.2, 0.05],
            ),
            (
                SchemeKind::OngoingSpline { via: 1 },
                &[3],
                &[0.0, 0.1, -0.05],
            ),
        ];
        for (kind, chains, x) in cases {
            let mut s = scheme(kind, chains);
            s.locked_delta_m = [0.01, -0.02, 0.03];
            s.duration_s = 1.7;
            let sampler = s.sampler(x);
            for k in 0..=20 {
                let t = 1.7 * f64::from(k) / 20.0;
                let (d, e) = (sampler.at(t), s.deltas(x, t));
                assert_eq!(d.delta_m, e.delta_m, "{kind} at {t}");
                for i in 0..3 {
                    assert!(
                        (d.delta_dot[i] - e.delta_dot[i]).abs() < 1e-15,
                        "{kind} at {t}"
                    );
                    assert!(
                        (d.delta_ddot[i] - e.delta_ddot[i]).abs() < 1e-15,
                        "{kind} at {t}"
                    );
                }
                let mut excursion = f64::NEG_INFINITY;
                for c in s.unlocked.chains() {
                    let v = e.delta_m[c - 1];
                    excursion = excursion.max(s.stroke_m[0] - v).max(v - s.stroke_m[1]);
                }
                assert_eq!(sampler.stroke_violation(&d), excursion, "{kind} at {t}");
            }
        }
    }

    /// A lifted optimum moves every axis as it did: the contained scheme's deltas, rates and
    /// accelerations at every time, to rounding.
    #[test]
    fn a_lifted_point_moves_the_axes_as_the_scheme_it_came_from() {
        let x_prep = [0.12, -0.05];
        let x_ongoing = [0.1, -0.2, -0.1, 0.05];
        let x_spline1 = vec![0.0, 0.02, 0.1, -0.03, -0.05, 0.04];
        let cases: Vec<(SchemeKind, Vec<f64>, SchemeKind)> = vec![
            (
                SchemeKind::Ongoing,
                x_ongoing.to_vec(),
                SchemeKind::OngoingSpline { via: 1 },
            ),
            (
                SchemeKind::Ongoing,
                x_ongoing.to_vec(),
                SchemeKind::OngoingSpline { via: 8 },
            ),
            (
                SchemeKind::OngoingSpline { via: 1 },
                x_spline1.clone(),
                SchemeKind::OngoingSpline { via: 3 },
            ),
            (
                SchemeKind::OngoingSpline { via: 1 },
                x_spline1.clone(),
                SchemeKind::OngoingSpline { via: 7 },
            ),
            (
                SchemeKind::OngoingSpline { via: 2 },
                vec![0.0, 0.02, 0.1, -0.03, -0.05, 0.04, 0.01, 0.07],
                SchemeKind::OngoingSpline { via: 8 },
            ),
            (
                SchemeKind::Prepositioning,
                x_prep.to_vec(),
                SchemeKind::Ongoing,
            ),
        ];
        for (from_kind, x, to_kind) in cases {
            let (from, to) = (scheme(from_kind, &[1, 3]), scheme(to_kind, &[1, 3]));
            let y = to
                .lift(&from, &x)
                .unwrap_or_else(|| panic!("{from_kind} in {to_kind}"));
            assert_eq!(y.len(), to.n_vars());
            for k in 0..=40 {
                let t = f64::from(k) / 40.0;
                let (a, b) = (from.deltas(&x, t), to.deltas(&y, t));
                for i in 0..3 {
                    let ok = (a.delta_m[i] - b.delta_m[i]).abs() < 1e-12
                        && (a.delta_dot[i] - b.delta_dot[i]).abs() < 1e-9
                        && (a.delta_ddot[i] - b.delta_ddot[i]).abs() < 1e-7;
                    assert!(
                        ok,
                        "{from_kind} in {to_kind} at t {t}, chain {}: {a:?} {b:?}",
                        i + 1
                    );
                }
            }
        }
        // Not contained: spline:2 in spline:3 (1/3 is not a knot of spline:3).
        let (a, b) = (
            scheme(SchemeKind::OngoingSpline { via: 2 }, &[1]),
            scheme(SchemeKind::OngoingSpline { via: 3 }, &[1]),
        );
        assert_eq!(b.lift(&a, &[0.0, 0.1, 0.0, 0.1]), None);
        assert_eq!(
            scheme(SchemeKind::OngoingSpline { via: 7 }, &[1]).contained(),
            [
                SchemeKind::Ongoing,
                SchemeKind::OngoingSpline { via: 3 },
                SchemeKind::OngoingSpline { via: 1 }
            ]
        );
        assert_eq!(
            scheme(SchemeKind::OngoingSpline { via: 8 }, &[1]).contained(),
            [SchemeKind::Ongoing, SchemeKind::OngoingSpline { via: 2 }]
        );
    }

    #[test]
    fn parses_scheme_names() {
        assert_eq!(
            "ongoing".parse::<SchemeKind>().unwrap(),
            SchemeKind::Ongoing
        );
        assert_eq!(
            "ongoing-spline:3".parse::<SchemeKind>().unwrap(),
            SchemeKind::OngoingSpline { via: 3 }
        );
        assert!("sideways".parse::<SchemeKind>().is_err());
    }
}

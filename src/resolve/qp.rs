//! A small dense convex quadratic program for the gradient method's second-order step
//! (`gradient.rs`): minimise sum_g t_g + 1/2 d'Bd subject to rows g_i.d - t_{group(i)} <= r_i
//! (a row of no group bounds d alone, with r_i >= 0) and l <= d <= u (l <= 0 <= u), B
//! positive definite. The primal active-set method (Nocedal and Wright, Algorithm 16.3) from
//! d = 0 (or the last program's bounds) with each t_g on its binding row: every iteration
//! solves the equality problem of the working set in the range space of B (with H = B^-1 and
//! the Cholesky factor of C H C', a row added to it per constraint added, Givens rotations per
//! one dropped) and steps to the first blocking constraint, or drops the constraint of the most
//! negative multiplier. Each group keeps a row in the working set (their multipliers sum to
//! one), so every equality problem is bounded; a constraint dependent on the working set to
//! rounding (neighbouring samples) never joins it.

/// One constraint row: g.d - t_group <= r (no t where `group` is None).
pub(crate) struct Row<'a> {
    pub g: &'a [f64],
    pub group: Option<usize>,
    pub r: f64,
}

/// The minimiser and its multipliers.
#[derive(Debug, Clone)]
pub(crate) struct Solution {
    pub d: Vec<f64>,
    /// Each row's multiplier (zero off the working set).
    pub lambda: Vec<f64>,
    /// The model's value at d, sum over the groups of their largest row, plus 1/2 d'Bd: at
    /// most 0, the value at d = 0 where every group has a row of r = 0.
    pub objective: f64,
    /// Each variable at its upper bound (1), its lower (-1) or neither (0): a warm start for
    /// the next program.
    pub bounds: Vec<i8>,
}

/// A constraint of the working set besides each group's reference row.
#[derive(Clone, Copy, PartialEq)]
enum Member {
    Row(usize),
    /// A variable at its upper bound (true) or lower.
    Bound(usize, bool),
    /// l = u: never leaves.
    Fixed(usize),
}

/// The working set in the range space of B: each group's t is its reference row's value,
/// so the other rows of the group constrain d by their difference from it; with H = B^-1,
/// the equality problem's multipliers solve (C H C') mu = -C (d + H c0).
struct Working<'a> {
    rows: &'a [Row<'a>],
    h: &'a [f64],
    n: usize,
    refs: Vec<usize>,
    members: Vec<Member>,
    /// Each member's constraint vector c, and H c.
    c: Vec<Vec<f64>>,
    hc: Vec<Vec<f64>>,
    /// The Cholesky factor of C H C', by rows.
    l: Vec<Vec<f64>>,
    /// H times the sum of the reference rows.
    h_c0: Vec<f64>,
    /// H g of each row, worked out where first needed.
    hg: Vec<Option<Vec<f64>>>,
}

impl Working<'_> {
    fn vector(&self, member: Member) -> Vec<f64> {
        let mut c = vec![0.0; self.n];
        match member {
            Member::Row(i) => {
                let row = &self.rows[i];
                c.copy_from_slice(row.g);
                if let Some(g) = row.group {
                    for (cj, rj) in c.iter_mut().zip(self.rows[self.refs[g]].g) {
                        *cj -= rj;
                    }
                }
            }
            Member::Bound(j, _) | Member::Fixed(j) => c[j] = 1.0,
        }
        c
    }

    fn times_h(&self, c: &[f64]) -> Vec<f64> {
        let n = self.n;
        (0..n)
            .map(|i| {
                self.h[i * n..(i + 1) * n]
                    .iter()
                    .zip(c)
                    .map(|(a, b)| a * b)
                    .sum()
            })
            .collect()
    }

    /// Everything from the members and references anew (a member now dependent on those
    /// before it leaves).
    fn rebuild(&mut self) {
        let n = self.n;
        let mut h_c0 = vec![0.0; n];
        for r in self.refs.clone() {
            for (a, b) in h_c0.iter_mut().zip(self.h_row(r)) {
                *a += b;
            }
        }
        self.h_c0 = h_c0;
        let members = std::mem::take(&mut self.members);
        self.c.clear();
        self.hc.clear();
        self.l.clear();
        for member in members {
            self.push(member);
        }
    }

    /// Adds `member` to the working set unless it is dependent on the members (to rounding):
    /// the new row of the Cholesky factor of C H C' is L y = C H c and sqrt(c'Hc - y'y).
    fn push(&mut self, member: Member) -> bool {
        let c = self.vector(member);
        let hc = match member {
            // H e_j: H's row j (H is symmetric).
            Member::Bound(j, _) | Member::Fixed(j) => self.h[j * self.n..(j + 1) * self.n].to_vec(),
            Member::Row(i) => {
                let mut hc = self.h_row(i).clone();
                if let Some(g) = self.rows[i].group {
                    let r = self.refs[g];
                    for (a, b) in hc.iter_mut().zip(self.h_row(r)) {
                        *a -= b;
                    }
                }
                hc
            }
        };
        self.push_with(member, c, hc)
    }

    fn h_row(&mut self, i: usize) -> &Vec<f64> {
        if self.hg[i].is_none() {
            self.hg[i] = Some(self.times_h(self.rows[i].g));
        }
        self.hg[i].as_ref().expect("just set")
    }

    fn push_with(&mut self, member: Member, c: Vec<f64>, hc: Vec<f64>) -> bool {
        let diag: f64 = c.iter().zip(&hc).map(|(a, b)| a * b).sum();
        let mut y: Vec<f64> = self
            .c
            .iter()
            .map(|ci| ci.iter().zip(&hc).map(|(a, b)| a * b).sum())
            .collect();
        forward(&self.l, &mut y);
        let s = diag - y.iter().map(|v| v * v).sum::<f64>();
        if s.is_nan() || s <= 1e-10 * diag {
            return false;
        }
        y.push(s.sqrt());
        self.l.push(y);
        self.members.push(member);
        self.c.push(c);
        self.hc.push(hc);
        true
    }

    /// Takes member `idx` out: its row leaves the Cholesky factor, and Givens rotations of
    /// the columns after it restore the triangle (L Q (L Q)' = L L').
    fn remove(&mut self, idx: usize) {
        self.members.remove(idx);
        self.c.remove(idx);
        self.hc.remove(idx);
        self.l.remove(idx);
        let k = self.l.len();
        for j in idx..k {
            let (a, b) = (self.l[j][j], self.l[j][j + 1]);
            let r = a.hypot(b);
            let (c, s) = if r > 0.0 { (a / r, b / r) } else { (1.0, 0.0) };
            for row in &mut self.l[j..] {
                let (x, y) = (row[j], row[j + 1]);
                row[j] = c * x + s * y;
                row[j + 1] = -s * x + c * y;
            }
            self.l[j].truncate(j + 1);
        }
    }

    /// Which rows are in the working set.
    fn mark_rows(&self, in_w: &mut [bool]) {
        in_w.fill(false);
        for &r in &self.refs {
            in_w[r] = true;
        }
        for m in &self.members {
            if let Member::Row(i) = *m {
                in_w[i] = true;
            }
        }
    }

    /// The step to the working set's minimiser from d, and the members' multipliers.
    fn step(&self, d: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let q: Vec<f64> = d.iter().zip(&self.h_c0).map(|(a, b)| a + b).collect();
        let mut mu: Vec<f64> = self
            .c
            .iter()
            .map(|c| -c.iter().zip(&q).map(|(a, b)| a * b).sum::<f64>())
            .collect();
        forward(&self.l, &mut mu);
        backward(&self.l, &mut mu);
        let mut p: Vec<f64> = q.iter().map(|v| -v).collect();
        for (hc, &mu) in self.hc.iter().zip(&mu) {
            for (pj, h) in p.iter_mut().zip(hc) {
                *pj -= mu * h;
            }
        }
        // A variable at its bound stays there exactly (not to rounding: a row on it alone would
        // block the step by its rounding).
        for member in &self.members {
            if let Member::Bound(j, _) | Member::Fixed(j) = *member {
                p[j] = 0.0;
            }
        }
        (p, mu)
    }
}

/// y of L y = v (L lower triangular, by rows), in place.
fn forward(l: &[Vec<f64>], v: &mut [f64]) {
    for i in 0..l.len() {
        let s: f64 = l[i][..i].iter().zip(&v[..i]).map(|(a, b)| a * b).sum();
        v[i] = (v[i] - s) / l[i][i];
    }
}

/// x of L' x = v, in place.
fn backward(l: &[Vec<f64>], v: &mut [f64]) {
    for i in (0..l.len()).rev() {
        let s: f64 = (i + 1..l.len()).map(|k| l[k][i] * v[k]).sum();
        v[i] = (v[i] - s) / l[i][i];
    }
}

/// The minimiser, or None where a group has no row or the iterations run out (the caller falls back to the linear step). `b` and its inverse
/// `h` are n x n, row-major; `warm` the bounds to start from (see [`Solution::bounds`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn minimise(
    b: &[f64],
    h: &[f64],
    groups: usize,
    rows: &[Row],
    l: &[f64],
    u: &[f64],
    max_iterations: usize,
    warm: &[i8],
) -> Option<Solution> {
    let n = l.len();
    let dot = |g: &[f64], d: &[f64]| g.iter().zip(d).map(|(a, b)| a * b).sum::<f64>();
    let fixed = |j: usize| l[j] >= u[j];
    // The start: the warm bounds at their values where every stroke row allows it, else 0.
    let mut start: Vec<Member> = (0..n)
        .filter_map(|j| {
            if fixed(j) {
                Some(Member::Fixed(j))
            } else {
                match warm.get(j) {
                    Some(1) => Some(Member::Bound(j, true)),
                    Some(-1) => Some(Member::Bound(j, false)),
                    _ => None,
                }
            }
        })
        .collect();
    let at = |members: &[Member]| {
        let mut d = vec![0.0; n];
        for m in members {
            match *m {
                Member::Bound(j, true) => d[j] = u[j],
                Member::Bound(j, false) => d[j] = l[j],
                Member::Fixed(j) => d[j] = u[j],
                Member::Row(_) => {}
            }
        }
        d
    };
    let mut d = at(&start);
    if rows.iter().any(|r| r.group.is_none() && dot(r.g, &d) > r.r) {
        start.retain(|m| matches!(m, Member::Fixed(_)));
        d = at(&start);
    }
    // Each group's reference: its binding row at the start.
    let mut refs = Vec::with_capacity(groups);
    for g in 0..groups {
        let (i, _) = rows
            .iter()
            .enumerate()
            .filter(|(_, r)| r.group == Some(g))
            .map(|(i, r)| (i, dot(r.g, &d) - r.r))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        refs.push(i);
    }
    let mut w = Working {
        rows,
        h,
        n,
        refs,
        members: start,
        c: Vec::new(),
        hc: Vec::new(),
        l: Vec::new(),
        h_c0: Vec::new(),
        hg: vec![None; rows.len()],
    };
    w.rebuild();
    let span = (0..n).map(|j| u[j] - l[j]).fold(0.0, f64::max);
    let mut ignored = vec![false; rows.len()];
    let mut ignored_bound = vec![false; n];
    // A lower bound on each row's slack (exact where last worked out, less the most each step
    // since could take off): a row whose bound exceeds the step's reach cannot block it, and
    // its g.d and g.p are not worked out.
    let norm: Vec<f64> = rows.iter().map(|r| dot(r.g, r.g).sqrt()).collect();
    let mut slack_lb = vec![0.0_f64; rows.len()];
    let mut change = vec![0.0_f64; rows.len()];
    let mut in_w = vec![false; rows.len()];
    let mut at_bound = vec![false; n];
    let mut at_minimiser = false;
    for _ in 0..max_iterations {
        let (p, mu) = w.step(&d);
        w.mark_rows(&mut in_w);
        at_bound.fill(false);
        for m in &w.members {
            if let Member::Bound(j, _) = *m {
                at_bound[j] = true;
            }
        }
        let p_max = p.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        // After a full step the point is the working set's minimiser (in exact arithmetic the
        // next step is zero; an ill-conditioned system would walk on by rounding).
        if at_minimiser || p_max <= 1e-9 * span {
            at_minimiser = false;
            // The multipliers: a member row's is its mu, a reference row's one less the
            // others' of its group, a bound's its mu (upper) or -mu (lower), per unit of the
            // gradient's scale.
            let mut grad_scale = 1.0_f64;
            for r in &w.refs {
                grad_scale = rows[*r].g.iter().fold(grad_scale, |a, v| a.max(v.abs()));
            }
            let mut ref_lambda = vec![1.0; groups];
            for (member, &m) in w.members.iter().zip(&mu) {
                if let Member::Row(i) = member
                    && let Some(g) = rows[*i].group
                {
                    ref_lambda[g] -= m;
                }
            }
            // The most negative: (value, member index, or a group's reference).
            let mut worst: Option<(f64, Result<usize, usize>)> = None;
            let mut consider = |v: f64, what: Result<usize, usize>| {
                if v < -1e-12 && worst.is_none_or(|w| v < w.0) {
                    worst = Some((v, what));
                }
            };
            for (g, &v) in ref_lambda.iter().enumerate() {
                consider(v, Err(g));
            }
            for (idx, (member, &m)) in w.members.iter().zip(&mu).enumerate() {
                match member {
                    Member::Row(_) => consider(m, Ok(idx)),
                    Member::Bound(_, true) => consider(m / grad_scale, Ok(idx)),
                    Member::Bound(_, false) => consider(-m / grad_scale, Ok(idx)),
                    Member::Fixed(_) => {}
                }
            }
            match worst {
                None => {
                    let mut lambda = vec![0.0; rows.len()];
                    for (g, &r) in w.refs.iter().enumerate() {
                        lambda[r] = ref_lambda[g];
                    }
                    let mut bounds = vec![0i8; n];
                    for (member, &m) in w.members.iter().zip(&mu) {
                        match *member {
                            Member::Row(i) => lambda[i] = m,
                            Member::Bound(j, up) => bounds[j] = if up { 1 } else { -1 },
                            Member::Fixed(_) => {}
                        }
                    }
                    // The model's value at d over every row (an ignored one can bind).
                    let mut top = vec![f64::NEG_INFINITY; groups];
                    for row in rows {
                        if let Some(g) = row.group {
                            top[g] = top[g].max(dot(row.g, &d) - row.r);
                        }
                    }
                    let bd: Vec<f64> = (0..n).map(|i| dot(&b[i * n..(i + 1) * n], &d)).collect();
                    return Some(Solution {
                        objective: top.iter().sum::<f64>() + 0.5 * dot(&d, &bd),
                        d,
                        lambda,
                        bounds,
                    });
                }
                Some((_, Ok(idx))) => w.remove(idx),
                Some((_, Err(g))) => {
                    // The reference leaves: the group's member row of the largest multiplier
                    // takes its place (one has a positive one, for theirs sum to over one).
                    let (idx, _) = w
                        .members
                        .iter()
                        .zip(&mu)
                        .enumerate()
                        .filter(
                            |(_, (m, _))| matches!(m, Member::Row(i) if rows[*i].group == Some(g)),
                        )
                        .max_by(|a, b| a.1.1.total_cmp(b.1.1))?;
                    let Member::Row(i) = w.members[idx] else {
                        return None;
                    };
                    w.members.remove(idx);
                    w.refs[g] = i;
                    w.rebuild();
                }
            }
            continue;
        }
        // The longest step to 1 that keeps every constraint off the working set.
        let mut alpha = 1.0;
        let mut blocking: Option<Member> = None;
        let t: Vec<f64> = w
            .refs
            .iter()
            .map(|&r| dot(rows[r].g, &d) - rows[r].r)
            .collect();
        let p_t: Vec<f64> = w.refs.iter().map(|&r| dot(rows[r].g, &p)).collect();
        let p_norm = dot(&p, &p).sqrt();
        for (i, row) in rows.iter().enumerate() {
            if ignored[i] || in_w[i] {
                slack_lb[i] = 0.0;
                change[i] = 0.0;
                continue;
            }
            let reach = norm[i] * p_norm + row.group.map_or(0.0, |g| p_t[g].abs());
            if slack_lb[i] > reach {
                // The most the step takes off (negative: a bound, not the change).
                change[i] = -reach;
                continue;
            }
            // g.p, g.d and the largest term of g.p in one pass over g.
            let (mut ap, mut value, mut size_of) = (0.0, 0.0, 0.0_f64);
            for ((g, pj), dj) in row.g.iter().zip(&p).zip(&d) {
                let gp = g * pj;
                ap += gp;
                value += g * dj;
                size_of = size_of.max(gp.abs());
            }
            if let Some(g) = row.group {
                ap -= p_t[g];
                value -= t[g];
            }
            slack_lb[i] = (row.r - value).max(0.0);
            change[i] = -ap;
            // A row the step only grazes (rounding, or one parallel to the working set's)
            // does not block (`size_of`).
            if ap > 1e-12 * size_of {
                let a = (row.r - value).max(0.0) / ap;
                if a < alpha {
                    alpha = a;
                    blocking = Some(Member::Row(i));
                }
            }
        }
        for j in 0..n {
            if fixed(j) || ignored_bound[j] || at_bound[j] {
                continue;
            }
            let a = if p[j] > 0.0 {
                (u[j] - d[j]).max(0.0) / p[j]
            } else if p[j] < 0.0 {
                (l[j] - d[j]).min(0.0) / p[j]
            } else {
                continue;
            };
            if a < alpha {
                alpha = a;
                blocking = Some(Member::Bound(j, p[j] > 0.0));
            }
        }
        for (dj, pj) in d.iter_mut().zip(&p) {
            *dj += alpha * pj;
        }
        for (lb, c) in slack_lb.iter_mut().zip(&change) {
            *lb = (*lb + alpha * c).max(0.0);
        }
        at_minimiser = blocking.is_none();
        if let Some(member) = blocking {
            if let Member::Bound(j, up) = member {
                // Land on the bound exactly.
                let v = if up { u[j] } else { l[j] };
                let moved = (v - d[j]).abs();
                d[j] = v;
                let t_moved = w
                    .refs
                    .iter()
                    .map(|&r| rows[r].g[j].abs())
                    .fold(0.0, f64::max)
                    * moved;
                for (lb, row) in slack_lb.iter_mut().zip(rows) {
                    *lb = (*lb - row.g[j].abs() * moved - t_moved).max(0.0);
                }
            }
            // A blocking constraint dependent on the working set blocks by rounding alone.
            if !w.push(member) {
                match member {
                    Member::Row(i) => ignored[i] = true,
                    Member::Bound(j, _) | Member::Fixed(j) => ignored_bound[j] = true,
                }
            }
        }
    }
    None
}

/// The inverse of the symmetric positive definite n x n matrix `a` (row-major), by its
/// Cholesky factor; None where a pivot is not positive.
pub(crate) fn inverse(a: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let s: f64 = (0..j).map(|k| l[i * n + k] * l[j * n + k]).sum();
            if i == j {
                let v = a[i * n + i] - s;
                if v.is_nan() || v <= 0.0 {
                    return None;
                }
                l[i * n + i] = v.sqrt();
            } else {
                l[i * n + j] = (a[i * n + j] - s) / l[j * n + j];
            }
        }
    }
    let rows: Vec<Vec<f64>> = (0..n).map(|i| l[i * n..i * n + i + 1].to_vec()).collect();
    let mut h = vec![0.0; n * n];
    for j in 0..n {
        let mut e = vec![0.0; n];
        e[j] = 1.0;
        forward(&rows, &mut e);
        backward(&rows, &mut e);
        for i in 0..n {
            h[i * n + j] = e[i];
        }
    }
    Some(h)
}

/// The quasi-Newton model of the Lagrangian's curvature: damped BFGS (Powell), so it stays
/// positive definite.
#[derive(Clone)]
pub(crate) struct Curvature {
    n: usize,
    hess: Vec<f64>,
    /// The model the program takes: `hess` with its smallest eigenvalues lifted (damped BFGS
    /// can leave it nearly singular, cond 4e11 measured, and its inverse inexact), and the
    /// model's inverse.
    pub(crate) model: Vec<f64>,
    pub(crate) inv: Vec<f64>,
    /// No update yet: the first one rescales the starting identity (y'y / s'y).
    fresh: bool,
}

impl Curvature {
    pub(crate) fn new(n: usize, sigma: f64) -> Self {
        let mut c = Curvature {
            n,
            hess: vec![0.0; n * n],
            model: vec![0.0; n * n],
            inv: vec![0.0; n * n],
            fresh: true,
        };
        c.identity(sigma);
        c
    }

    fn identity(&mut self, sigma: f64) {
        let n = self.n;
        self.hess.fill(0.0);
        for i in 0..n {
            self.hess[i * n + i] = sigma;
        }
        self.refresh();
    }

    /// The model and its inverse from `hess`: a floor of 1e-6 of the largest diagonal entry
    /// added to the diagonal (and more where the factorisation still fails).
    fn refresh(&mut self) {
        let n = self.n;
        let top = (0..n).map(|i| self.hess[i * n + i]).fold(0.0_f64, f64::max);
        let mut floor = 1e-6 * top.max(1e-300);
        for _ in 0..8 {
            self.model.copy_from_slice(&self.hess);
            for i in 0..n {
                self.model[i * n + i] += floor;
            }
            if let Some(inv) = inverse(&self.model, n) {
                self.inv = inv;
                return;
            }
            floor *= 100.0;
        }
    }

    pub(crate) fn update(&mut self, s: &[f64], y: &[f64]) {
        let n = self.n;
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a * b).sum::<f64>();
        let sy = dot(s, y);
        if self.fresh && sy > 0.0 {
            self.identity(dot(y, y) / sy);
        }
        self.fresh = false;
        let hs: Vec<f64> = (0..n)
            .map(|i| dot(&self.hess[i * n..(i + 1) * n], s))
            .collect();
        let shs = dot(s, &hs);
        if shs.is_nan() || shs <= 0.0 || sy.is_nan() {
            return;
        }
        // BFGS where s'y shows curvature along s. Where it shows little or none, the model's
        // curvature there falls to a fifth and nothing else changes (Powell's damping adds a
        // rank-one term along y instead, which grew the largest eigenvalue to 1e9 on a ridge).
        let bfgs = sy >= 0.2 * shs;
        let drop = if bfgs { 1.0 } else { 0.8 };
        for i in 0..n {
            for j in 0..n {
                let along_y = if bfgs { y[i] * y[j] / sy } else { 0.0 };
                self.hess[i * n + j] += along_y - drop * hs[i] * hs[j] / shs;
            }
        }
        self.refresh();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// splitmix64 for the random programs.
    fn rng(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The objective of d with each t on its binding row (inf where a stroke row is violated).
    fn value(b: &[f64], groups: usize, rows: &[Row], d: &[f64]) -> f64 {
        let n = d.len();
        let mut t = vec![f64::NEG_INFINITY; groups];
        for row in rows {
            let v: f64 = row.g.iter().zip(d).map(|(g, d)| g * d).sum::<f64>() - row.r;
            match row.group {
                Some(g) => t[g] = t[g].max(v),
                None if v > 1e-12 => return f64::INFINITY,
                None => {}
            }
        }
        let quad: f64 = (0..n)
            .map(|i| d[i] * (0..n).map(|j| b[i * n + j] * d[j]).sum::<f64>())
            .sum();
        t.iter().sum::<f64>() + 0.5 * quad
    }

    /// Random programs of the gradient step's shape: the solution satisfies the constraints,
    /// its objective is the reported one, and no random feasible point nor small move from it
    /// does better (a convex program's minimiser).
    #[test]
    fn the_active_set_method_finds_the_minimiser_of_random_programs() {
        let mut s = 7u64;
        for case in 0..40 {
            let n = 2 + case % 6;
            let groups = 1 + case % 2;
            // B = M'M + I/10: positive definite.
            let m: Vec<f64> = (0..n * n).map(|_| 2.0 * rng(&mut s) - 1.0).collect();
            let mut b = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    b[i * n + j] = (0..n).map(|k| m[k * n + i] * m[k * n + j]).sum::<f64>()
                        + if i == j { 0.1 } else { 0.0 };
                }
            }
            let gs: Vec<Vec<f64>> = (0..3 * n)
                .map(|_| (0..n).map(|_| 4.0 * rng(&mut s) - 2.0).collect())
                .collect();
            let rows: Vec<Row> = gs
                .iter()
                .enumerate()
                .map(|(i, g)| Row {
                    g,
                    group: if i % 7 == 6 { None } else { Some(i % groups) },
                    r: if i < groups { 0.0 } else { rng(&mut s) },
                })
                .collect();
            let l: Vec<f64> = (0..n).map(|_| -rng(&mut s)).collect();
            let u: Vec<f64> = (0..n).map(|_| rng(&mut s)).collect();
            let h = inverse(&b, n).expect("definite");
            let sol = minimise(&b, &h, groups, &rows, &l, &u, 500, &[]).expect("solved");
            // The same from a warm start of the solution's bounds.
            let again = minimise(&b, &h, groups, &rows, &l, &u, 500, &sol.bounds).expect("solved");
            assert!(
                (again.objective - sol.objective).abs() < 1e-9,
                "case {case}"
            );
            for j in 0..n {
                assert!(sol.d[j] >= l[j] - 1e-12 && sol.d[j] <= u[j] + 1e-12);
            }
            let v = value(&b, groups, &rows, &sol.d);
            assert!(
                (v - sol.objective).abs() < 1e-9,
                "case {case}: {v} vs {}",
                sol.objective
            );
            assert!(sol.objective <= 1e-12);
            for _ in 0..200 {
                let far = rng(&mut s) < 0.5;
                let x: Vec<f64> = (0..n)
                    .map(|j| {
                        let v = if far {
                            l[j] + rng(&mut s) * (u[j] - l[j])
                        } else {
                            sol.d[j] + 1e-3 * (2.0 * rng(&mut s) - 1.0)
                        };
                        v.clamp(l[j], u[j])
                    })
                    .collect();
                assert!(value(&b, groups, &rows, &x) >= v - 1e-10, "case {case}");
            }
        }
    }

    /// The curvature model: every update keeps it positive definite (its inverse the model's
    /// to rounding), meets the secant condition B s = y where s'y is large enough, and a
    /// y against s (s'y < 0) damped, not taken.
    #[test]
    fn the_curvature_model_stays_definite_and_meets_the_secant_condition() {
        let mut state = 11u64;
        let n = 6;
        let mut c = Curvature::new(n, 2.0);
        for step in 0..30 {
            let s: Vec<f64> = (0..n).map(|_| 2.0 * rng(&mut state) - 1.0).collect();
            // A curvature of 1..5 along s, or against it every fifth step.
            let a = if step % 5 == 4 {
                -1.0
            } else {
                1.0 + 4.0 * rng(&mut state)
            };
            let y: Vec<f64> = s
                .iter()
                .map(|v| a * v + 0.05 * (2.0 * rng(&mut state) - 1.0))
                .collect();
            let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
            let bs_before: Vec<f64> = (0..n)
                .map(|i| (0..n).map(|j| c.hess[i * n + j] * s[j]).sum())
                .collect();
            let sbs: f64 = s.iter().zip(&bs_before).map(|(a, b)| a * b).sum();
            c.update(&s, &y);
            let bs: Vec<f64> = (0..n)
                .map(|i| (0..n).map(|j| c.hess[i * n + j] * s[j]).sum())
                .collect();
            if sy >= 0.2 * sbs {
                for i in 0..n {
                    assert!(
                        (bs[i] - y[i]).abs() < 1e-8 * (1.0 + y[i].abs()),
                        "step {step}"
                    );
                }
            } else {
                // Damped: s'B+s = s'r > 0 although s'y < 0.
                let sbs_after: f64 = s.iter().zip(&bs).map(|(a, b)| a * b).sum();
                assert!(sbs_after > 0.0, "step {step}");
            }
            for i in 0..n {
                for j in 0..n {
                    let v: f64 = (0..n).map(|k| c.model[i * n + k] * c.inv[k * n + j]).sum();
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((v - want).abs() < 1e-8, "step {step}: {v}");
                }
            }
        }
    }
}

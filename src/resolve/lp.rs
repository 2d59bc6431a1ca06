//! A small dense linear program solver for the gradient step (`gradient.rs`): maximise c.z
//! subject to A z <= b, 0 <= z <= upper, with b >= 0, so the origin is a vertex to start from
//! and one phase of the simplex method suffices. Tens of variables and up to a few hundred
//! rows: a dense tableau is the simplest thing that is fast enough; the bounds are kept out of
//! it (the bounded simplex), which took the trust region's 2n rows out of every pivot.

/// The tableau's entries below this are zero.
const PIVOT_EPS: f64 = 1e-12;

/// The plain simplex's starting tableau, row-major, `c.len() + a.len() + 1` wide: row i is [A_i | e_i | b_i]
/// (the slacks basic), the last row the reduced costs [-c | 0 | value].
#[cfg(test)]
fn tableau(c: &[f64], a: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
    let (n, m) = (c.len(), a.len());
    let width = n + m + 1;
    let mut t = vec![0.0; (m + 1) * width];
    for i in 0..m {
        let row = &mut t[i * width..(i + 1) * width];
        row[..n].copy_from_slice(&a[i]);
        row[n + i] = 1.0;
        row[width - 1] = lifted(b[i], i);
    }
    for j in 0..n {
        t[m * width + j] = -c[j];
    }
    t
}

/// The maximiser z of c.z over { A z <= b, z >= 0 } (every b_i >= 0), or None where the
/// program is unbounded or the pivots run out. Rows of `a` have `c.len()` entries. The plain
/// simplex: the reference the bounded one is tested against.
#[cfg(test)]
pub(crate) fn maximise(
    c: &[f64],
    a: &[Vec<f64>],
    b: &[f64],
    max_pivots: usize,
) -> Option<Vec<f64>> {
    let (n, m) = (c.len(), a.len());
    let width = n + m + 1;
    let mut t = tableau(c, a, b);
    let mut basis: Vec<usize> = (n..n + m).collect();
    for _ in 0..max_pivots {
        // Entering column: the most negative reduced cost.
        let obj = &t[m * width..(m + 1) * width - 1];
        let (mut col, mut best) = (usize::MAX, -1e-14);
        for (j, &v) in obj.iter().enumerate() {
            if v < best {
                best = v;
                col = j;
            }
        }
        if col == usize::MAX {
            let mut z = vec![0.0; n];
            for (i, &bv) in basis.iter().enumerate() {
                if bv < n {
                    z[bv] = t[i * width + width - 1];
                }
            }
            return Some(z);
        }
        // Leaving row: the ratio test.
        let (mut row, mut ratio) = (usize::MAX, f64::INFINITY);
        for i in 0..m {
            let aij = t[i * width + col];
            if aij > PIVOT_EPS {
                let r = t[i * width + width - 1] / aij;
                if r < ratio || (r == ratio && basis[i] < basis[row]) {
                    ratio = r;
                    row = i;
                }
            }
        }
        if row == usize::MAX {
            return None;
        }
        let p = t[row * width + col];
        for v in &mut t[row * width..(row + 1) * width] {
            *v /= p;
        }
        let pivot_row: Vec<f64> = t[row * width..(row + 1) * width].to_vec();
        for i in 0..=m {
            if i == row {
                continue;
            }
            let f = t[i * width + col];
            if f != 0.0 {
                for (v, &pr) in t[i * width..(i + 1) * width].iter_mut().zip(&pivot_row) {
                    *v -= f * pr;
                }
            }
        }
        basis[row] = col;
    }
    None
}

/// The maximiser z of c.z over { A z <= b, 0 <= z <= upper } (every b_i >= 0; an upper bound may
/// be +inf), or None where the program is unbounded or the pivots run out. The bounds are no
/// rows of the tableau: a variable leaves the basis at either bound and a step that only takes
/// the entering variable to its other bound flips it without a pivot (the bounded simplex), so
/// the gradient step's box costs no rows and most of its bounds no pivots.
///
/// The tableau is condensed: it keeps the columns of the nonbasic variables only (a basic
/// variable's column is a unit vector), and a pivot exchanges the entering variable's column
/// for the leaving one's. The steps and their roundings are the full tableau's, with a
/// third of its columns or fewer to update.
pub(crate) fn maximise_bounded(
    c: &[f64],
    a: &[Vec<f64>],
    b: &[f64],
    upper: &[f64],
    max_pivots: usize,
) -> Option<Vec<f64>> {
    let (n, m) = (c.len(), a.len());
    let cols = n + m;
    // Row i: [T_i (n) | value of basic i]; the last row the reduced costs and the objective.
    let width = n + 1;
    let mut t = vec![0.0; (m + 1) * width];
    for i in 0..m {
        let row = &mut t[i * width..(i + 1) * width];
        row[..n].copy_from_slice(&a[i]);
        row[n] = lifted(b[i], i);
    }
    for j in 0..n {
        t[m * width + j] = -c[j];
    }
    let ub = |j: usize| if j < n { upper[j] } else { f64::INFINITY };
    let mut basis: Vec<usize> = (n..cols).collect();
    // The variable of each column of the tableau (the slacks start basic).
    let mut column: Vec<usize> = (0..n).collect();
    let mut at_upper = vec![false; cols];
    let mut pivot_row = vec![0.0; width];
    for _ in 0..max_pivots {
        // Entering column: the largest improving reduced cost (increase from the lower bound
        // where it is negative, decrease from the upper where positive); of equal ones, the
        // lowest variable.
        let (mut col, mut best) = (usize::MAX, 1e-14);
        for (q, &j) in column.iter().enumerate() {
            // A fixed variable (upper bound 0) never enters.
            if ub(j) <= 0.0 {
                continue;
            }
            let v = t[m * width + q];
            let gain = if at_upper[j] { v } else { -v };
            if gain > best || (gain == best && col != usize::MAX && j < column[col]) {
                best = gain;
                col = q;
            }
        }
        if col == usize::MAX {
            let mut z: Vec<f64> = (0..n)
                .map(|j| if at_upper[j] { upper[j] } else { 0.0 })
                .collect();
            for (i, &bv) in basis.iter().enumerate() {
                if bv < n {
                    z[bv] = t[i * width + n];
                }
            }
            return Some(z);
        }
        let entering = column[col];
        // The entering variable moves by theta >= 0 in direction dir; basic i changes by
        // -dir theta T_ij.
        let dir = if at_upper[entering] { -1.0 } else { 1.0 };
        let (mut row, mut ratio) = (usize::MAX, ub(entering));
        let mut leaves_at_upper = false;
        for i in 0..m {
            let aij = dir * t[i * width + col];
            let beta = t[i * width + n];
            let (r, up) = if aij > PIVOT_EPS {
                (beta / aij, false)
            } else if aij < -PIVOT_EPS && ub(basis[i]).is_finite() {
                ((ub(basis[i]) - beta) / -aij, true)
            } else {
                continue;
            };
            if r < ratio || (r == ratio && row != usize::MAX && basis[i] < basis[row]) {
                ratio = r;
                row = i;
                leaves_at_upper = up;
            }
        }
        if !ratio.is_finite() {
            return None;
        }
        let ratio = ratio.max(0.0);
        // Every basic value moves with the entering variable.
        for i in 0..=m {
            let f = t[i * width + col];
            if f != 0.0 {
                t[i * width + n] -= dir * ratio * f;
            }
        }
        if row == usize::MAX {
            // The entering variable reaches its other bound first: a flip, no pivot.
            at_upper[entering] = !at_upper[entering];
            continue;
        }
        let entering_value = if at_upper[entering] {
            ub(entering) - ratio
        } else {
            ratio
        };
        // The exchange: the pivot row divided by the pivot, the leaving variable's unit
        // column (1 in the pivot row) taking the entering one's place.
        let p = t[row * width + col];
        for v in &mut t[row * width..row * width + n] {
            *v /= p;
        }
        t[row * width + col] = 1.0 / p;
        t[row * width + n] = entering_value;
        pivot_row.copy_from_slice(&t[row * width..(row + 1) * width]);
        for i in 0..=m {
            if i == row {
                continue;
            }
            let f = t[i * width + col];
            if f != 0.0 {
                let r = &mut t[i * width..i * width + n];
                r[col] = 0.0;
                for (v, &pr) in r.iter_mut().zip(&pivot_row[..n]) {
                    *v -= f * pr;
                }
            }
        }
        let leaving = basis[row];
        at_upper[leaving] = leaves_at_upper;
        at_upper[entering] = false;
        basis[row] = entering;
        column[col] = leaving;
    }
    None
}

/// b_i >= 0, lifted: degenerate rows (b_i = 0 where a constraint is active at the origin) are
/// the rule here; a tiny distinct lift of each keeps the simplex from cycling among them.
fn lifted(b: f64, i: usize) -> f64 {
    b.max(0.0) + 1e-13 * (1.0 + (i * 7919 % 101) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_textbook_program() {
        // max 3x + 5y s.t. x <= 4, 2y <= 12, 3x + 2y <= 18: (2, 6), value 36.
        let z = maximise(
            &[3.0, 5.0],
            &[vec![1.0, 0.0], vec![0.0, 2.0], vec![3.0, 2.0]],
            &[4.0, 12.0, 18.0],
            100,
        )
        .unwrap();
        assert!(
            (z[0] - 2.0).abs() < 1e-9 && (z[1] - 6.0).abs() < 1e-9,
            "{z:?}"
        );
    }

    #[test]
    fn a_minimax_in_epigraph_form() {
        // min t s.t. |x - 1| <= t, |x + 1| <= t / 2 ... written with x = xp - xm, t = tp - tm,
        // and |x| <= 5: the optimum x = -1/3, t = 4/3.
        // Columns: xp, xm, tp, tm; maximise -(tp - tm).
        let rows = vec![
            vec![1.0, -1.0, -1.0, 1.0], // x - 1 <= t
            vec![-1.0, 1.0, -1.0, 1.0], // 1 - x <= t
            vec![2.0, -2.0, -1.0, 1.0], // 2(x + 1) <= t
            vec![-2.0, 2.0, -1.0, 1.0], // -2(x + 1) <= t
            vec![1.0, 0.0, 0.0, 0.0],   // xp <= 5
            vec![0.0, 1.0, 0.0, 0.0],   // xm <= 5
        ];
        // With t shifted by 10 so that the origin is feasible: t = 10 + tp - tm.
        let b = vec![11.0, 9.0, 8.0, 12.0, 5.0, 5.0];
        let z = maximise(&[0.0, 0.0, -1.0, 1.0], &rows, &b, 100).unwrap();
        let (x, t) = (z[0] - z[1], 10.0 + z[2] - z[3]);
        assert!(
            (x + 1.0 / 3.0).abs() < 1e-9 && (t - 4.0 / 3.0).abs() < 1e-9,
            "{x} {t}"
        );
    }

    /// The bounded simplex finds the optimum of the same program with its bounds as rows, on
    /// seeded random programs shaped like the gradient step's (epigraph rows, a box).
    #[test]
    fn the_bounded_simplex_agrees_with_bounds_as_rows() {
        let mut state = 0x1234_5678_u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..200 {
            let n = 2 + case % 7;
            let rows = 1 + case % 11;
            // Columns: d+ (n), d- (n), t+, t-; maximise t- - t+.
            let width = 2 * n + 2;
            let mut a = Vec::new();
            let mut b = Vec::new();
            for _ in 0..rows {
                let mut row = vec![0.0; width];
                for j in 0..n {
                    let g = 2.0 * uniform() - 1.0;
                    row[j] = g;
                    row[n + j] = -g;
                }
                row[2 * n] = -1.0;
                row[2 * n + 1] = 1.0;
                a.push(row);
                b.push(if uniform() < 0.3 { 0.0 } else { uniform() });
            }
            let mut upper = vec![f64::INFINITY; width];
            for u in upper.iter_mut().take(2 * n) {
                *u = if uniform() < 0.1 {
                    0.0
                } else {
                    0.05 + uniform()
                };
            }
            let mut c = vec![0.0; width];
            c[2 * n] = -1.0;
            c[2 * n + 1] = 1.0;
            let mut a_rows = a.clone();
            let mut b_rows = b.clone();
            for j in 0..2 * n {
                let mut r = vec![0.0; width];
                r[j] = 1.0;
                a_rows.push(r);
                b_rows.push(upper[j]);
            }
            let want = maximise(&c, &a_rows, &b_rows, 10_000).unwrap();
            let got = maximise_bounded(&c, &a, &b, &upper, 10_000).unwrap();
            let value = |z: &[f64]| c.iter().zip(z).map(|(c, z)| c * z).sum::<f64>();
            assert!(
                (value(&want) - value(&got)).abs() < 1e-9,
                "case {case}: {} against {}",
                value(&got),
                value(&want)
            );
            for (row, &bi) in a.iter().zip(&b) {
                let lhs: f64 = row.iter().zip(&got).map(|(r, z)| r * z).sum();
                assert!(lhs <= bi + 1e-9, "case {case}: a row is broken");
            }
            for (j, &u) in upper.iter().enumerate() {
                assert!(
                    got[j] >= -1e-12 && got[j] <= u + 1e-12,
                    "case {case}: bound {j}"
                );
            }
        }
    }
}

//! A small dense linear program solver for the gradient step (`gradient.rs`): maximise c.z
//! subject to A z <= b, z >= 0, with b >= 0, so the origin is a vertex to start from and one
//! phase of the simplex method suffices. Tens of variables and up to a few hundred rows: a
//! dense tableau is the simplest thing that is fast enough.

/// The tableau's entries below this are zero.
const PIVOT_EPS: f64 = 1e-12;

/// The maximiser z of c.z over { A z <= b, z >= 0 } (every b_i >= 0), or None where the
/// program is unbounded or the pivots run out. Rows of `a` have `c.len()` entries.
pub(crate) fn maximise(
    c: &[f64],
    a: &[Vec<f64>],
    b: &[f64],
    max_pivots: usize,
) -> Option<Vec<f64>> {
    let (n, m) = (c.len(), a.len());
    let width = n + m + 1;
    // Row i: [A_i | e_i | b_i]; the last row: [-c | 0 | 0] (reduced costs, value).
    let mut t = vec![0.0; (m + 1) * width];
    for i in 0..m {
        let row = &mut t[i * width..(i + 1) * width];
        row[..n].copy_from_slice(&a[i]);
        row[n + i] = 1.0;
        // Degenerate rows (b_i = 0 where a constraint is active at the origin) are the rule
        // here; a tiny distinct lift of each keeps the simplex from cycling among them.
        row[width - 1] = b[i].max(0.0) + 1e-13 * (1.0 + (i * 7919 % 101) as f64);
    }
    for j in 0..n {
        t[m * width + j] = -c[j];
    }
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
}

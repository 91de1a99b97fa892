//! Small dense linear algebra for the solvers (a few unknowns: no crate needed).

/// Solves A x = b by Gaussian elimination with partial pivoting; `None` if
/// a pivot is at most `pivot_floor` × the largest |A_ij| (singular to that
/// precision) or the result is not finite. Shared by the shooting Newton
/// and the fit's Levenberg–Marquardt step.
pub fn solve(a: &[Vec<f64>], b: &[f64], pivot_floor: f64) -> Option<Vec<f64>> {
    let n = b.len();
    let mut m: Vec<Vec<f64>> = a.iter().zip(b).map(|(row, &v)| row.iter().copied().chain([v]).collect()).collect();
    let scale = m.iter().flat_map(|r| r[..n].iter()).fold(0.0, |s: f64, v| s.max(v.abs()));
    for c in 0..n {
        let pivot = (c..n).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[pivot][c].abs() <= pivot_floor * scale {
            return None;
        }
        m.swap(c, pivot);
        let (top, below) = m.split_at_mut(c + 1);
        let pivot_row = &top[c];
        for row in below {
            let f = row[c] / pivot_row[c];
            if f != 0.0 {
                for (a, b) in row[c..].iter_mut().zip(&pivot_row[c..]) {
                    *a -= f * b;
                }
            }
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let sum: f64 = (r + 1..n).map(|k| m[r][k] * x[k]).sum();
        x[r] = (m[r][n] - sum) / m[r][r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;

    #[test]
    fn solve_matches_a_hand_computed_system_and_refuses_a_singular_one() {
        let x = solve(&[vec![2.0, 1.0], vec![1.0, 3.0]], &[3.0, 5.0], 1e-14).unwrap();
        assert!((x[0] - 0.8).abs() < 1e-15 && (x[1] - 1.4).abs() < 1e-15, "{x:?}");
        assert!(solve(&[vec![1.0, 2.0], vec![2.0, 4.0]], &[1.0, 2.0], 1e-14).is_none(), "singular");
        assert!(solve(&[vec![0.0, 0.0], vec![0.0, 0.0]], &[1.0, 2.0], 1e-16).is_none(), "zero");
    }
}

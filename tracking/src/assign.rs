//! Minimum-cost assignment (the Hungarian method with potentials, O(n^2 m)),
//! hand-written for f64 costs: the matrices here are a few dozen wide, and
//! a dependency for sixty lines is not worth its weight.

/// Assigns rows to columns of a `rows` x `cols` row-major cost matrix,
/// each row to at most one column and each column to at most one row,
/// minimising the total cost over the largest possible number of pairs.
/// Returns each row's column (`None` only when rows > cols). Costs must be
/// finite; callers mark forbidden pairs with a large finite cost and drop
/// them afterwards.
pub(crate) fn assign(costs: &[f64], rows: usize, cols: usize) -> Vec<Option<usize>> {
    debug_assert_eq!(costs.len(), rows * cols);
    if rows == 0 || cols == 0 {
        return vec![None; rows];
    }
    if rows > cols {
        // Solve the transpose, then invert the answer.
        let transposed: Vec<f64> =
            (0..cols).flat_map(|c| (0..rows).map(move |r| costs[r * cols + c])).collect();
        let by_col = assign(&transposed, cols, rows);
        let mut by_row = vec![None; rows];
        for (c, r) in by_col.into_iter().enumerate() {
            if let Some(r) = r {
                by_row[r] = Some(c);
            }
        }
        return by_row;
    }
    // 1-based potentials formulation (rows <= cols); column 0 is a sentinel.
    let (n, m) = (rows, cols);
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut row_of_col = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for row in 1..=n {
        row_of_col[0] = row;
        let mut col0 = 0;
        let mut min_to = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[col0] = true;
            let row0 = row_of_col[col0];
            let mut delta = f64::INFINITY;
            let mut col1 = 0;
            for col in 1..=m {
                if used[col] {
                    continue;
                }
                let reduced = costs[(row0 - 1) * m + (col - 1)] - u[row0] - v[col];
                if reduced < min_to[col] {
                    min_to[col] = reduced;
                    way[col] = col0;
                }
                if min_to[col] < delta {
                    delta = min_to[col];
                    col1 = col;
                }
            }
            for col in 0..=m {
                if used[col] {
                    u[row_of_col[col]] += delta;
                    v[col] -= delta;
                } else {
                    min_to[col] -= delta;
                }
            }
            col0 = col1;
            if row_of_col[col0] == 0 {
                break;
            }
        }
        loop {
            let col1 = way[col0];
            row_of_col[col0] = row_of_col[col1];
            col0 = col1;
            if col0 == 0 {
                break;
            }
        }
    }
    let mut by_row = vec![None; n];
    for col in 1..=m {
        if row_of_col[col] != 0 {
            by_row[row_of_col[col] - 1] = Some(col - 1);
        }
    }
    by_row
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exhaustive oracle: the least total over all injective row -> column maps.
    fn brute_force(costs: &[f64], rows: usize, cols: usize) -> f64 {
        fn go(costs: &[f64], rows: usize, cols: usize, row: usize, used: &mut Vec<bool>) -> f64 {
            if row == rows {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for col in 0..cols {
                if !used[col] {
                    used[col] = true;
                    best = best.min(costs[row * cols + col] + go(costs, rows, cols, row + 1, used));
                    used[col] = false;
                }
            }
            best
        }
        go(costs, rows, cols, 0, &mut vec![false; cols])
    }

    fn total(costs: &[f64], cols: usize, assignment: &[Option<usize>]) -> f64 {
        assignment.iter().enumerate().filter_map(|(r, c)| c.map(|c| costs[r * cols + c])).sum()
    }

    #[test]
    fn matches_brute_force_on_pseudo_random_matrices() {
        let mut state = 12345u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as f64 / (1u64 << 31) as f64
        };
        for (rows, cols) in [(1, 1), (2, 3), (3, 3), (4, 6), (5, 5), (6, 4), (3, 1)] {
            for _ in 0..20 {
                let costs: Vec<f64> = (0..rows * cols).map(|_| (next() * 100.0).round()).collect();
                let assignment = assign(&costs, rows, cols);
                let assigned = assignment.iter().flatten().count();
                assert_eq!(assigned, rows.min(cols));
                let mut cols_used: Vec<usize> = assignment.iter().flatten().copied().collect();
                cols_used.sort_unstable();
                cols_used.dedup();
                assert_eq!(cols_used.len(), assigned, "a column assigned twice");
                let expected = if rows <= cols {
                    brute_force(&costs, rows, cols)
                } else {
                    let t: Vec<f64> = (0..cols)
                        .flat_map(|c| (0..rows).map(move |r| (c, r)))
                        .map(|(c, r)| costs[r * cols + c])
                        .collect();
                    brute_force(&t, cols, rows)
                };
                assert!((total(&costs, cols, &assignment) - expected).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn global_beats_greedy() {
        // Greedy takes (0, 0) = 1 and then pays 100; the optimum pays 2 + 3.
        let costs = [1.0, 2.0, 3.0, 100.0];
        assert_eq!(assign(&costs, 2, 2), vec![Some(1), Some(0)]);
        assert_eq!(assign(&[], 0, 4), Vec::<Option<usize>>::new());
        assert_eq!(assign(&[], 2, 0), vec![None, None]);
    }
}

//! The server's latency percentiles by selection against a full sort.

use prophet_ipc::stats::percentiles;

#[test]
fn percentiles_by_selection_are_those_of_the_sorted_window() {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for n in [1usize, 2, 3, 7, 100, 101, 4096] {
        let v: Vec<f64> = (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                // Ties on purpose: values on a coarse grid.
                (state % 50) as f64 * 1.5
            })
            .collect();
        let mut sorted = v.clone();
        sorted.sort_by(f64::total_cmp);
        let at = |p: f64| sorted[((n - 1) as f64 * p).round() as usize];
        let mut w = v.clone();
        assert_eq!(
            percentiles(&mut w),
            (at(0.5), at(0.99), sorted[n - 1]),
            "n = {n}"
        );
    }
    assert_eq!(percentiles(&mut []), (0.0, 0.0, 0.0));
}

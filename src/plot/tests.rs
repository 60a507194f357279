//! The figures written and read back.

use super::segments;

#[test]
fn series_are_cut_at_an_outage_and_nowhere_else() {
    // Scans at 10 Hz (with 1 ms of jitter) and none from 130 s to 150 s.
    let t: Vec<f64> = (0..2000)
        .map(|i| i as f64 * 0.1 + 0.001 * ((i * 7) % 3) as f64)
        .filter(|t| !(130.0..150.0).contains(t))
        .collect();
    let parts = segments(&t, |&t| t);
    assert_eq!(parts.len(), 2);
    assert!(
        parts[0]
            .last()
            .is_some_and(|&t| (129.8..130.0).contains(&t))
    );
    assert!(
        parts[1]
            .first()
            .is_some_and(|&t| (150.0..150.2).contains(&t))
    );
    assert_eq!(parts[0].len() + parts[1].len(), t.len());
    let slow: Vec<f64> = (0..50).map(|i| i as f64 * 2.0).collect();
    assert_eq!(segments(&slow, |&t| t).len(), 1);
}

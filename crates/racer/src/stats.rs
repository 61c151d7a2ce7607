//! Small statistics for the evaluation table: the percentile-bootstrap confidence interval
//! of a mean, and the project criterion.

use crate::results::Estimate;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 10_000;

/// The mean of `values` with its percentile-bootstrap 95 % interval: `resamples` resamples
/// of size n drawn with replacement (seeded), the interval is the 2.5th and 97.5th
/// percentiles of the resampled means. `None` for no values.
pub fn bootstrap_mean(values: &[f64], resamples: usize, seed: u64) -> Option<Estimate> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..resamples.max(1))
        .map(|_| (0..n).map(|_| values[rng.gen_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let q = |p: f64| {
        // Nearest-rank percentile.
        let k = ((p * means.len() as f64).ceil() as usize).clamp(1, means.len()) - 1;
        means[k]
    };
    Some(Estimate {
        mean,
        lo: q(0.025),
        hi: q(0.975),
    })
}

/// The project criterion: `run` consecutive episodes (in episode order) with 100 % progress.
pub fn consecutive_completions(completed: &[bool], run: usize) -> bool {
    let mut streak = 0;
    for &c in completed {
        streak = if c { streak + 1 } else { 0 };
        if streak >= run {
            return true;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_equal_values_give_a_zero_width_interval() {
        let e = bootstrap_mean(&[42.5; 17], RESAMPLES, 3).unwrap();
        assert_eq!((e.mean, e.lo, e.hi), (42.5, 42.5, 42.5));
        assert!(bootstrap_mean(&[], RESAMPLES, 3).is_none());
    }

    #[test]
    fn binomial_case_is_near_the_normal_approximation() {
        // 100 episodes, 70 completed: p̂ = 0.7, normal approximation 0.7 ± 1.96·√(0.21/100)
        // = [0.610, 0.790]. The bootstrap of a mean of 0/1 values is the same binomial, so
        // its percentiles land within a couple of hundredths of that.
        let v: Vec<f64> = (0..100).map(|i| if i < 70 { 1.0 } else { 0.0 }).collect();
        let e = bootstrap_mean(&v, RESAMPLES, 7).unwrap();
        let half = 1.96 * (0.7f64 * 0.3 / 100.0).sqrt();
        assert!((e.mean - 0.7).abs() < 1e-12);
        assert!((e.lo - (0.7 - half)).abs() < 0.02, "lo {}", e.lo);
        assert!((e.hi - (0.7 + half)).abs() < 0.02, "hi {}", e.hi);
        // Seeded: the same interval every time.
        assert_eq!(bootstrap_mean(&v, RESAMPLES, 7), Some(e));
    }

    #[test]
    fn two_values_hand_case() {
        // Resampled means of {0, 1} with n = 2 are 0, 0.5, 1 with probabilities ¼, ½, ¼:
        // the 2.5th percentile is 0 and the 97.5th is 1.
        let e = bootstrap_mean(&[0.0, 1.0], RESAMPLES, 1).unwrap();
        assert_eq!((e.mean, e.lo, e.hi), (0.5, 0.0, 1.0));
    }

    #[test]
    fn criterion_needs_five_in_a_row() {
        let t = true;
        let f = false;
        assert!(consecutive_completions(&[f, t, t, t, t, t, f], 5));
        assert!(!consecutive_completions(&[t, t, t, t, f, t, t, t, t], 5));
        assert!(!consecutive_completions(&[t, t, t, t], 5));
    }
}

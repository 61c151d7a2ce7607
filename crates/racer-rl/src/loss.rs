//! PPO's losses and diagnostics, as CleanRL and SB3 compute them.

use tch::{Kind, Tensor};

/// The clipped surrogate: `mean(max(−A·r, −A·clamp(r, 1−ε, 1+ε)))`.
pub fn clipped_surrogate_loss(ratio: &Tensor, advantages: &Tensor, clip: f64) -> Tensor {
    let pg_loss1 = -advantages * ratio;
    let pg_loss2 = -advantages * ratio.clamp(1.0 - clip, 1.0 + clip);
    pg_loss1.max_other(&pg_loss2).mean(Kind::Float)
}

/// The value loss: `½·mean(max((v − R)², (v_old + clamp(v − v_old, ±ε) − R)²))` when
/// `clip` is `Some(ε)`, else `½·mean((v − R)²)`.
pub fn value_loss(new_values: &Tensor, old_values: &Tensor, returns: &Tensor, clip: Option<f64>) -> Tensor {
    let v_loss_unclipped = (new_values - returns).square();
    match clip {
        Some(c) => {
            let v_clipped = old_values + (new_values - old_values).clamp(-c, c);
            let v_loss_clipped = (v_clipped - returns).square();
            v_loss_unclipped.max_other(&v_loss_clipped).mean(Kind::Float) * 0.5
        }
        None => v_loss_unclipped.mean(Kind::Float) * 0.5,
    }
}

/// Schulman's k3 estimator of KL(old‖new): `mean((r − 1) − log r)`, from `logratio = log r`.
pub fn approx_kl(logratio: &Tensor) -> Tensor {
    ((logratio.exp() - 1.0) - logratio).mean(Kind::Float)
}

/// `1 − Var(y − ŷ)/Var(y)`; NaN when Var(y) = 0 (as CleanRL/SB3).
pub fn explained_variance(y_pred: &[f32], y_true: &[f32]) -> f64 {
    let n = y_true.len() as f64;
    if n == 0.0 {
        return f64::NAN;
    }
    let var = |it: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = it.collect();
        let m = v.iter().sum::<f64>() / n;
        v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n
    };
    let var_y = var(&mut y_true.iter().map(|&y| y as f64));
    if var_y == 0.0 {
        return f64::NAN;
    }
    let var_diff = var(&mut y_true.iter().zip(y_pred).map(|(&y, &p)| y as f64 - p as f64));
    1.0 - var_diff / var_y
}

//! Generalised Advantage Estimation (Schulman et al. 2016), as CleanRL and SB3 compute it.
//!
//! Conventions: arrays are `[num_steps][num_envs]`, row-major. `dones[t][i]` is true when the
//! step taken at `t` ended env `i`'s episode (terminated or truncated). Truncations must already
//! have `γ·V(final_obs)` folded into their reward (SB3's time-limit bootstrap), so every done
//! bootstraps zero here; the unfinished tail bootstraps `last_values` = V(s_T).

/// Advantages and returns (`returns = advantages + values`), each `num_steps × num_envs`.
///
/// δ_t = r_t + γ·(1 − done_t)·V_{t+1} − V_t;  A_t = δ_t + γλ·(1 − done_t)·A_{t+1},
/// with V_T = `last_values` and A_T = 0. λ = 1 gives Monte-Carlo returns, λ = 0 one-step TD.
pub fn compute_gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    last_values: &[f32],
    gamma: f32,
    gae_lambda: f32,
) -> (Vec<f32>, Vec<f32>) {
    let num_envs = last_values.len();
    let n = rewards.len();
    assert!(num_envs > 0 && n.is_multiple_of(num_envs) && values.len() == n && dones.len() == n);
    let num_steps = n / num_envs;
    let mut advantages = vec![0.0f32; n];
    for (i, &last_value) in last_values.iter().enumerate() {
        let mut last_gae_lam = 0.0f32;
        for t in (0..num_steps).rev() {
            let k = t * num_envs + i;
            let next_non_terminal = if dones[k] { 0.0 } else { 1.0 };
            let next_value = if t + 1 == num_steps {
                last_value
            } else {
                values[k + num_envs]
            };
            let delta = rewards[k] + gamma * next_value * next_non_terminal - values[k];
            last_gae_lam = delta + gamma * gae_lambda * next_non_terminal * last_gae_lam;
            advantages[k] = last_gae_lam;
        }
    }
    let returns = advantages.iter().zip(values).map(|(a, v)| a + v).collect();
    (advantages, returns)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f32], b: &[f32]) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < 1e-5, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn hand_computed_termination_truncation_and_tail() {
        // One env, 4 steps, γ = 0.9, λ = 0.5.
        // t0: r=1, V=0.5, not done
        // t1: r=2, V=1.0, terminated (bootstrap 0)
        // t2: r=1 + γ·V(final)=1 + 0.9·2 = 2.8 folded in (truncated), V=0.2, done
        // t3: r=0, V=0.4, not done; tail V(s_T) = 1.5
        let (g, l) = (0.9f32, 0.5f32);
        let rewards = [1.0, 2.0, 1.0 + g * 2.0, 0.0];
        let values = [0.5, 1.0, 0.2, 0.4];
        let dones = [false, true, true, false];
        let (adv, ret) = compute_gae(&rewards, &values, &dones, &[1.5], g, l);
        // δ3 = 0 + 0.9·1.5 − 0.4 = 0.95;        A3 = 0.95
        // δ2 = 2.8 − 0.2 = 2.6;                 A2 = 2.6
        // δ1 = 2 − 1 = 1;                       A1 = 1
        // δ0 = 1 + 0.9·1.0 − 0.5 = 1.4;         A0 = 1.4 + 0.45·1 = 1.85
        close(&adv, &[1.85, 1.0, 2.6, 0.95]);
        close(&ret, &[2.35, 2.0, 2.8, 1.35]);
    }

    #[test]
    fn envs_are_independent_columns() {
        // Two envs interleaved: env 1 is env 0's data shifted; λ = 1 gives discounted returns.
        let rewards = [1.0, 0.0, 1.0, 0.0];
        let values = [0.0; 4];
        let dones = [false, false, true, false];
        let (_, ret) = compute_gae(&rewards, &values, &dones, &[10.0, 2.0], 0.5, 1.0);
        // env 0: t1 done → R1 = 1, R0 = 1 + 0.5·1 = 1.5.  env 1: R1 = 0 + 0.5·2 = 1, R0 = 0.5.
        close(&ret, &[1.5, 0.5, 1.0, 1.0]);
    }
}

//! PPO (paper Algorithm 1, Table 3), in CleanRL's order: anneal the learning rate, collect a
//! fixed-length rollout from N envs, bootstrap truncations and compute GAE, then `epochs` of
//! shuffled minibatches (ratio, clipped surrogate, clipped value loss, entropy, one loss,
//! global grad-norm clip, Adam step), and log.

use std::time::Instant;

use racer_sim::{ActionSpec, ObsBatch, ObsSpec, VectorEnv};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_pcg::Pcg64;
use tch::{nn, Kind, Tensor};

use crate::act::{act, ActBuffers};
use crate::adam::Adam;
use crate::config::{PpoConfig, TrainerConfig};
use crate::gae::compute_gae;
use crate::loss::{approx_kl, clipped_surrogate_loss, explained_variance, value_loss};
use crate::policy::{ObsTensors, Policy};
use crate::reward_scale::RewardScaler;
use crate::rollout::{RolloutBatch, RolloutBuffer};
use crate::stats::{EpisodeWindow, GradStepStats, IterationStats, WindowEpisode};
use crate::RlError;

/// One iteration's rollout, between collection and GAE.
struct Rollout {
    buffer: RolloutBuffer,
    /// A recurrent policy's memory before the first step.
    initial_memory: Option<Tensor>,
    /// A frame-stacking policy's `k − 1` frames before the first step, `[N, (k − 1) · len]`.
    frames_before: Option<ObsTensors>,
    /// V(s_T) of the observation after the last step, per env (the tail bootstrap).
    last_values: Vec<f32>,
    /// Episodes that ended during the rollout.
    episodes: usize,
    /// Env steps taken, all envs together.
    steps: usize,
}

/// The PPO learner: policy, optimizer, rollout storage and counters.
pub struct Trainer {
    pub(crate) config: TrainerConfig,
    pub(crate) obs_spec: ObsSpec,
    pub(crate) action_spec: ActionSpec,
    pub(crate) device: tch::Device,
    pub(crate) vs: nn::VarStore,
    pub(crate) policy: Policy,
    pub(crate) optimizer: Adam,
    pub(crate) rng: Pcg64,
    /// Iterations completed.
    pub(crate) iteration: u64,
    /// Env steps taken.
    pub(crate) global_step: u64,
    buffer: Option<RolloutBuffer>,
    next_obs: Option<ObsBatch>,
    act_buf: ActBuffers,
    pub(crate) window: EpisodeWindow,
    /// `ppo.normalize_reward`'s running statistics and per-env returns.
    pub(crate) reward_scaler: RewardScaler,
}

impl Trainer {
    /// A fresh learner for this observation and action space.
    pub fn new(config: TrainerConfig, obs_spec: &ObsSpec, action_spec: &ActionSpec) -> Result<Self, RlError> {
        let device = config.device.resolve()?;
        tch::manual_seed(config.seed as i64);
        let vs = nn::VarStore::new(device);
        let policy = Policy::new(&vs.root(), obs_spec, action_spec, &config.policy)?;
        let optimizer = Adam::new(
            vs.variables().into_iter().collect(),
            config.ppo.learning_rate,
            config.ppo.adam_eps,
        );
        Ok(Trainer {
            rng: Pcg64::seed_from_u64(config.seed),
            config,
            obs_spec: obs_spec.clone(),
            action_spec: action_spec.clone(),
            device,
            vs,
            policy,
            optimizer,
            iteration: 0,
            global_step: 0,
            buffer: None,
            next_obs: None,
            act_buf: ActBuffers::default(),
            window: EpisodeWindow::default(),
            reward_scaler: RewardScaler::default(),
        })
    }

    /// The run's configuration.
    pub fn config(&self) -> &TrainerConfig {
        &self.config
    }
    /// The network.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }
    /// The network's variables (names are checkpoint keys).
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }
    /// The device the network lives on.
    pub fn device(&self) -> tch::Device {
        self.device
    }
    /// Iterations completed.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }
    /// Env steps taken so far.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }
    /// The observation spec the network was built for.
    pub fn observation_spec(&self) -> &ObsSpec {
        &self.obs_spec
    }
    /// The action spec the network was built for.
    pub fn action_spec(&self) -> &ActionSpec {
        &self.action_spec
    }

    /// Replaces the PPO hyperparameters from the next iteration on (population based
    /// training's explore step). The caller validates them.
    pub fn set_ppo_config(&mut self, ppo: PpoConfig) {
        self.config.ppo = ppo;
    }

    /// Forgets the env's current observation (and a recurrent policy's memory of it), so the
    /// next iteration resets the env.
    pub fn reset_rollout_state(&mut self) {
        self.next_obs = None;
        self.act_buf.clear_memory();
        self.reward_scaler.reset_returns();
    }

    /// Acts for a batch of observations with the trainer's RNG (see [`act`]).
    pub fn act(&mut self, obs: &ObsBatch, deterministic: bool, out: &mut ActBuffers) {
        act(&self.policy, obs, self.device, deterministic, &mut self.rng, out);
    }

    fn check_env(&self, env: &dyn VectorEnv) -> Result<(), RlError> {
        racer_sim::check_spaces_fit(
            (&self.obs_spec, &self.action_spec),
            (env.observation_spec(), env.action_spec()),
        )
        .map_err(|d| RlError::UnsupportedObservation(format!("the env does not fit the network: {d}")))
    }

    /// One PPO iteration on `env`: rollout, GAE, update. The first call (and the first after a
    /// resume) resets the env with a seed derived from the run seed and iteration.
    pub fn train_iteration(&mut self, env: &mut dyn VectorEnv) -> Result<IterationStats, RlError> {
        self.check_env(env)?;
        let cfg = self.config.ppo.clone();
        cfg.validate(env.num_envs())?;
        if let Some(hidden) = self.policy.recurrent_dim() {
            let steps = cfg.rollout_steps / env.num_envs();
            if !cfg.minibatch_size.is_multiple_of(steps) {
                return Err(RlError::Config(format!(
                    "ppo.minibatch_size = {}: with a recurrent policy (policy.gru_hidden = {hidden}) a \
                     minibatch is whole env sequences, so it must be a multiple of rollout_steps / \
                     num_envs = {steps}",
                    cfg.minibatch_size
                )));
            }
        }

        self.optimizer.lr = cfg.learning_rate_at(self.iteration);
        let ent_coef = cfg.ent_coef_at(self.iteration);

        let t0 = Instant::now();
        let rollout = self.collect_rollout(env)?;
        let rollout_seconds = t0.elapsed().as_secs_f64();
        let (episodes, rollout_steps) = (rollout.episodes, rollout.steps);
        let (batch, explained_variance) = self.advantages_and_batch(rollout);

        let t1 = Instant::now();
        let (steps, epochs_run) = self.guarded_update(&batch, ent_coef)?;
        let update_seconds = t1.elapsed().as_secs_f64();
        self.iteration += 1;

        let mut mean = GradStepStats::default();
        if !steps.is_empty() {
            let n = steps.len() as f64;
            for s in &steps {
                mean.policy_gradient_loss += s.policy_gradient_loss / n;
                mean.value_loss += s.value_loss / n;
                mean.entropy_loss += s.entropy_loss / n;
                mean.loss += s.loss / n;
                mean.approx_kl += s.approx_kl / n;
                mean.clip_fraction += s.clip_fraction / n;
                mean.grad_norm += s.grad_norm / n;
            }
        }
        let w = &self.window.episodes;
        let (ep_rew_mean, ep_len_mean) = if w.is_empty() {
            (None, None)
        } else {
            let n = w.len() as f64;
            (
                Some(w.iter().map(|e| e.episode_return).sum::<f64>() / n),
                Some(w.iter().map(|e| e.length as f64).sum::<f64>() / n),
            )
        };
        let std = self
            .policy
            .log_std()
            .map(|t| tch::no_grad(|| t.exp().mean(Kind::Float).double_value(&[])));
        Ok(IterationStats {
            iteration: self.iteration,
            global_step: self.global_step,
            ep_rew_mean,
            ep_len_mean,
            episodes,
            race: self.window.race_scalars(),
            fps: rollout_steps as f64 / rollout_seconds.max(1e-9),
            rollout_seconds,
            update_seconds,
            mean,
            explained_variance,
            learning_rate: self.optimizer.lr,
            ent_coef,
            n_updates: steps.len(),
            epochs_run,
            std,
            steps,
        })
    }

    /// Step 1: `rollout_steps` env steps with the sampling policy into the rollout buffer,
    /// truncations bootstrapped with V(final_obs) (SB3), finished episodes into the window.
    fn collect_rollout(&mut self, env: &mut dyn VectorEnv) -> Result<Rollout, RlError> {
        let cfg = self.config.ppo.clone();
        let num_envs = env.num_envs();
        let num_steps = cfg.rollout_steps / num_envs;
        let fits = self
            .buffer
            .as_ref()
            .is_some_and(|b| b.num_envs == num_envs && b.num_steps == num_steps);
        if !fits {
            self.buffer = Some(RolloutBuffer::new(
                num_steps,
                num_envs,
                &self.obs_spec,
                &self.action_spec,
            ));
        }
        let mut next_obs = match self.next_obs.take() {
            Some(o) if o.num_envs == num_envs => o,
            _ => {
                self.act_buf.clear_memory();
                env.reset(self.config.seed.wrapping_add(self.iteration.wrapping_mul(1_000_003)))
                    .clone()
            }
        };
        let mut buffer = self
            .buffer
            .take()
            .unwrap_or_else(|| RolloutBuffer::new(num_steps, num_envs, &self.obs_spec, &self.action_spec));
        let mut act_buf = std::mem::take(&mut self.act_buf);
        let recurrent = self.policy.recurrent_dim();
        let initial_memory = recurrent.map(|h| act_buf.memory(num_envs, h, self.device).copy());
        let mut dones = vec![false; num_envs];
        let frame_stack = self.policy.frame_stack();
        let mut frames_before = None;
        let all_rows: Vec<i64> = (0..num_envs as i64).collect();
        let mut episodes = 0;
        let kind = self.policy.action_kind();
        let mut trunc_rows: Vec<usize> = Vec::new();
        for t in 0..num_steps {
            buffer.store_obs(t, &next_obs);
            act(&self.policy, &next_obs, self.device, false, &mut self.rng, &mut act_buf);
            if t == 0 && frame_stack > 1 {
                frames_before = act_buf.frames.before_newest();
            }
            buffer.store_policy(
                t,
                &act_buf.discrete,
                &act_buf.continuous,
                &act_buf.log_probs,
                &act_buf.values,
            );
            let step = env.step(act_buf.actions(kind))?;
            let k = t * num_envs;
            trunc_rows.clear();
            for i in 0..num_envs {
                if !step.rewards[i].is_finite() {
                    return Err(RlError::NonFinite {
                        iteration: self.iteration + 1,
                        quantity: format!("the reward of env {i} at rollout step {t}"),
                        value: step.rewards[i] as f64,
                        hint: "the reward function returned NaN or infinity".into(),
                    });
                }
                buffer.rewards[k + i] = step.rewards[i];
                buffer.dones[k + i] = step.terminated[i] || step.truncated[i];
                if step.truncated[i] && !step.terminated[i] {
                    trunc_rows.push(i);
                }
            }
            // Scaled before the bootstrap below, which is already in the critic's (scaled) units.
            if cfg.normalize_reward {
                let (rewards, dones) = (&mut buffer.rewards[k..k + num_envs], &buffer.dones[k..k + num_envs]);
                self.reward_scaler.scale(rewards, dones, cfg.gamma);
            }
            // Truncation bootstrap (SB3): r += γ·V(final_obs); the step stays done for GAE.
            if !trunc_rows.is_empty() {
                let mut fin = ObsBatch::zeros(&self.obs_spec, trunc_rows.len());
                for (j, &i) in trunc_rows.iter().enumerate() {
                    fin.copy_row_from(j, &step.final_obs, i);
                }
                // The critic judges the final observation with the env's memory and frames.
                let rows: Vec<i64> = trunc_rows.iter().map(|&i| i as i64).collect();
                let memory = recurrent.map(|h| {
                    let index = Tensor::from_slice(&rows).to_device(self.device);
                    act_buf.memory(num_envs, h, self.device).index_select(0, &index)
                });
                let fin = act_buf
                    .frames
                    .peek(frame_stack, &rows, ObsTensors::from_batch(&fin, self.device));
                let v = self.values(&fin, memory)?;
                for (j, &i) in trunc_rows.iter().enumerate() {
                    buffer.rewards[k + i] += cfg.gamma * v[j];
                }
            }
            dones.copy_from_slice(&buffer.dones[k..k + num_envs]);
            act_buf.episode_starts(&dones);
            for e in &step.finished {
                episodes += 1;
                self.window.push(WindowEpisode::from(e), cfg.stats_window);
            }
            next_obs.f32_data.copy_from_slice(&step.obs.f32_data);
            next_obs.u8_data.copy_from_slice(&step.obs.u8_data);
        }
        self.global_step += (num_steps * num_envs) as u64;
        // Tail bootstrap V(s_T).
        let memory = recurrent.map(|h| act_buf.memory(num_envs, h, self.device));
        let next = act_buf
            .frames
            .peek(frame_stack, &all_rows, ObsTensors::from_batch(&next_obs, self.device));
        let last_values = self.values(&next, memory)?;
        self.next_obs = Some(next_obs);
        self.act_buf = act_buf;
        Ok(Rollout {
            buffer,
            initial_memory,
            frames_before,
            last_values,
            episodes,
            steps: num_steps * num_envs,
        })
    }

    /// V(obs) per row (stacked for a frame-stacking policy), no grad; a recurrent critic
    /// from `memory` `[rows, hidden]`.
    fn values(&self, t: &ObsTensors, memory: Option<Tensor>) -> Result<Vec<f32>, RlError> {
        let v = tch::no_grad(|| match &memory {
            None => self.policy.value(t),
            Some(m) => {
                let starts = Tensor::zeros([t.len()], (Kind::Float, self.device));
                self.policy.forward_sequence(t, m, &starts, 1).0.value
            }
        });
        Ok(Vec::<f32>::try_from(v.to_device(tch::Device::Cpu))?)
    }

    /// Step 2: GAE over the rollout and the minibatch tensors; gives the buffer back for the
    /// next iteration. Returns the batch and the critic's explained variance.
    fn advantages_and_batch(&mut self, rollout: Rollout) -> (RolloutBatch, f64) {
        let cfg = &self.config.ppo;
        let buffer = rollout.buffer;
        let (advantages, returns) = compute_gae(
            &buffer.rewards,
            &buffer.values,
            &buffer.dones,
            &rollout.last_values,
            cfg.gamma,
            cfg.gae_lambda,
        );
        let explained_variance = explained_variance(&buffer.values, &returns);
        let mut batch = buffer.to_batch(&advantages, &returns, self.device);
        batch.initial_memory = rollout.initial_memory;
        if let Some(before) = rollout.frames_before {
            // Storage: the k − 1 frames before the rollout (frame-major), then its rows.
            let k = self.policy.frame_stack();
            let n = buffer.num_envs as i64;
            let frame_major = |t: &Tensor| {
                let len = t.size()[1] / (k as i64 - 1);
                t.view([n, k as i64 - 1, len])
                    .transpose(0, 1)
                    .reshape([(k as i64 - 1) * n, len])
            };
            batch.obs = ObsTensors {
                f32: Tensor::cat(&[frame_major(&before.f32), batch.obs.f32.shallow_clone()], 0),
                u8: Tensor::cat(&[frame_major(&before.u8), batch.obs.u8.shallow_clone()], 0),
            };
            let index = crate::frames::stack_index(buffer.num_steps, buffer.num_envs, k, &buffer.episode_start_rows());
            batch.frame_index = Some(Tensor::from_slice(&index).view([-1, k as i64]).to_device(self.device));
        }
        self.buffer = Some(buffer);
        (batch, explained_variance)
    }

    /// Step 3: the PPO update, undone as a whole when any loss, gradient or weight turns
    /// non-finite, so the trainer holds the last good weights when the error reaches the
    /// caller. `ent_coef` is the iteration's entropy coefficient (`PpoConfig::ent_coef_at`).
    fn guarded_update(&mut self, batch: &RolloutBatch, ent_coef: f64) -> Result<(Vec<GradStepStats>, usize), RlError> {
        let before = self.optimizer.snapshot();
        let updated = self
            .update(batch, ent_coef)
            .and_then(|r| match self.optimizer.first_non_finite_parameter() {
                None => Ok(r),
                Some(name) => Err(RlError::NonFinite {
                    iteration: self.iteration + 1,
                    quantity: format!("network parameter '{name}' after the update"),
                    value: f64::NAN,
                    hint: format!(
                        "the update overflowed the weights: ppo.learning_rate = {} is too large",
                        self.config.ppo.learning_rate
                    ),
                }),
            });
        let (steps, epochs_run) = match updated {
            Ok(r) => r,
            Err(e) => {
                self.optimizer.restore(&before);
                return Err(e);
            }
        };
        Ok((steps, epochs_run))
    }

    /// An error naming the iteration, `quantity` and the likely cause when `value` is not
    /// finite.
    fn guard_finite(&self, quantity: &str, value: f64) -> Result<(), RlError> {
        if value.is_finite() {
            return Ok(());
        }
        let lr = self.config.ppo.learning_rate;
        let hint = if lr > 1e-2 {
            format!(
                "ppo.learning_rate = {lr} is far above PPO's usual range (1e-5 ..= 1e-3; the paper uses \
                 3e-4): lower it"
            )
        } else {
            "rewards or returns too large for the network (check the reward function's scale), or \
             too large a step: lower ppo.learning_rate or ppo.max_grad_norm"
                .to_string()
        };
        Err(RlError::NonFinite {
            iteration: self.iteration + 1,
            quantity: quantity.to_string(),
            value,
            hint,
        })
    }

    /// `epochs` passes of shuffled minibatches over the rollout (paper Algorithm 1, CleanRL's
    /// update loop). Returns every gradient step's stats and the epochs run.
    fn update(&mut self, b: &RolloutBatch, ent_coef: f64) -> Result<(Vec<GradStepStats>, usize), RlError> {
        let cfg = &self.config.ppo;
        let batch_size = b.log_probs.size()[0] as usize;
        let recurrent = b.initial_memory.is_some();
        // Feed-forward: shuffled rows. Recurrent: shuffled envs, each minibatch whole env
        // sequences (CleanRL's recurrent PPO), replayed from the rollout's initial memory.
        let mut b_inds: Vec<i64> = if recurrent {
            (0..b.num_envs as i64).collect()
        } else {
            (0..batch_size as i64).collect()
        };
        let chunk = if recurrent {
            (cfg.minibatch_size / b.num_steps).max(1)
        } else {
            cfg.minibatch_size
        };
        let mut steps = Vec::new();
        let mut epochs_run = 0;
        for _epoch in 0..cfg.epochs {
            epochs_run += 1;
            b_inds.shuffle(&mut self.rng);
            let mut last_kl = 0.0;
            for chosen in b_inds.chunks(chunk) {
                let rows: Vec<i64>;
                let mb: &[i64] = if recurrent {
                    let n = b.num_envs as i64;
                    rows = (0..b.num_steps as i64)
                        .flat_map(|t| chosen.iter().map(move |&e| t * n + e))
                        .collect();
                    &rows
                } else {
                    chosen
                };
                let mb_inds = Tensor::from_slice(mb).to_device(self.device);
                let mb_obs = b.minibatch_obs(&mb_inds);
                let mb_actions = b.actions.index_select(0, &mb_inds);
                let (newlogprob, entropy, newvalue) = match &b.initial_memory {
                    Some(memory) => {
                        let envs = Tensor::from_slice(chosen).to_device(self.device);
                        let (out, _) = self.policy.forward_sequence(
                            &mb_obs,
                            &memory.index_select(0, &envs),
                            &b.starts.index_select(0, &mb_inds),
                            b.num_steps as i64,
                        );
                        let (logp, entropy) = self.policy.log_prob_entropy(&out.dist, &mb_actions);
                        (logp, entropy, out.value)
                    }
                    None => self.policy.evaluate_actions(&mb_obs, &mb_actions),
                };
                let logratio = newlogprob - b.log_probs.index_select(0, &mb_inds);
                let ratio = logratio.exp();
                let (kl, clipfrac) = tch::no_grad(|| {
                    let kl = approx_kl(&logratio).double_value(&[]);
                    let cf = (&ratio - 1.0)
                        .abs()
                        .gt(cfg.clip_range)
                        .to_kind(Kind::Float)
                        .mean(Kind::Float)
                        .double_value(&[]);
                    (kl, cf)
                });
                let mut mb_advantages = b.advantages.index_select(0, &mb_inds);
                if cfg.normalize_advantage && mb.len() > 1 {
                    mb_advantages =
                        (&mb_advantages - mb_advantages.mean(Kind::Float)) / (mb_advantages.std(true) + 1e-8);
                }
                // Policy loss.
                let pg_loss = clipped_surrogate_loss(&ratio, &mb_advantages, cfg.clip_range);
                // Value loss.
                let v_clip = cfg.clip_value_loss.then_some(cfg.clip_range);
                let v_loss = value_loss(
                    &newvalue,
                    &b.values.index_select(0, &mb_inds),
                    &b.returns.index_select(0, &mb_inds),
                    v_clip,
                );
                let entropy_loss = entropy.mean(Kind::Float);
                let loss = &pg_loss - &entropy_loss * ent_coef + &v_loss * cfg.vf_coef;
                let stats = GradStepStats {
                    policy_gradient_loss: pg_loss.double_value(&[]),
                    value_loss: v_loss.double_value(&[]),
                    entropy_loss: -entropy_loss.double_value(&[]),
                    loss: loss.double_value(&[]),
                    approx_kl: kl,
                    clip_fraction: clipfrac,
                    grad_norm: 0.0,
                };
                // The non-finite guard: a NaN or infinity in the loss or the gradients stops
                // the run before the update touches the weights (nothing is saved after it).
                self.guard_finite("loss", stats.loss)?;

                self.optimizer.zero_grad();
                loss.backward();
                if crate::fault::hit("nan_gradient") {
                    self.optimizer.poison_first_gradient();
                }
                let grad_norm = self.optimizer.clip_grad_norm(cfg.max_grad_norm);
                self.guard_finite("gradient norm", grad_norm)?;
                self.optimizer.step();

                last_kl = kl;
                steps.push(GradStepStats { grad_norm, ..stats });
            }
            if let Some(target) = cfg.target_kl {
                if last_kl > target {
                    break;
                }
            }
        }
        Ok((steps, epochs_run))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(v: &[f32]) -> Tensor {
        Tensor::from_slice(v)
    }

    #[test]
    fn surrogate_at_the_clip_edges() {
        let clip = 0.2;
        // A > 0: the ratio's gain is capped at 1 + ε; below 1 − ε it is not clipped (pessimism).
        let l = |r: f32, a: f32| clipped_surrogate_loss(&t(&[r]), &t(&[a]), clip).double_value(&[]);
        assert!((l(1.5, 1.0) - -1.2).abs() < 1e-6);
        assert!((l(1.2, 1.0) - -1.2).abs() < 1e-6);
        assert!((l(1.1, 1.0) - -1.1).abs() < 1e-6);
        assert!((l(0.5, 1.0) - -0.5).abs() < 1e-6);
        // A < 0: capped at 1 − ε from below, unclipped above.
        assert!((l(0.5, -1.0) - 0.8).abs() < 1e-6);
        assert!((l(1.5, -1.0) - 1.5).abs() < 1e-6);
        // Gradient is zero beyond the clip in the helped direction.
        let r = t(&[1.5]).set_requires_grad(true);
        clipped_surrogate_loss(&r, &t(&[1.0]), clip).backward();
        assert_eq!(r.grad().double_value(&[0]), 0.0);
        let r = t(&[1.1]).set_requires_grad(true);
        clipped_surrogate_loss(&r, &t(&[1.0]), clip).backward();
        assert!((r.grad().double_value(&[0]) - -1.0).abs() < 1e-6);
    }

    #[test]
    fn value_loss_clipping() {
        // old 0, new 1, return 1: unclipped error 0, clipped (0.2 − 1)² = 0.64 → ½·0.64.
        let v = value_loss(&t(&[1.0]), &t(&[0.0]), &t(&[1.0]), Some(0.2)).double_value(&[]);
        assert!((v - 0.32).abs() < 1e-6);
        // Inside the clip range both agree: ½·(0.1 − 1)².
        let v = value_loss(&t(&[0.1]), &t(&[0.0]), &t(&[1.0]), Some(0.2)).double_value(&[]);
        assert!((v - 0.405).abs() < 1e-6);
        let v = value_loss(&t(&[1.0]), &t(&[0.0]), &t(&[1.0]), None).double_value(&[]);
        assert_eq!(v, 0.0);
    }

    #[test]
    fn kl_and_explained_variance() {
        // r = 2: (2 − 1) − ln 2 = 0.3068528; r = 1: 0.
        let kl = approx_kl(&t(&[2f32.ln(), 0.0])).double_value(&[]);
        assert!((kl - 0.3068528 / 2.0).abs() < 1e-6);
        assert!((explained_variance(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]) - 1.0).abs() < 1e-12);
        // ŷ = 0: Var(y − 0)/Var(y) = 1 → 0.
        assert!(explained_variance(&[0.0, 0.0], &[1.0, 3.0]).abs() < 1e-12);
        // y = (1, 3), ŷ = (2, 2): diff (−1, 1), var 1; var y 1 → 0. ŷ = (1.5, 2.5): var diff 0.25 → 0.75.
        assert!((explained_variance(&[1.5, 2.5], &[1.0, 3.0]) - 0.75).abs() < 1e-12);
        assert!(explained_variance(&[1.0, 2.0], &[2.0, 2.0]).is_nan());
    }
}

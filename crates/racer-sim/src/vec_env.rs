//! N independent DeepRacer environments stepped in parallel: the simulator's
//! [`VectorEnv`] implementation.
//!
//! Envs are split into one contiguous group per worker thread; each group writes straight
//! into its rows of the shared batch buffers, so a step allocates no observation memory.
//! Every env owns its RNG (seeded from `(seed, index)`), so results are bit-identical
//! whatever the thread count.

use crate::car::Command;
use crate::config::EnvConfig;
use crate::env::{EnvBuildError, EnvShared, RacerEnv};
use crate::vector::{
    check_action_batch, ActionSpec, Actions, EnvError, EpisodeSummary, ObsBatch, ObsSpec, StepBatch, VectorEnv,
};
use std::sync::{Arc, Mutex};

/// A vector of [`RacerEnv`]s with same-step auto-reset.
pub struct VecEnv {
    envs: Vec<RacerEnv>,
    shared: Arc<EnvShared>,
    action_spec: ActionSpec,
    batch: StepBatch,
    commands: Vec<Command>,
    pool: Option<rayon::ThreadPool>,
    threads: usize,
    autoreset: bool,
    /// `running[i]`: env i is stepped. Only auto-reset off clears it (an ended episode holds
    /// its final state); a reset sets it again.
    running: Vec<bool>,
    /// The envs whose steps are seen from inside the step ([`VecEnv::tap_env`]).
    taps: Vec<TappedEnv>,
}

/// One env's row of a batch's observation buffers.
#[derive(Debug, Clone, Copy)]
pub struct EnvObs<'a> {
    pub f32_data: &'a [f32],
    pub u8_data: &'a [u8],
}

/// Sees one env of a [`VecEnv`] from inside its step, so that what it records needs no
/// second simulator and no copy of the batch: a sim trace ([`crate::trace::SimTrace`]), a
/// live view's frames. Called on the stepping thread, after the env's reward, in env order:
/// keep it cheap (the step waits for it).
pub trait EnvTap: Send {
    /// A new episode began in `env` (a reset, or an auto-reset in the same step);
    /// `obs` is its first observation.
    fn episode_started(&mut self, env: &RacerEnv, obs: EnvObs<'_>);
    /// `env` took a step: `action` is the discrete action index (−1: a continuous action or
    /// a scripted command), `done` that the episode ended at it, `obs` the step's
    /// observation (the episode's last, before any auto-reset).
    fn stepped(&mut self, env: &RacerEnv, action: i64, done: bool, obs: EnvObs<'_>);
}

/// A tap and the env it sees.
struct TappedEnv {
    env: usize,
    /// The discrete action of its last step (−1: continuous, or a scripted command).
    action: i64,
    tap: Arc<Mutex<dyn EnvTap>>,
}

impl TappedEnv {
    fn tap(&self) -> std::sync::MutexGuard<'_, dyn EnvTap + 'static> {
        // A panic while holding the lock leaves a tap's records, not broken invariants:
        // keep going.
        self.tap.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl VecEnv {
    /// `num_envs` envs of `cfg`, seeded from `seed`, stepped on `threads` worker threads
    /// (`None`: one per core, at most one per env).
    /// With `extra_world_names`, the envs split over the tracks
    /// ([`EnvConfig::extra_world_names`]).
    /// Built-in rewards only; a reward file needs [`VecEnv::with_provider`].
    pub fn new(cfg: &EnvConfig, num_envs: usize, seed: u64, threads: Option<usize>) -> Result<Self, EnvBuildError> {
        Self::with_provider(cfg, &crate::reward::BuiltInRewards, num_envs, seed, threads)
    }

    /// Like [`VecEnv::new`], with reward files loaded by `rewards`.
    pub fn with_provider(
        cfg: &EnvConfig,
        rewards: &dyn crate::reward::RewardProvider,
        num_envs: usize,
        seed: u64,
        threads: Option<usize>,
    ) -> Result<Self, EnvBuildError> {
        let tracks = EnvShared::new_per_track(cfg, rewards)?;
        Ok(Self::from_track_set(tracks, num_envs, seed, threads))
    }

    /// Like [`VecEnv::new`] with an already-built [`EnvShared`] (to share a camera texture).
    pub fn from_shared(shared: Arc<EnvShared>, num_envs: usize, seed: u64, threads: Option<usize>) -> Self {
        Self::from_track_set(vec![shared], num_envs, seed, threads)
    }

    /// Like [`VecEnv::new`] with the tracks of [`EnvShared::new_per_track`] already built:
    /// env i drives `tracks[i·k/N]` (contiguous blocks; with more tracks than envs the last
    /// ones go unused). `tracks` must not be empty and must share one observation layout.
    pub fn from_track_set(tracks: Vec<Arc<EnvShared>>, num_envs: usize, seed: u64, threads: Option<usize>) -> Self {
        assert!(!tracks.is_empty(), "VecEnv::from_track_set: no track");
        let num_envs = num_envs.max(1);
        let k = tracks.len();
        let shared = Arc::clone(&tracks[0]);
        let envs = (0..num_envs)
            .map(|i| {
                let track = &tracks[i * k / num_envs];
                debug_assert_eq!(track.obs_spec(), shared.obs_spec());
                RacerEnv::new(Arc::clone(track), seed, i, num_envs)
            })
            .collect();
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = threads.unwrap_or(cores).clamp(1, num_envs);
        let pool = (threads > 1).then(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("building a thread pool")
        });
        let spec = shared.obs_spec().clone();
        VecEnv {
            action_spec: shared.action_space().spec(),
            batch: StepBatch::new(&spec, num_envs),
            commands: vec![Command::default(); num_envs],
            running: vec![true; num_envs],
            envs,
            shared,
            pool,
            threads,
            autoreset: true,
            taps: Vec::new(),
        }
    }

    /// Lets `tap` see env `env` from now on: each episode's start and every step. With a
    /// [`crate::trace::SimTrace`] this records the env's sim trace (its `prepare` row at each
    /// reset, then one row per step), as `racer train` writes `training-simtrace/`; the live
    /// view taps the same env for its frames. Several taps may see one env.
    pub fn tap_env(&mut self, env: usize, tap: Arc<Mutex<dyn EnvTap>>) {
        assert!(env < self.envs.len(), "tap_env: env {env} of {}", self.envs.len());
        self.taps.push(TappedEnv { env, action: -1, tap });
    }

    /// After env `i` was reset: tell its taps.
    fn tap_reset(&self, i: usize) {
        let (fl, ul) = (self.batch.obs.f32_len, self.batch.obs.u8_len);
        let obs = &self.batch.obs;
        for t in self.taps.iter().filter(|t| t.env == i) {
            t.tap().episode_started(
                &self.envs[i],
                EnvObs {
                    f32_data: &obs.f32_data[i * fl..(i + 1) * fl],
                    u8_data: &obs.u8_data[i * ul..(i + 1) * ul],
                },
            );
        }
    }

    /// The envs, for inspection (traces, pictures).
    pub fn envs(&self) -> &[RacerEnv] {
        &self.envs
    }
    /// The first track's shared state (every track has the same spaces).
    pub fn shared(&self) -> &Arc<EnvShared> {
        &self.shared
    }
    pub fn threads(&self) -> usize {
        self.threads
    }
    /// Whether env `i` is stepped: false once its episode ended with auto-reset off, until
    /// it is reset or resumed.
    pub fn is_running(&self, i: usize) -> bool {
        self.running[i]
    }

    /// Steps env `i` again without a reset: a league race's next lap or a re-placed car
    /// (`RacerEnv::race_next_lap`, `RacerEnv::race_reset`; the caller keeps the observation
    /// `race_reset` writes: the batch's row is rewritten by the next step).
    pub fn resume_env(&mut self, i: usize) {
        self.running[i] = true;
    }

    /// Starts a new episode in env `i` only; with `seed`, reseeds its RNG from `(seed, i)`
    /// and rewinds it to its first start (so a seed always gives the same episode).
    pub fn reset_env(&mut self, i: usize, seed: Option<u64>) {
        let (fl, ul) = (self.batch.obs.f32_len, self.batch.obs.u8_len);
        self.running[i] = true;
        let env = &mut self.envs[i];
        if let Some(seed) = seed {
            env.seed(seed);
            env.rewind();
        }
        let obs = &mut self.batch.obs;
        env.reset(
            &mut obs.f32_data[i * fl..(i + 1) * fl],
            &mut obs.u8_data[i * ul..(i + 1) * ul],
        );
        self.tap_reset(i);
    }

    /// Mutable access to the envs (probing poses).
    pub fn envs_mut(&mut self) -> &mut [RacerEnv] {
        &mut self.envs
    }

    /// The last step's (or reset's) batch.
    pub fn batch(&self) -> &StepBatch {
        &self.batch
    }

    fn decode(&mut self, actions: Actions<'_>) -> Result<(), EnvError> {
        let n = self.envs.len();
        match actions {
            // A scripted driver's commands bypass the action space: one per env.
            Actions::Commands(c) if c.len() != n => {
                return Err(EnvError::ActionBatchSize {
                    got: c.len(),
                    expected: n,
                    num_envs: n,
                    dim: 1,
                })
            }
            Actions::Commands(_) => {}
            _ => check_action_batch(&self.action_spec, &actions, n)?,
        }
        let space = self.shared.action_space();
        // A held env's row is not read: whatever a driver put there is ignored.
        for i in (0..self.envs.len()).filter(|&i| self.running[i]) {
            self.commands[i] = space.decode_row(&actions, i).map_err(|e| EnvError::InvalidAction {
                env: i,
                reason: e.to_string(),
            })?;
        }
        for t in &mut self.taps {
            t.action = match actions {
                Actions::Discrete(a) => a[t.env],
                Actions::Continuous(_) | Actions::Commands(_) => -1,
            };
        }
        Ok(())
    }

    /// Steps every env: the physics, sensors and observations in parallel (one contiguous
    /// group of envs per worker), then the rewards and auto-resets on this thread, in env
    /// order. On a reward failure the lowest failing env is reported.
    fn run_step(&mut self) -> Result<(), EnvError> {
        let groups = self.threads;
        let n = self.envs.len();
        let per = n.div_ceil(groups);
        let (fl, ul) = (self.batch.obs.f32_len, self.batch.obs.u8_len);
        let b = &mut self.batch;
        let work = Work {
            envs: &mut self.envs,
            running: &self.running,
            commands: &self.commands,
            obs_f32: &mut b.obs.f32_data,
            obs_u8: &mut b.obs.u8_data,
        };
        match &self.pool {
            None => work.advance(fl, ul),
            Some(pool) => pool.scope(|s| {
                let mut rest = work;
                while !rest.envs.is_empty() {
                    let take = per.min(rest.envs.len());
                    let (head, tail) = rest.split(take, fl, ul);
                    rest = tail;
                    s.spawn(move |_| head.advance(fl, ul));
                }
            }),
        }
        b.finished.clear();
        for (k, env) in self.envs.iter_mut().enumerate() {
            if !self.running[k] {
                // Held at the end of its episode: nothing happened to it.
                b.rewards[k] = 0.0;
                continue;
            }
            let out = env.score().map_err(|f| EnvError::Reward(Box::new(f)))?;
            b.rewards[k] = out.reward as f32;
            b.terminated[k] = out.terminated();
            b.truncated[k] = out.truncated();
            let taps = || self.taps.iter().filter(move |t| t.env == k);
            for t in taps() {
                let obs = EnvObs {
                    f32_data: &b.obs.f32_data[k * fl..(k + 1) * fl],
                    u8_data: &b.obs.u8_data[k * ul..(k + 1) * ul],
                };
                t.tap().stepped(env, t.action, out.status.is_done(), obs);
            }
            if out.status.is_done() {
                b.finished.push(EpisodeSummary {
                    env_index: k,
                    episode_return: env.episode_return(),
                    length: env.params().steps as u64,
                    terminated: out.terminated(),
                    metrics: env.episode_metrics(),
                });
                let (of, ou) = (
                    &mut b.obs.f32_data[k * fl..(k + 1) * fl],
                    &mut b.obs.u8_data[k * ul..(k + 1) * ul],
                );
                b.final_obs.f32_data[k * fl..(k + 1) * fl].copy_from_slice(of);
                b.final_obs.u8_data[k * ul..(k + 1) * ul].copy_from_slice(ou);
                if self.autoreset {
                    env.reset(of, ou);
                    for t in taps() {
                        let obs = EnvObs {
                            f32_data: of,
                            u8_data: ou,
                        };
                        t.tap().episode_started(env, obs);
                    }
                } else {
                    self.running[k] = false;
                }
            }
        }
        Ok(())
    }
}

/// A contiguous group of envs and their observation rows.
struct Work<'a> {
    envs: &'a mut [RacerEnv],
    running: &'a [bool],
    commands: &'a [Command],
    obs_f32: &'a mut [f32],
    obs_u8: &'a mut [u8],
}

impl<'a> Work<'a> {
    /// Splits off the first `k` envs.
    fn split(self, k: usize, fl: usize, ul: usize) -> (Work<'a>, Work<'a>) {
        let (e0, e1) = self.envs.split_at_mut(k);
        let (r0, r1) = self.running.split_at(k);
        let (c0, c1) = self.commands.split_at(k);
        let (of0, of1) = self.obs_f32.split_at_mut(k * fl);
        let (ou0, ou1) = self.obs_u8.split_at_mut(k * ul);
        (
            Work {
                envs: e0,
                running: r0,
                commands: c0,
                obs_f32: of0,
                obs_u8: ou0,
            },
            Work {
                envs: e1,
                running: r1,
                commands: c1,
                obs_f32: of1,
                obs_u8: ou1,
            },
        )
    }

    fn advance(self, fl: usize, ul: usize) {
        for (k, env) in self.envs.iter_mut().enumerate() {
            if !self.running[k] {
                continue;
            }
            env.advance(
                self.commands[k],
                &mut self.obs_f32[k * fl..(k + 1) * fl],
                &mut self.obs_u8[k * ul..(k + 1) * ul],
            );
        }
    }
}

impl VectorEnv for VecEnv {
    fn num_envs(&self) -> usize {
        self.envs.len()
    }
    fn observation_spec(&self) -> &ObsSpec {
        self.shared.obs_spec()
    }
    fn action_spec(&self) -> &ActionSpec {
        &self.action_spec
    }
    fn reset(&mut self, seed: u64) -> &ObsBatch {
        let (fl, ul) = (self.batch.obs.f32_len, self.batch.obs.u8_len);
        for (i, env) in self.envs.iter_mut().enumerate() {
            env.seed(seed);
            let obs = &mut self.batch.obs;
            env.reset(
                &mut obs.f32_data[i * fl..(i + 1) * fl],
                &mut obs.u8_data[i * ul..(i + 1) * ul],
            );
        }
        self.batch.rewards.fill(0.0);
        self.batch.terminated.fill(false);
        self.batch.truncated.fill(false);
        self.batch.finished.clear();
        self.running.fill(true);
        // Each tapped env once: tap_reset tells every tap of that env (a trainer taps env 0
        // with both its sim trace and the live view).
        let mut tapped: Vec<usize> = self.taps.iter().map(|t| t.env).collect();
        tapped.sort_unstable();
        tapped.dedup();
        for i in tapped {
            self.tap_reset(i);
        }
        &self.batch.obs
    }
    fn step(&mut self, actions: Actions<'_>) -> Result<&StepBatch, EnvError> {
        self.decode(actions)?;
        self.run_step()?;
        Ok(&self.batch)
    }
    /// Same-step auto-reset (the default): an env whose episode ended is reset in the same
    /// step, its last observation kept in `final_obs`. Off, the env holds its final state
    /// (and params, for inspection) and is not stepped until [`VecEnv::reset_env`] or
    /// [`VecEnv::resume_env`]; its batch rows keep the step it ended in, with reward 0.
    fn set_autoreset(&mut self, on: bool) -> bool {
        self.autoreset = on;
        true
    }
}

/// A sim trace records the env it taps: its `prepare` row at each reset, then a row a step.
impl EnvTap for crate::trace::SimTrace {
    fn episode_started(&mut self, env: &RacerEnv, _obs: EnvObs<'_>) {
        self.start(env.trace_row(-1, false, 0.0));
    }
    fn stepped(&mut self, env: &RacerEnv, action: i64, done: bool, _obs: EnvObs<'_>) {
        self.step(env.trace_row(action, done, 0.0));
    }
}

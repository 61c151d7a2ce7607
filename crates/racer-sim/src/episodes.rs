//! The one episode runner: a [`Driver`] drives a [`VectorEnv`] until a number of episodes
//! have ended, and an [`Observer`] sees every step.
//!
//! Every place that drives finished episodes goes through [`run_episodes`]: training-time
//! evaluation and `racer_rl::eval::evaluate`, the final evaluation and `racer eval`, `racer
//! race` (its resets and laps are an observer that continues the episode), `racer video` (an
//! observer that films it), the Python `Trainer.evaluate`, and the scripted pure-pursuit
//! driver (`driver::drive_episode`, `racer drive`), which reads each car's state from the env
//! and commands it in degrees and m/s ([`Actions::Commands`]). Rollouts for learning are not
//! episodes (they stop after a number of steps, mid-episode) and stay in the learner.
//!
//! **Counting** (as SB3's `evaluate_policy`): env i contributes at most ⌈episodes / N⌉
//! episodes, the first ones it finishes, so short episodes are not over-counted. When each
//! env owes one episode and the env supports it, auto-reset is turned off for the run: an
//! env that is done holds its final state (an observer can read how it ended) and is not
//! stepped again, so nothing is simulated that is not counted.

use crate::vector::{Actions, EnvError, EpisodeSummary, ObsBatch, VectorEnv};

/// Chooses the actions of every env of an `E`: a trained policy (from the observations
/// alone, for any env), the pure-pursuit driver (from each car's state in a
/// [`VecEnv`](crate::vec_env::VecEnv)), a scripted test driver.
pub trait Driver<E: ?Sized> {
    /// The actions of every env, whose observations are the rows of `obs`. Rows of envs
    /// that are held (done, auto-reset off) are stale; the env ignores their actions.
    fn act(&mut self, env: &E, obs: &ObsBatch) -> Actions<'_>;
    /// `done[i]`: env i's episode ended at the step just taken (a driver with memory, such
    /// as a frame stack or a GRU, forgets that env). Not called for an episode an observer
    /// continues.
    fn episodes_ended(&mut self, _done: &[bool]) {}
}

/// What happens to an episode that just ended (see [`Observer::on_episode_end`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AtEpisodeEnd {
    /// It is one of the run's episodes.
    Count,
    /// The observer re-armed the env (a league race's next lap or a reset with a penalty):
    /// the same episode goes on.
    Continue,
}

/// An error of an observer (writing a trace, a frame, ...).
pub type ObserverError = Box<dyn std::error::Error + Send + Sync>;

/// Sees a run's steps: traces, GIF frames, per-episode results, race rules. Every method
/// has a default that does nothing, so `()` observes nothing.
pub trait Observer<E: ?Sized> {
    /// After the reset that starts the run.
    fn on_reset(&mut self, _env: &E, _obs: &ObsBatch) -> Result<(), ObserverError> {
        Ok(())
    }
    /// After every step, before any episode that ended in it is counted (a [`VecEnv`]'s
    /// step is `env.batch()`).
    ///
    /// [`VecEnv`]: crate::vec_env::VecEnv
    fn on_step(&mut self, _env: &E) -> Result<(), ObserverError> {
        Ok(())
    }
    /// An episode of env `summary.env_index` ended and is still owed to the run. With
    /// auto-reset off the env holds its final state; `obs` is the batch the driver reads
    /// next (an observer that continues the episode writes the env's new observation there).
    fn on_episode_end(
        &mut self,
        _env: &mut E,
        _summary: &EpisodeSummary,
        _obs: &mut ObsBatch,
    ) -> Result<AtEpisodeEnd, ObserverError> {
        Ok(AtEpisodeEnd::Count)
    }
    /// Checked after every step: true ends the run now (a race's time or reset limit).
    fn should_stop(&self) -> bool {
        false
    }
}

impl<E: ?Sized> Observer<E> for () {}

/// How many episodes to run, from which seed, for how long at most.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpisodePlan {
    /// Episodes to collect, over all envs.
    pub episodes: usize,
    /// The seed of the env's reset that starts the run.
    pub seed: u64,
    /// The run stops after this many vector steps even if episodes are missing (an env
    /// whose episodes never end; a video's length).
    pub max_steps: u64,
}

impl EpisodePlan {
    /// The runner's default step limit: far beyond any episode's own cap.
    pub const MAX_STEPS: u64 = 10_000_000;

    /// `episodes` episodes after `reset(seed)`, with the default step limit.
    pub fn new(episodes: usize, seed: u64) -> Self {
        EpisodePlan {
            episodes,
            seed,
            max_steps: Self::MAX_STEPS,
        }
    }
}

/// Why a run stopped early.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Env(#[from] EnvError),
    #[error("{0}")]
    Observer(ObserverError),
}

/// Resets `env` with `plan.seed`, then lets `driver` drive it until `plan.episodes`
/// episodes have ended (see the module docs for how they are counted), the step limit is
/// reached or the observer stops the run. Returns the counted episodes in the order they
/// ended (envs in index order within a step).
pub fn run_episodes<E: VectorEnv + ?Sized>(
    env: &mut E,
    driver: &mut dyn Driver<E>,
    plan: &EpisodePlan,
    observer: &mut dyn Observer<E>,
) -> Result<Vec<EpisodeSummary>, RunError> {
    let n = env.num_envs().max(1);
    let quota = plan.episodes.div_ceil(n);
    let held = quota == 1 && env.set_autoreset(false);
    let result = drive(env, driver, plan, observer, quota);
    if held {
        env.set_autoreset(true);
    }
    result
}

fn drive<E: VectorEnv + ?Sized>(
    env: &mut E,
    driver: &mut dyn Driver<E>,
    plan: &EpisodePlan,
    observer: &mut dyn Observer<E>,
    quota: usize,
) -> Result<Vec<EpisodeSummary>, RunError> {
    let n = env.num_envs();
    let mut counts = vec![0usize; n];
    let mut done = vec![false; n];
    let mut counted = Vec::with_capacity(plan.episodes);
    let mut obs = env.reset(plan.seed).clone();
    observer.on_reset(env, &obs).map_err(RunError::Observer)?;
    let mut steps = 0u64;
    while counted.len() < plan.episodes && steps < plan.max_steps {
        let step = env.step(driver.act(env, &obs))?;
        steps += 1;
        obs.f32_data.copy_from_slice(&step.obs.f32_data);
        obs.u8_data.copy_from_slice(&step.obs.u8_data);
        let ended = step.finished.clone();
        observer.on_step(env).map_err(RunError::Observer)?;
        done.fill(false);
        for e in ended {
            let i = e.env_index;
            done[i] = true;
            if counts[i] >= quota || counted.len() >= plan.episodes {
                continue;
            }
            match observer.on_episode_end(env, &e, &mut obs).map_err(RunError::Observer)? {
                AtEpisodeEnd::Count => {
                    counts[i] += 1;
                    counted.push(e);
                }
                AtEpisodeEnd::Continue => done[i] = false,
            }
        }
        driver.episodes_ended(&done);
        if observer.should_stop() {
            break;
        }
    }
    Ok(counted)
}

//! Memory: on a task whose answer depends on an observation several steps back
//! (`CueRecall`), PPO with a GRU, or with a frame stack long enough to hold the cue, learns to
//! answer right; the same PPO with the single-frame feed-forward policy cannot do better than
//! chance, whatever it trains on.

use racer_rl::envs::CueRecall;
use racer_rl::policy::PolicyConfig;
use racer_rl::{evaluate, DeviceChoice, PpoConfig, Trainer, TrainerConfig};
use racer_sim::VectorEnv;

/// libtorch's random generator (initial weights) is global to the process: tests that train
/// take this lock so that each one's weights come from its own seed alone.
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

const ENVS: usize = 8;
/// Blank steps between the cue and the answer.
const DELAY: usize = 3;
const ITERATIONS: u64 = 40;

fn config(gru_hidden: i64) -> TrainerConfig {
    stacked_config(gru_hidden, 1)
}

fn stacked_config(gru_hidden: i64, frame_stack: usize) -> TrainerConfig {
    TrainerConfig {
        ppo: PpoConfig {
            rollout_steps: ENVS * 64,
            // Two whole env sequences per minibatch for the recurrent policy.
            minibatch_size: 128,
            epochs: 4,
            learning_rate: 1e-3,
            gamma: 0.99,
            gae_lambda: 0.95,
            ent_coef: 0.01,
            total_iterations: ITERATIONS,
            target_kl: None,
            ..PpoConfig::default()
        },
        policy: PolicyConfig {
            mlp_hidden: vec![32],
            head_hidden: vec![32],
            gru_hidden,
            frame_stack,
            ..PolicyConfig::default()
        },
        seed: std::env::var("RACER_MEMORY_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(3),
        device: DeviceChoice::Cpu,
    }
}

/// Trains on cue recall and returns the share of right answers over 200 deterministic
/// evaluation episodes.
fn trained_accuracy(gru_hidden: i64, frame_stack: usize) -> f64 {
    let _rng = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::set_num_threads(1);
    let mut env = CueRecall::new(ENVS, DELAY);
    let cfg = stacked_config(gru_hidden, frame_stack);
    let mut trainer = Trainer::new(cfg, env.observation_spec(), env.action_spec()).unwrap();
    for _ in 0..ITERATIONS {
        trainer.train_iteration(&mut env).unwrap();
    }
    let mut eval_env = CueRecall::new(ENVS, DELAY);
    let stats = evaluate(trainer.policy(), trainer.device(), &mut eval_env, 200, 99, true).unwrap();
    let correct = stats
        .metric_means
        .iter()
        .find(|(n, _)| n == "correct")
        .map(|(_, v)| *v)
        .unwrap();
    println!(
        "gru_hidden {gru_hidden}, frame_stack {frame_stack}: {correct:.3} right over {} episodes",
        stats.episodes
    );
    correct
}

/// Seeds 1–16 each learn to 1.000 run alone (RACER_MEMORY_SEED=s), the feed-forward policy
/// 0.480 on seed 3.
#[test]
fn a_gru_policy_remembers_what_a_feed_forward_one_cannot() {
    let recurrent = trained_accuracy(32, 1);
    let feed_forward = trained_accuracy(0, 1);
    // A policy of the answer step's observation alone gives one answer to both cues: half
    // right in expectation (200 episodes: 0.5 ± 0.035 per standard deviation).
    assert!(feed_forward < 0.65, "feed-forward {feed_forward}");
    assert!(recurrent >= 0.95, "recurrent {recurrent}, feed-forward {feed_forward}");
}

/// The update replays each env's sequence from the rollout's initial memory, with the memory
/// cleared where episodes began: before the first gradient step it must reproduce the
/// log-probabilities the rollout acted with, so the first minibatch's ratio is 1 (KL seen:
/// 0 to 1e-9; bound 1e-7). A replay off by one step, or one that forgot a reset, would not:
/// frame stacks that ignore episode starts give 8e-7 on the first iteration, 7e-4 on the
/// second. Checked on the second
/// iteration too, which starts from memory carried over from the first rollout.
#[test]
fn the_recurrent_update_replays_the_rollout_exactly() {
    replays_exactly(16, 1);
}

/// The same for frame stacks: the stacks gathered from the rollout's single frames must be
/// the ones the ring gave the policy when it acted, at episode starts (padding) and across
/// the rollout boundary (the frames before it) — and with a GRU on top.
#[test]
fn frame_stacks_are_gathered_as_they_were_acted_on() {
    replays_exactly(0, 3);
    replays_exactly(16, 4);
}

fn replays_exactly(gru_hidden: i64, frame_stack: usize) {
    let _rng = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::set_num_threads(1);
    let mut env = CueRecall::new(ENVS, DELAY);
    let mut cfg = stacked_config(gru_hidden, frame_stack);
    // 61 steps per env and episodes of 5 steps: each rollout ends inside an episode, so the
    // second one starts from carried-over memory.
    cfg.ppo.rollout_steps = ENVS * 61;
    cfg.ppo.minibatch_size = 61;
    let mut trainer = Trainer::new(cfg, env.observation_spec(), env.action_spec()).unwrap();
    for iteration in 1..=2 {
        let stats = trainer.train_iteration(&mut env).unwrap();
        let first = &stats.steps[0];
        assert!(
            first.approx_kl.abs() < 1e-7 && first.clip_fraction == 0.0,
            "gru {gru_hidden}, stack {frame_stack}, iteration {iteration}: first minibatch kl {} clip fraction {}",
            first.approx_kl,
            first.clip_fraction
        );
    }
}

#[test]
fn a_recurrent_minibatch_must_be_whole_sequences() {
    let _rng = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    let mut env = CueRecall::new(ENVS, DELAY);
    let mut cfg = config(16);
    cfg.ppo.minibatch_size = 100;
    let mut trainer = Trainer::new(cfg, env.observation_spec(), env.action_spec()).unwrap();
    let err = trainer.train_iteration(&mut env).unwrap_err().to_string();
    assert!(err.contains("ppo.minibatch_size = 100") && err.contains("64"), "{err}");
}

/// A stack of 5 frames holds the cue at the answer step (the cue, 3 blank steps, the answer):
/// the feed-forward policy then answers right without any memory of its own.
#[test]
fn a_frame_stack_long_enough_holds_the_cue() {
    let stacked = trained_accuracy(0, DELAY + 2);
    assert!(stacked >= 0.95, "frame_stack {}: {stacked}", DELAY + 2);
}

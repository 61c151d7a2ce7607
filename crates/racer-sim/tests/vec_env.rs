//! The vectorised environment: determinism across thread counts, auto-reset with final
//! observations, the observation layout, and bad actions.

use racer_sim::car::Command;
use racer_sim::config::EnvConfig;
use racer_sim::scenario::RaceType;
use racer_sim::EnvShared;
use racer_sim::VecEnv;
use racer_sim::{Actions, EnvError, VectorEnv};
use rand::{Rng, SeedableRng};

fn run(cfg: &EnvConfig, threads: usize, steps: usize) -> (Vec<u8>, Vec<f32>, Vec<f32>, usize) {
    let mut env = VecEnv::new(cfg, 4, 42, Some(threads)).unwrap();
    env.reset(42);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let mut images = Vec::new();
    let mut lidar = Vec::new();
    let mut rewards = Vec::new();
    let mut episodes = 0;
    for _ in 0..steps {
        let actions: Vec<i64> = (0..4).map(|_| rng.gen_range(0..5)).collect();
        let b = env.step(Actions::Discrete(&actions)).unwrap();
        images.extend_from_slice(&b.obs.u8_data);
        lidar.extend_from_slice(&b.obs.f32_data);
        rewards.extend_from_slice(&b.rewards);
        episodes += b.finished.len();
    }
    (images, lidar, rewards, episodes)
}

#[test]
fn same_seed_same_results_with_one_or_two_threads() {
    let cfg = EnvConfig::default().with_race_type(RaceType::HeadToBot);
    let one = run(&cfg, 1, 120);
    let two = run(&cfg, 2, 120);
    assert!(one.3 > 0, "random driving must end some episodes");
    assert_eq!(one, two);
    // And a different seed gives a different run.
    let mut env = VecEnv::new(&cfg, 4, 43, Some(1)).unwrap();
    let first = env.reset(43).clone();
    let mut env42 = VecEnv::new(&cfg, 4, 42, Some(1)).unwrap();
    assert_ne!(env42.reset(42).f32_data, first.f32_data);
}

#[test]
fn observation_layout_is_the_papers() {
    let env = VecEnv::new(&EnvConfig::default(), 1, 0, Some(1)).unwrap();
    let spec = env.observation_spec();
    assert_eq!(spec.flat_len(), 38_464);
    assert_eq!(spec.parts[0].name, "LIDAR");
    assert_eq!(spec.parts[0].shape, vec![64]);
    assert_eq!(spec.parts[1].name, "STEREO_CAMERAS");
    assert_eq!(spec.parts[1].shape, vec![2, 120, 160]);
}

#[test]
fn finished_episodes_report_final_observation_and_reset() {
    // Steering hard left at 0.6 m/s leaves the road within a few seconds.
    let cfg = EnvConfig::default().for_evaluation();
    let mut env = VecEnv::new(&cfg, 2, 1, Some(2)).unwrap();
    let start = env.reset(1).clone();
    let mut ended = None;
    for step in 0..400 {
        let b = env.step(Actions::Discrete(&[0, 2])).unwrap();
        if b.terminated[0] || b.truncated[0] {
            ended = Some((step, b.clone()));
            break;
        }
    }
    let (step, b) = ended.expect("turning in circles must end the episode");
    assert!(step > 3);
    assert!(b.terminated[0] && !b.truncated[0]);
    let summary = b.finished.iter().find(|s| s.env_index == 0).unwrap();
    let metric = |k: &str| summary.metrics.iter().find(|(n, _)| *n == k).unwrap().1;
    // A tight circle stays on the road: progress falls for 15 steps in a row (reversed).
    assert_eq!(metric("reversed") + metric("off_track"), 1.0, "{summary:?}");
    assert_eq!(metric("completed"), 0.0);
    // Same-step auto-reset: the new observation is the start's again (fixed start in
    // evaluation), the final one is not.
    assert_eq!(b.obs.f32_row(0), start.f32_row(0));
    assert_eq!(b.obs.u8_row(0), start.u8_row(0));
    assert_ne!(b.final_obs.u8_row(0), start.u8_row(0));
    // Env 1 drives straight and is still going.
    assert!(!b.terminated[1] && !b.truncated[1]);
}

#[test]
fn bad_actions_are_errors_not_panics() {
    let mut env = VecEnv::new(&EnvConfig::default(), 2, 0, Some(1)).unwrap();
    env.reset(0);
    let e = env.step(Actions::Discrete(&[0, 5])).unwrap_err();
    assert!(matches!(e, EnvError::InvalidAction { env: 1, .. }), "{e}");
    assert!(e.to_string().contains("out of range"));
    assert!(env.step(Actions::Discrete(&[0])).is_err());
    assert!(env.step(Actions::Continuous(&[0.0; 4])).is_err());
    let cont = EnvConfig {
        action_space: serde_json::from_str(r#"{"steering_angle":{"low":-30,"high":30},"speed":{"low":0.5,"high":1}}"#)
            .unwrap(),
        ..EnvConfig::default()
    };
    let mut c = VecEnv::new(&cont, 2, 0, Some(1)).unwrap();
    c.reset(0);
    assert!(c.step(Actions::Continuous(&[0.0, 0.0, f32::NAN, 0.0])).is_err());
    assert!(c.step(Actions::Continuous(&[0.0, 0.0, 1.0, f32::INFINITY])).is_err());
    assert!(c.step(Actions::Continuous(&[0.0, 0.0, 1.0, 1.0])).is_ok());
}

#[test]
fn scripted_commands_drive_any_action_space_one_per_env() {
    let mut env = VecEnv::new(&EnvConfig::default(), 2, 0, Some(1)).unwrap();
    env.reset(0);
    // 1.5 m/s is outside the paper's discrete space (0.6 m/s only): a command is not decoded.
    let cmd = Command {
        steering_angle_deg: 10.0,
        speed: 1.5,
    };
    env.step(Actions::Commands(&[cmd, cmd])).unwrap();
    for e in env.envs() {
        assert_eq!((e.params().steering_angle, e.params().speed), (10.0, 1.5));
    }
    let e = env.step(Actions::Commands(&[cmd])).unwrap_err();
    assert!(
        matches!(
            e,
            EnvError::ActionBatchSize {
                got: 1,
                expected: 2,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn extra_world_names_split_the_envs_over_the_tracks() {
    let cfg = EnvConfig {
        world_name: "reInvent2019_wide".into(),
        extra_world_names: vec!["Vegas_track".into(), "Oval_track".into()],
        sensor: vec![racer_sim::config::Sensor::Lidar],
        ..EnvConfig::default()
    };
    let mut env = VecEnv::new(&cfg, 6, 1, Some(2)).unwrap();
    let names: Vec<String> = env.envs().iter().map(|e| e.track().name().to_string()).collect();
    // Contiguous blocks of N/k = 2 envs per track, both directions in each block.
    let expect = [
        "reInvent2019_wide",
        "reInvent2019_wide",
        "Vegas_track",
        "Vegas_track",
        "Oval_track",
        "Oval_track",
    ];
    assert_eq!(names, expect);
    // Each env's reward parameters come from its own track: the lengths differ.
    env.reset(1);
    let b = env.step(Actions::Discrete(&[2; 6])).unwrap();
    assert_eq!(b.rewards.len(), 6);
    let lengths: Vec<f64> = env.envs().iter().map(|e| e.track().length()).collect();
    assert!(lengths[0] != lengths[2] && lengths[2] != lengths[4], "{lengths:?}");
    // The same seed gives the same run whatever the thread count.
    let one = run_on(&cfg, 1);
    let two = run_on(&cfg, 2);
    assert_eq!(one, two);
    // A single-track config is unchanged by the new key being empty.
    let single = EnvConfig {
        extra_world_names: vec![],
        ..cfg.clone()
    };
    let names: Vec<String> = VecEnv::new(&single, 3, 1, Some(1))
        .unwrap()
        .envs()
        .iter()
        .map(|e| e.track().name().to_string())
        .collect();
    assert_eq!(names, ["reInvent2019_wide"; 3]);
}

fn run_on(cfg: &EnvConfig, threads: usize) -> Vec<f32> {
    let mut env = VecEnv::new(cfg, 6, 9, Some(threads)).unwrap();
    env.reset(9);
    let mut out = Vec::new();
    for t in 0..60 {
        let a: Vec<i64> = (0..6).map(|i| ((t + i) % 5) as i64).collect();
        let b = env.step(Actions::Discrete(&a)).unwrap();
        out.extend_from_slice(&b.obs.f32_data);
        out.extend_from_slice(&b.rewards);
    }
    out
}

#[test]
fn bad_extra_world_names_are_errors_naming_the_entry() {
    let with = |names: &[&str]| EnvConfig {
        extra_world_names: names.iter().map(|s| s.to_string()).collect(),
        sensor: vec![],
        ..EnvConfig::default()
    };
    let err = |names: &[&str]| match VecEnv::new(&with(names), 4, 0, Some(1)) {
        Ok(_) => panic!("{names:?} should be rejected"),
        Err(e) => e.to_string(),
    };
    let e = err(&["Vegas_track", "no_such_track"]);
    assert!(e.contains("extra_world_names[1]") && e.contains("no_such_track"), "{e}");
    let e = err(&["Vegas_track", "Vegas_track"]);
    assert!(e.contains("extra_world_names[1]") && e.contains("twice"), "{e}");
    let e = err(&["reInvent2019_wide"]);
    assert!(e.contains("extra_world_names[0]") && e.contains("twice"), "{e}");
    let e = err(&[" "]);
    assert!(e.contains("extra_world_names[0]"), "{e}");
}

#[test]
fn a_multi_track_agent_is_evaluated_on_one_of_its_training_tracks() {
    // Evaluating on an extra training track: `world_name` set to it would list it twice
    // unless evaluation drives one track (for_evaluation drops the extra ones).
    let training = EnvConfig {
        world_name: "reInvent2019_wide".into(),
        extra_world_names: vec!["Oval_track".into()],
        sensor: vec![racer_sim::config::Sensor::Lidar],
        ..EnvConfig::default()
    };
    let mut naive = training.clone();
    naive.world_name = "Oval_track".into();
    assert!(EnvShared::new(&naive).is_err());
    let mut cfg = training.clone().for_evaluation();
    cfg.world_name = "Oval_track".into();
    assert!(cfg.extra_world_names.is_empty());
    let shared = EnvShared::new(&cfg).unwrap();
    assert_eq!(shared.track(false).name(), "Oval_track");
}

#[test]
fn the_traced_env_writes_whole_episodes_each_opening_with_prepare() {
    use racer_sim::trace::SimTrace;
    use std::sync::{Arc, Mutex};
    let cfg = EnvConfig {
        sensor: vec![racer_sim::config::Sensor::Lidar],
        ..Default::default()
    };
    let mut env = VecEnv::new(&cfg, 3, 7, Some(2)).unwrap();
    let sink = Arc::new(Mutex::new(SimTrace::default()));
    env.tap_env(1, Arc::clone(&sink) as _);
    env.reset(7);
    let mut ended = 0;
    let mut steps_of_env1 = 0;
    for t in 0..300u64 {
        // Env 1 steers hard left on odd steps: it leaves the track now and then.
        let actions = [2, if t % 2 == 1 { 0 } else { 2 }, 4];
        let b = env.step(Actions::Discrete(&actions)).unwrap();
        steps_of_env1 += 1;
        ended += b.finished.iter().filter(|f| f.env_index == 1).count();
    }
    assert!(ended >= 2, "env 1 must end some episodes, ended {ended}");
    let episodes = sink.lock().unwrap().take_finished();
    assert_eq!(episodes.len(), ended, "one trace episode per ended episode");
    let mut clock = -1.0;
    for (e, rows) in episodes.iter().enumerate() {
        assert_eq!(rows[0].episode_status, "prepare", "episode {e}");
        assert_eq!(
            (rows[0].steps, rows[0].reward, rows[0].action),
            (1, 0.0, -1),
            "episode {e}"
        );
        // The next episode starts at the last time as the file writes it (to the ms).
        assert!(
            rows[0].tstamp >= clock - 5e-4,
            "the clock runs on across episodes, episode {e}"
        );
        for k in 1..rows.len() {
            let r = &rows[k];
            assert_ne!(r.episode_status, "prepare", "episode {e} row {k}");
            assert_eq!(r.steps, rows[k - 1].steps + 1, "episode {e} row {k}");
            assert!(
                r.action == 0 || r.action == 2,
                "env 1's own action, episode {e} row {k}: {}",
                r.action
            );
            assert!(r.tstamp > rows[k - 1].tstamp, "the clock runs on, episode {e} row {k}");
            assert_eq!(r.done, k + 1 == rows.len(), "episode {e} row {k}");
        }
        clock = rows.last().unwrap().tstamp;
    }
    // The open episode is handed out when cut; its rows are the steps since the last end.
    let open = {
        let mut s = sink.lock().unwrap();
        s.cut();
        s.take_finished()
    };
    let traced_steps = episodes.iter().chain(&open).map(|rows| rows.len() - 1).sum::<usize>();
    assert_eq!(traced_steps, steps_of_env1);
}

#[test]
fn a_tap_sees_its_envs_observations_as_the_batch_holds_them() {
    use racer_sim::RacerEnv;
    use racer_sim::{EnvObs, EnvTap};
    use std::sync::{Arc, Mutex};
    /// Copies what it is shown, so the test can compare it with the batch.
    #[derive(Default)]
    struct Copy {
        starts: Vec<(Vec<f32>, Vec<u8>)>,
        steps: Vec<(i64, bool, Vec<f32>, Vec<u8>)>,
    }
    impl EnvTap for Copy {
        fn episode_started(&mut self, _env: &RacerEnv, obs: EnvObs<'_>) {
            self.starts.push((obs.f32_data.to_vec(), obs.u8_data.to_vec()));
        }
        fn stepped(&mut self, _env: &RacerEnv, action: i64, done: bool, obs: EnvObs<'_>) {
            self.steps
                .push((action, done, obs.f32_data.to_vec(), obs.u8_data.to_vec()));
        }
    }
    let mut cfg = EnvConfig::default();
    cfg.camera.width = 8;
    cfg.camera.height = 6;
    let mut env = VecEnv::new(&cfg, 3, 11, Some(2)).unwrap();
    let tap = Arc::new(Mutex::new(Copy::default()));
    env.tap_env(2, Arc::clone(&tap) as _);
    let (fl, ul) = (env.shared().obs_spec().f32_len, env.shared().obs_spec().u8_len);
    let row = |b: &racer_sim::ObsBatch| (b.f32_data[2 * fl..3 * fl].to_vec(), b.u8_data[2 * ul..3 * ul].to_vec());
    let first = row(env.reset(11));
    assert_eq!(tap.lock().unwrap().starts, vec![first]);
    let mut ends = 0;
    for t in 0..200usize {
        let actions = [2, 2, if t % 3 == 0 { 0 } else { 4 }];
        let b = env.step(Actions::Discrete(&actions)).unwrap();
        let tap = tap.lock().unwrap();
        let (action, done, f, u) = tap.steps.last().unwrap().clone();
        assert_eq!(action, actions[2], "step {t}");
        let ended = b.finished.iter().any(|e| e.env_index == 2);
        assert_eq!(done, ended, "step {t}");
        if ended {
            // The step's own (final) observation, then the new episode's first.
            ends += 1;
            assert_eq!((f, u), row(&b.final_obs), "step {t}");
            assert_eq!(tap.starts.last().unwrap(), &row(&b.obs), "step {t}");
        } else {
            assert_eq!((f, u), row(&b.obs), "step {t}");
        }
        assert_eq!(tap.starts.len(), 1 + ends, "step {t}");
    }
    assert!(
        ends >= 1,
        "env 2 must end an episode in 200 steps (it steers hard right)"
    );
    assert_eq!(tap.lock().unwrap().steps.len(), 200);
}

#[test]
fn two_taps_on_one_env_each_see_one_start_per_reset() {
    use racer_sim::{EnvObs, EnvTap, RacerEnv};
    use std::sync::{Arc, Mutex};
    struct Starts(usize);
    impl EnvTap for Starts {
        fn episode_started(&mut self, _env: &RacerEnv, _obs: EnvObs<'_>) {
            self.0 += 1;
        }
        fn stepped(&mut self, _env: &RacerEnv, _action: i64, _done: bool, _obs: EnvObs<'_>) {}
    }
    let mut env = VecEnv::new(&EnvConfig::default(), 2, 0, Some(1)).unwrap();
    // As the trainer taps env 0: its sim trace and the live view.
    let taps = [Arc::new(Mutex::new(Starts(0))), Arc::new(Mutex::new(Starts(0)))];
    for t in &taps {
        env.tap_env(0, Arc::clone(t) as _);
    }
    env.reset(0);
    env.reset(1);
    for t in &taps {
        assert_eq!(t.lock().unwrap().0, 2, "one episode start per reset and tap");
    }
}

//! The episode runner and the scenario layer: one episode per env with the envs held at
//! their end, the same episodes a hand-written per-env loop drives, SB3's per-env quota when
//! envs owe several, observers that continue an episode or stop the run, and training envs
//! over every track.

use racer_sim::config::EnvConfig;
use racer_sim::scenario::{evaluation_config, evaluation_env, EvalProtocol, RaceType, Venue};
use racer_sim::VecEnv;
use racer_sim::{run_episodes, AtEpisodeEnd, Driver, EpisodePlan, Observer, ObserverError};
use racer_sim::{Actions, EpisodeSummary, ObsBatch, VectorEnv};
use racer_sim::{EnvShared, RacerEnv};

/// Every env takes the same action (index into the paper's five: 0 hard left … 2 straight).
struct Constant(Vec<i64>);

impl<E: ?Sized> Driver<E> for Constant {
    fn act(&mut self, _env: &E, obs: &ObsBatch) -> Actions<'_> {
        self.0.resize(obs.num_envs, self.0[0]);
        Actions::Discrete(&self.0)
    }
}

fn lidar_eval(race: RaceType, episodes: usize) -> (EnvConfig, EvalProtocol) {
    let agent = EnvConfig {
        sensor: vec![racer_sim::config::Sensor::Lidar],
        ..EnvConfig::default()
    };
    let protocol = EvalProtocol::final_eval(episodes, 11, 400);
    let venue = Venue::Track {
        track: "reInvent2019_wide",
        race,
    };
    (evaluation_config(&agent, &venue, &protocol), protocol)
}

#[test]
fn an_evaluation_drives_one_episode_per_env_as_a_per_env_loop_does() {
    let (cfg, protocol) = lidar_eval(RaceType::ObjectAvoidance, 6);
    let shared = EnvShared::new(&cfg).unwrap();
    let mut env = evaluation_env(shared.clone(), &protocol, Some(2));
    // Hard left: every env leaves the road, at different steps (starts spread over the lap).
    let got = run_episodes(
        &mut env,
        &mut Constant(vec![0]),
        &EpisodePlan::new(6, protocol.seed),
        &mut (),
    )
    .unwrap();
    let mut per_env: Vec<usize> = got.iter().map(|e| e.env_index).collect();
    per_env.sort();
    assert_eq!(per_env, (0..6).collect::<Vec<_>>());

    // The reference: each env alone, stepped until its episode ends.
    for e in &got {
        let k = e.env_index;
        let mut alone = RacerEnv::new(shared.clone(), protocol.seed, k, 6);
        let spec = shared.obs_spec();
        let (mut f, mut u) = (vec![0.0; spec.f32_len], vec![0u8; spec.u8_len]);
        alone.reset(&mut f, &mut u);
        let cmd = alone.decode(&Actions::Discrete(&[0]), 0).unwrap();
        let mut steps = 0;
        loop {
            steps += 1;
            if alone.step(cmd, &mut f, &mut u).unwrap().status.is_done() {
                break;
            }
        }
        // `length` is the AWS `steps` param: the prepare step counts as 1.
        assert_eq!(e.length, steps + 1, "env {k}");
        assert_eq!(e.length, alone.params().steps as u64, "env {k}");
        assert_eq!(e.episode_return, alone.episode_return(), "env {k}");
        assert_eq!(e.metrics, alone.episode_metrics(), "env {k}");
        // Held at its end: the vector's env was not stepped past it.
        assert_eq!(env.envs()[k].params().steps as u64, e.length, "env {k}");
        assert_eq!(env.envs()[k].status(), alone.status(), "env {k}");
    }
}

#[test]
fn a_held_env_is_not_stepped_and_reports_nothing_until_reset() {
    let (cfg, _) = lidar_eval(RaceType::TimeTrial, 1);
    let mut env = VecEnv::new(&cfg, 1, 0, Some(1)).unwrap();
    assert!(env.set_autoreset(false));
    env.reset(0);
    let mut ended = 0;
    for _ in 0..400 {
        let b = env.step(Actions::Discrete(&[0])).unwrap();
        ended += b.finished.len();
        if ended > 0 {
            break;
        }
    }
    assert_eq!(ended, 1);
    let steps = env.envs()[0].params().steps;
    let b = env.step(Actions::Discrete(&[0])).unwrap();
    assert!(b.finished.is_empty() && b.rewards[0] == 0.0 && (b.terminated[0] || b.truncated[0]));
    assert_eq!(env.envs()[0].params().steps, steps);
    assert!(!env.is_running(0));
    env.reset_env(0, None);
    assert!(env.is_running(0));
    env.step(Actions::Discrete(&[0])).unwrap();
    assert_eq!(env.envs()[0].params().steps, 2.0);
}

#[test]
fn envs_owing_several_episodes_count_at_most_their_quota() {
    let (cfg, _) = lidar_eval(RaceType::TimeTrial, 1);
    let mut env = VecEnv::new(&cfg, 2, 3, Some(1)).unwrap();
    let got = run_episodes(&mut env, &mut Constant(vec![0]), &EpisodePlan::new(5, 3), &mut ()).unwrap();
    assert_eq!(got.len(), 5);
    for k in 0..2 {
        assert!(got.iter().filter(|e| e.env_index == k).count() <= 3, "{got:?}");
    }
}

#[test]
fn a_run_that_held_its_envs_leaves_them_auto_resetting() {
    let (cfg, protocol) = lidar_eval(RaceType::TimeTrial, 2);
    let mut env = evaluation_env(EnvShared::new(&cfg).unwrap(), &protocol, Some(1));
    run_episodes(&mut env, &mut Constant(vec![0]), &EpisodePlan::new(2, 0), &mut ()).unwrap();
    // Both envs were held at their ends; the next run's episodes reset as they end.
    env.reset(0);
    let mut ended = 0;
    for _ in 0..400 {
        ended += env.step(Actions::Discrete(&[0, 0])).unwrap().finished.len();
        if ended > 0 {
            break;
        }
    }
    assert!(ended > 0);
    assert!((0..2).all(|i| env.is_running(i)), "an ended episode was held");
}

/// Continues the first episode end once (as a race's reset does), counts the second, and
/// records every step.
#[derive(Default)]
struct ContinueOnce {
    ends: Vec<u64>,
    steps: u64,
}

impl Observer<VecEnv> for ContinueOnce {
    fn on_step(&mut self, _env: &VecEnv) -> Result<(), ObserverError> {
        self.steps += 1;
        Ok(())
    }
    fn on_episode_end(
        &mut self,
        env: &mut VecEnv,
        e: &EpisodeSummary,
        obs: &mut ObsBatch,
    ) -> Result<AtEpisodeEnd, ObserverError> {
        self.ends.push(e.length);
        if self.ends.len() > 1 {
            return Ok(AtEpisodeEnd::Count);
        }
        let (f, u) = obs.rows_mut(0);
        env.envs_mut()[0].race_reset(2.0, f, u);
        env.resume_env(0);
        Ok(AtEpisodeEnd::Continue)
    }
}

#[test]
fn an_observer_can_continue_an_episode_and_stop_the_run() {
    let (mut cfg, _) = lidar_eval(RaceType::TimeTrial, 1);
    cfg.change_start_position = false;
    let mut env = VecEnv::new(&cfg, 1, 0, Some(1)).unwrap();
    let mut obs = ContinueOnce::default();
    let got = run_episodes(&mut env, &mut Constant(vec![0]), &EpisodePlan::new(1, 0), &mut obs).unwrap();
    assert_eq!(obs.ends.len(), 2, "{:?}", obs.ends);
    assert_eq!(got.len(), 1);
    // The episode went on past its first end: its steps count on from there.
    assert!(got[0].length > obs.ends[0], "{:?} {:?}", got, obs.ends);
    assert_eq!(obs.steps + 1, got[0].length);

    struct StopAfter(u64, u64);
    impl Observer<VecEnv> for StopAfter {
        fn on_step(&mut self, _env: &VecEnv) -> Result<(), ObserverError> {
            self.1 += 1;
            Ok(())
        }
        fn should_stop(&self) -> bool {
            self.1 >= self.0
        }
    }
    let mut stop = StopAfter(3, 0);
    let got = run_episodes(&mut env, &mut Constant(vec![2]), &EpisodePlan::new(1, 0), &mut stop).unwrap();
    assert!(got.is_empty());
    assert_eq!(stop.1, 3);
    // A step limit ends it too.
    let plan = EpisodePlan {
        max_steps: 5,
        ..EpisodePlan::new(1, 0)
    };
    let mut stop = StopAfter(u64::MAX, 0);
    run_episodes(&mut env, &mut Constant(vec![2]), &plan, &mut stop).unwrap();
    assert_eq!(stop.1, 5);
}

#[test]
fn a_training_env_drives_every_track_of_the_config() {
    let cfg = EnvConfig {
        sensor: vec![racer_sim::config::Sensor::Lidar],
        extra_world_names: vec!["Vegas_track".into()],
        ..EnvConfig::default()
    };
    let env = VecEnv::new(&cfg, 4, 0, Some(1)).unwrap();
    let names: Vec<&str> = env.envs().iter().map(|e| e.track().name()).collect();
    assert_eq!(names[0], names[1]);
    assert_eq!(names[2], names[3]);
    assert_ne!(names[0], names[2]);
    assert!(names[2].contains("Vegas"), "{names:?}");
}

/// Pays a fixed reward every step.
struct Fixed(f64);

impl racer_sim::reward::RewardFn for Fixed {
    fn name(&self) -> &'static str {
        "fixed"
    }
    fn reward(&mut self, _: &racer_sim::reward::RewardInput<'_>) -> Result<f64, racer_sim::reward::RewardError> {
        Ok(self.0)
    }
}

impl racer_sim::reward::RewardFactory for Fixed {
    fn make(&self) -> Box<dyn racer_sim::reward::RewardFn> {
        Box::new(Fixed(self.0))
    }
}

#[test]
fn a_reward_outside_the_simapps_range_stops_the_step_with_its_params() {
    let (cfg, _) = lidar_eval(RaceType::TimeTrial, 1);
    for (reward, ok) in [
        (1e5, true),
        (-1e5, true),
        (2e5, false),
        (-1.5e5, false),
        (f64::NAN, false),
    ] {
        let shared = EnvShared::with_reward(&cfg, std::sync::Arc::new(Fixed(reward))).unwrap();
        let mut env = VecEnv::from_shared(shared, 1, 0, Some(1));
        env.reset(0);
        match env.step(Actions::Discrete(&[2])) {
            Ok(b) => assert!(ok && b.rewards[0] as f64 == reward, "{reward}"),
            Err(e) => {
                let msg = e.to_string();
                assert!(!ok, "{reward}: {msg}");
                assert!(msg.contains("out of range") && msg.contains("[-1e5, 1e5]"), "{msg}");
                assert!(msg.contains("params:") && msg.contains("\"progress\""), "{msg}");
            }
        }
    }
}

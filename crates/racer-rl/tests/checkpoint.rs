//! Checkpoint round trips: save → load gives identical outputs, resume continues exactly,
//! warm-start resets counters, and a layout that does not fit is a typed error.

use racer_rl::checkpoint::{latest_in, read_meta};
use racer_rl::envs::CartPole;
use racer_rl::policy::{ObsTensors, PolicyConfig};
use racer_rl::reward_scale::RunningMeanStd;
use racer_rl::{DeviceChoice, LoadMode, PpoConfig, RlError, Trainer, TrainerConfig};
use racer_sim::{ActionSpec, ObsBatch, ObsDtype, ObsSpec, VectorEnv};
use tch::Tensor;

fn small_config(seed: u64) -> TrainerConfig {
    TrainerConfig {
        ppo: PpoConfig {
            rollout_steps: 64,
            minibatch_size: 32,
            epochs: 2,
            ..PpoConfig::default()
        },
        policy: PolicyConfig {
            mlp_hidden: vec![16],
            head_hidden: vec![16],
            ..PolicyConfig::default()
        },
        seed,
        device: DeviceChoice::Cpu,
    }
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("racer-ckpt-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn outputs(t: &Trainer, obs: &ObsBatch) -> (Vec<f32>, Vec<f32>) {
    tch::no_grad(|| {
        let o = t.policy().forward(&ObsTensors::from_batch(obs, t.device()));
        (
            Vec::<f32>::try_from(o.dist.flatten(0, -1)).unwrap(),
            Vec::<f32>::try_from(o.value).unwrap(),
        )
    })
}

#[test]
fn save_load_resume_and_warm_start() {
    let mut env = CartPole::new(4);
    let mut a = Trainer::new(small_config(5), env.observation_spec(), env.action_spec()).unwrap();
    for _ in 0..2 {
        a.train_iteration(&mut env).unwrap();
    }
    let dir = tmp("roundtrip");
    let meta_in =
        serde_json::json!({"action_space": [{"steering_angle": 0, "speed": 1}], "sensor": ["STEREO_CAMERAS"]});
    let json = a.save_checkpoint(&dir, "iter_000002", Some(meta_in.clone())).unwrap();
    assert_eq!(latest_in(&dir).unwrap().as_deref(), Some(json.as_path()));
    let meta = read_meta(&json).unwrap();
    assert_eq!(meta.iteration, 2);
    assert_eq!(meta.global_step, 128);
    assert_eq!(meta.model_metadata, Some(meta_in));

    // Resume: identical outputs, counters, and an identical next iteration.
    let mut b = Trainer::resume(&json).unwrap();
    assert_eq!(b.iteration(), 2);
    assert_eq!(b.global_step(), 128);
    let probe = env.reset(99).clone();
    assert_eq!(outputs(&a, &probe), outputs(&b, &probe));
    a.reset_rollout_state();
    let sa = a.train_iteration(&mut CartPole::new(4)).unwrap();
    let sb = b.train_iteration(&mut CartPole::new(4)).unwrap();
    assert_eq!(
        sa.mean, sb.mean,
        "resume must continue exactly (Adam moments + RNG restored)"
    );
    assert_eq!(outputs(&a, &probe), outputs(&b, &probe));

    // Warm start: same weights, counters reset.
    let mut c = Trainer::new(small_config(77), env.observation_spec(), env.action_spec()).unwrap();
    assert_ne!(outputs(&c, &probe), outputs(&b, &probe));
    c.load(&json, LoadMode::WeightsOnly).unwrap();
    assert_eq!(c.iteration(), 0);
    assert_eq!(c.global_step(), 0);
    let a_json = read_meta(&json).unwrap();
    let d = Trainer::resume(&json).unwrap();
    assert_eq!(outputs(&c, &probe), outputs(&d, &probe));
    assert_eq!(a_json.layout.len(), 10);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn resume_restores_the_reward_scale_and_a_warm_start_learns_it_afresh() {
    let mut cfg = small_config(9);
    cfg.ppo.normalize_reward = true;
    let mut env = CartPole::new(4);
    let mut a = Trainer::new(cfg.clone(), env.observation_spec(), env.action_spec()).unwrap();
    for _ in 0..3 {
        a.train_iteration(&mut env).unwrap();
    }
    let dir = tmp("reward-scale");
    let json = a.save_checkpoint(&dir, "iter_000003", None).unwrap();
    let stats = read_meta(&json)
        .unwrap()
        .reward_stats
        .expect("normalize_reward stores its statistics");
    // 192 returns seen; CartPole pays 1 a step, so its discounted returns spread out.
    assert!((stats.count - 192.0).abs() < 1e-3, "{stats:?}");
    assert!(stats.var > 1.0, "{stats:?}");

    // Resumed, the next iteration is the uninterrupted one's: the critic's targets are
    // scaled by the same statistics.
    let mut b = Trainer::resume(&json).unwrap();
    a.reset_rollout_state();
    let sa = a.train_iteration(&mut CartPole::new(4)).unwrap();
    let sb = b.train_iteration(&mut CartPole::new(4)).unwrap();
    assert_eq!(sa.mean, sb.mean);

    // Warm-started, the scale is learned again (the new stage may have another reward).
    let mut c = Trainer::new(cfg, env.observation_spec(), env.action_spec()).unwrap();
    c.load(&json, LoadMode::WeightsOnly).unwrap();
    let warm = c.save_checkpoint(&dir, "warm", None).unwrap();
    assert_eq!(read_meta(&warm).unwrap().reward_stats, Some(RunningMeanStd::default()));

    // Off (the default), nothing is stored.
    let plain = Trainer::new(small_config(9), env.observation_spec(), env.action_spec()).unwrap();
    let json = plain.save_checkpoint(&dir, "plain", None).unwrap();
    assert!(read_meta(&json).unwrap().reward_stats.is_none());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn mismatched_checkpoint_is_a_typed_error() {
    let env = CartPole::new(2);
    let a = Trainer::new(small_config(1), env.observation_spec(), env.action_spec()).unwrap();
    let dir = tmp("mismatch");
    let json = a.save_checkpoint(&dir, "ckpt", None).unwrap();

    // Different hidden width: the network layout does not fit.
    let mut cfg = small_config(1);
    cfg.policy.head_hidden = vec![32];
    let mut wide = Trainer::new(cfg, env.observation_spec(), env.action_spec()).unwrap();
    match wide.load(&json, LoadMode::WeightsOnly) {
        Err(RlError::CheckpointMismatch { what, .. }) => assert!(what.contains("actor.hidden.0"), "{what}"),
        other => panic!("expected a mismatch, got {other:?}"),
    }

    // Different observation layout: named in the error.
    let spec = ObsSpec::new(&[("state", ObsDtype::F32, vec![6], -1.0, 1.0)]);
    let mut other = Trainer::new(small_config(1), &spec, &ActionSpec::Discrete { n: 2 }).unwrap();
    match other.load(&json, LoadMode::WeightsOnly) {
        Err(e @ RlError::CheckpointMismatch { .. }) => {
            let msg = e.to_string();
            assert!(
                msg.contains("state") && msg.contains("[4]") && msg.contains("[6]"),
                "{msg}"
            );
        }
        other => panic!("expected a mismatch, got {other:?}"),
    }

    // A corrupt JSON is an error, not a panic.
    std::fs::write(dir.join("bad.json"), "{not json").unwrap();
    assert!(matches!(
        Trainer::resume(&dir.join("bad.json")),
        Err(RlError::Json { .. })
    ));
    assert!(matches!(
        Trainer::resume(&dir.join("missing.json")),
        Err(RlError::Io { .. })
    ));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn warm_start_grows_a_feed_forward_network_into_a_frame_stack_or_a_gru() {
    let mut env = CartPole::new(4);
    let mut ff = Trainer::new(small_config(5), env.observation_spec(), env.action_spec()).unwrap();
    ff.train_iteration(&mut env).unwrap();
    let dir = tmp("grow");
    let json = ff.save_checkpoint(&dir, "ff", None).unwrap();
    let probe = env.reset(99).clone();
    let newest = ObsTensors::from_batch(&probe, ff.device());
    let (spec, act) = (env.observation_spec().clone(), env.action_spec().clone());
    let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-6 * (1.0 + x.abs()));

    // A 3-frame stack acts as the checkpoint did, whatever the two older frames hold.
    let mut cfg = small_config(9);
    cfg.policy.frame_stack = 3;
    let mut stack = Trainer::new(cfg.clone(), &spec, &act).unwrap();
    let older = || Tensor::randn(newest.f32.size(), (tch::Kind::Float, ff.device())) * 3.0;
    let stacked = ObsTensors {
        f32: Tensor::cat(&[older(), older(), newest.f32.shallow_clone()], 1),
        u8: Tensor::cat(&[&newest.u8, &newest.u8, &newest.u8], 1),
    };
    let run = |t: &Trainer, obs: &ObsTensors| {
        tch::no_grad(|| {
            let o = t.policy().forward(obs);
            let mut v = Vec::<f32>::try_from(o.dist.flatten(0, -1)).unwrap();
            v.extend(Vec::<f32>::try_from(o.value).unwrap());
            v
        })
    };
    let want = run(&ff, &newest);
    assert!(
        !close(&run(&stack, &stacked), &want),
        "a fresh stack must differ, else the check says nothing"
    );
    let fit = stack.warm_start(&json).unwrap();
    assert_eq!(fit.widened, vec!["encoder.mlp.0.weight".to_string()]);
    assert!(fit.fresh.is_empty(), "{:?}", fit.fresh);
    assert!(close(&run(&stack, &stacked), &want));
    assert_eq!(stack.iteration(), 0);

    // A GRU: the encoder and heads load, the heads' first layers with zero weights on the
    // GRU's state, so it acts as the checkpoint did whatever its fresh GRU computes; only
    // the GRU starts fresh.
    let mut cfg = small_config(9);
    cfg.policy.gru_hidden = 16;
    let mut gru = Trainer::new(cfg, &spec, &act).unwrap();
    assert!(
        !close(&run(&gru, &newest), &want),
        "a fresh GRU policy must differ, else the check says nothing"
    );
    let fit = gru.warm_start(&json).unwrap();
    assert_eq!(fit.widened, ["actor.hidden.0.weight", "critic.hidden.0.weight"]);
    assert_eq!(
        fit.fresh,
        [
            "memory.bias_hh",
            "memory.bias_ih",
            "memory.weight_hh",
            "memory.weight_ih"
        ]
    );
    assert!(close(&run(&gru, &newest), &want));
    let var = |t: &Trainer, name: &str| Vec::<f32>::try_from(t.var_store().variables()[name].flatten(0, -1)).unwrap();
    assert_eq!(var(&gru, "encoder.mlp.0.weight"), var(&ff, "encoder.mlp.0.weight"));
    assert_eq!(var(&gru, "actor.out.weight"), var(&ff, "actor.out.weight"));

    // Shrinking is an error that says what: a GRU removed, frames dropped.
    let gru_json = gru.save_checkpoint(&dir, "gru", None).unwrap();
    let mut back = Trainer::new(small_config(9), &spec, &act).unwrap();
    match back.warm_start(&gru_json) {
        Err(RlError::CheckpointMismatch { what, .. }) => assert!(what.contains("GRU"), "{what}"),
        other => panic!("expected a mismatch, got {other:?}"),
    }
    let stack_json = stack.save_checkpoint(&dir, "stack", None).unwrap();
    match back.warm_start(&stack_json) {
        Err(RlError::CheckpointMismatch { what, .. }) => assert!(what.contains("3 frames"), "{what}"),
        other => panic!("expected a mismatch, got {other:?}"),
    }
    // Resume stays exact: a grown network does not resume a smaller run.
    let mut cfg = small_config(9);
    cfg.policy.frame_stack = 3;
    let mut exact = Trainer::new(cfg, &spec, &act).unwrap();
    assert!(matches!(
        exact.load(&json, LoadMode::Resume),
        Err(RlError::CheckpointMismatch { .. })
    ));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_resume_refuses_other_settings_by_name_but_takes_new_iterations() {
    let mut env = CartPole::new(4);
    let mut cfg = small_config(3);
    cfg.ppo.anneal_lr = true;
    cfg.ppo.anneal_ent = true;
    cfg.ppo.total_iterations = 2;
    let mut a = Trainer::new(cfg.clone(), env.observation_spec(), env.action_spec()).unwrap();
    a.train_iteration(&mut env).unwrap();
    let dir = tmp("resume-as");
    let json = a.save_checkpoint(&dir, "iter_000001", None).unwrap();

    // The same settings resume exactly.
    assert_eq!(Trainer::resume_as(&json, &cfg).unwrap().iteration(), 1);
    // Other hyperparameters: an error naming every key and both values.
    let mut other = cfg.clone();
    other.ppo.learning_rate = 1e-4;
    other.ppo.epochs = 3;
    let e = Trainer::resume_as(&json, &other).err().expect("a mismatch");
    let msg = e.to_string();
    assert!(matches!(e, RlError::ResumeMismatch { .. }), "{msg}");
    assert!(
        msg.contains("ppo.learning_rate: 0.0003 in the checkpoint, 0.0001 now"),
        "{msg}"
    );
    assert!(msg.contains("ppo.epochs: 2 in the checkpoint, 3 now"), "{msg}");
    // More iterations: taken, so an annealed learning rate does not reach 0 at the old end.
    let mut longer = cfg.clone();
    longer.ppo.total_iterations = 4;
    let mut b = Trainer::resume_as(&json, &longer).unwrap();
    assert_eq!(b.config().ppo.total_iterations, 4);
    let stats = b.train_iteration(&mut env).unwrap();
    let scalar = |name: &str| stats.scalars().into_iter().find(|(k, _)| k == name).map(|(_, v)| v);
    // CleanRL's schedule at iteration 2 of 4: 3e-4 · (1 − 1/4), and the entropy coefficient
    // on the same schedule: 0.01 · (1 − 1/4).
    let lr = scalar("train/learning_rate");
    assert!((lr.unwrap() - 2.25e-4).abs() < 1e-9, "{lr:?}");
    let ent = scalar("train/ent_coef");
    assert!((ent.unwrap() - 7.5e-3).abs() < 1e-12, "{ent:?}");
    // ... and the loss of every gradient step was made with it, not with ppo.ent_coef
    // (loss = pg − c_e·entropy + c_v·value; entropy_loss is −entropy): at an entropy of about
    // 0.69 nats the two coefficients differ by some 1.7e-3 in the loss.
    for s in &stats.steps {
        let with = |c_e: f64| s.policy_gradient_loss + c_e * s.entropy_loss + 0.5 * s.value_loss;
        assert!((s.loss - with(7.5e-3)).abs() < 2e-4, "{s:?}");
        assert!((s.loss - with(0.01)).abs() > 1e-3, "{s:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A checkpoint of racer's former front camera (3-channel RGB `[3, H, W]`, before it became
/// the car's one grey channel) is refused wherever it is loaded, naming the file, both shapes
/// and why; it never reaches the weights.
#[test]
fn a_checkpoint_of_the_former_rgb_front_camera_is_refused() {
    let (h, w) = (40, 60);
    let front = |c: usize| ObsSpec::new(&[("FRONT_FACING_CAMERA", ObsDtype::U8, vec![c, h, w], 0.0, 255.0)]);
    let action = ActionSpec::Discrete { n: 3 };
    let t = Trainer::new(small_config(2), &front(1), &action).unwrap();
    let dir = tmp("rgb-front");
    let json = t.save_checkpoint(&dir, "ckpt", None).unwrap();
    // What the former build wrote: the same file with a 3-channel camera in its spec.
    let mut meta = read_meta(&json).unwrap();
    meta.observation_spec = front(3);
    let old = dir.join("old.json");
    std::fs::write(&old, serde_json::to_string(&meta).unwrap()).unwrap();
    let expect = |r: Result<(), RlError>, shapes: &[&str]| match r {
        Err(e @ RlError::CheckpointMismatch { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("old.json") && msg.contains("FRONT_FACING_CAMERA"), "{msg}");
            assert!(msg.contains("former 3-channel RGB front camera"), "{msg}");
            for s in shapes {
                assert!(msg.contains(s), "{s} in {msg}");
            }
        }
        other => panic!("expected a mismatch, got {other:?}"),
    };
    // Loading it for acting (export, eval, video, the Python policy) or resuming it.
    expect(
        racer_rl::checkpoint::LoadedPolicy::load(&old, Some(DeviceChoice::Cpu)).map(|_| ()),
        &["[1, H, W]", "[3, 40, 60]"],
    );
    expect(Trainer::resume(&old).map(|_| ()), &["[1, H, W]", "[3, 40, 60]"]);
    // Loading it into a network of today's grey camera (a warm start or a resume as
    // configured): both shapes, channels first.
    for mode in [LoadMode::WeightsOnly, LoadMode::Resume] {
        let mut now = Trainer::new(small_config(2), &front(1), &action).unwrap();
        expect(
            now.load(&old, mode),
            &["[3, 40, 60]", "[1, 40, 60]", "3×40×60 vs 1×40×60"],
        );
    }
    // The checkpoint as saved loads.
    assert!(racer_rl::checkpoint::LoadedPolicy::load(&json, Some(DeviceChoice::Cpu)).is_ok());
    let _ = std::fs::remove_dir_all(dir);
}

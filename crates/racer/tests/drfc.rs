//! DeepRacer-for-Cloud folders in (issue 10, item 2): the example folders import with every
//! key accounted for, one trains and evaluates unchanged, and a folder racer cannot honour
//! is refused with the file, the line and the reason.

use std::path::{Path, PathBuf};

mod common;
use common::{racer, text};

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/drfc")
        .join(name)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("racer-drfc-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A writable copy of the time-trial example folder, to edit one key at a time.
fn time_trial_copy(name: &str) -> PathBuf {
    let d = tmp(name);
    for f in [
        "model_metadata.json",
        "hyperparameters.json",
        "reward_function.py",
        "run.env",
    ] {
        std::fs::copy(example("time_trial").join(f), d.join(f)).unwrap();
    }
    d
}

fn import(dir: &Path) -> (toml::Table, String) {
    let o = racer(&["import-drfc", dir.to_str().unwrap(), "--iterations", "7"]);
    assert!(o.status.success(), "{}", text(&o));
    let s = String::from_utf8(o.stdout).unwrap();
    (s.parse().unwrap(), s)
}

#[test]
fn the_example_folders_import_with_every_key_accounted_for() {
    let (t, s) = import(&example("object_avoidance"));
    let env = t["env"].as_table().unwrap();
    assert_eq!(env["world_name"].as_str(), Some("Vegas_track"));
    assert_eq!(env["sensor"].as_array().unwrap().len(), 2);
    assert_eq!(env["action_space"]["speed"]["high"].as_float(), Some(0.8));
    assert_eq!(env["object_positions"].as_array().unwrap().len(), 6);
    assert_eq!(env["randomize_obstacle_locations"].as_bool(), Some(false));
    assert!(env["reward_function"]
        .as_str()
        .unwrap()
        .ends_with("object_avoidance/reward_function.py"));
    let ppo = t["ppo"].as_table().unwrap();
    assert_eq!(ppo["minibatch_size"].as_integer(), Some(128));
    assert_eq!(ppo["ent_coef"].as_float(), Some(0.005));
    assert_eq!(ppo["learning_rate"].as_float(), Some(0.0002));
    assert_eq!(ppo["epochs"].as_integer(), Some(4));
    assert_eq!(t["iterations"].as_integer(), Some(7));
    // Every key of the folder's files is named in the header, mapped or not.
    for key in [
        "loss_type",
        "num_episodes_between_training",
        "DR_EVAL_OFF_TRACK_PENALTY",
        "DR_H2B_BOT_CAR_SPEED",
    ] {
        assert!(
            s.lines().any(|l| l.starts_with('#') && l.contains(key)),
            "{key} not listed:\n{s}"
        );
    }

    // A frame stack (DRfC's `stack_size`) is the policy's `frame_stack`.
    let d = time_trial_copy("stack");
    let hp = std::fs::read_to_string(d.join("hyperparameters.json")).unwrap();
    assert!(hp.contains("\"stack_size\": 1"), "{hp}");
    std::fs::write(
        d.join("hyperparameters.json"),
        hp.replace("\"stack_size\": 1", "\"stack_size\": 3"),
    )
    .unwrap();
    let (t, s) = import(&d);
    assert_eq!(t["policy"]["frame_stack"].as_integer(), Some(3), "{s}");
    assert!(s.contains("stack_size = 3 → policy.frame_stack"), "{s}");

    let (t, s) = import(&example("time_trial"));
    let env = t["env"].as_table().unwrap();
    assert_eq!(
        env["number_of_obstacles"].as_integer(),
        Some(0),
        "a time trial ignores DR_OA_*"
    );
    assert_eq!(env["number_of_bot_cars"].as_integer(), Some(0));
    assert_eq!(env["alternate_driving_direction"].as_bool(), Some(false));
    assert_eq!(env["action_space"].as_array().unwrap().len(), 5);
    assert!(s.contains("DR_LOCAL_S3_MODEL_PREFIX = rl-deepracer-sagemaker (a DRfC deployment setting"));
}

#[test]
fn a_drfc_folder_trains_and_evaluates_unchanged() {
    let d = tmp("train");
    let run = d.join("run");
    let o = racer(&[
        "train",
        "--drfc",
        example("time_trial").to_str().unwrap(),
        "--iterations",
        "1",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(run.join("DONE").is_file());
    let kept = std::fs::read_to_string(run.join("reward_function.py")).unwrap();
    assert_eq!(
        kept,
        std::fs::read_to_string(example("time_trial/reward_function.py")).unwrap()
    );
    let ck = run.join("checkpoints/iter_000001.json");
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&ck).unwrap()).unwrap();
    assert_eq!(meta["model_metadata"]["sensor"][0], "FRONT_FACING_CAMERA");
    let o = racer(&["eval", ck.to_str().unwrap(), "--episodes", "2", "--max-steps", "300"]);
    assert!(o.status.success(), "{}", text(&o));
    let results = ck.with_file_name("iter_000001_eval/results.json");
    assert!(results.is_file(), "{}", text(&o));
}

#[test]
fn what_racer_cannot_honour_is_refused_with_file_and_line() {
    let d = time_trial_copy("bad");
    let dir = d.to_str().unwrap();
    // (file, text to replace, its replacement, what the error must say): one edit at a time.
    let cases = [
        (
            "model_metadata.json",
            "clipped_ppo",
            "sac",
            "model_metadata.json: `training_algorithm` = \"sac\": racer trains PPO only",
        ),
        (
            "run.env",
            "DR_RACE_TYPE=TIME_TRIAL",
            "DR_RACE_TYPE=DRAG_RACE",
            "run.env:3: DR_RACE_TYPE = \"DRAG_RACE\": expected TIME_TRIAL",
        ),
        (
            "run.env",
            "reInvent2019_wide",
            "no_such_world",
            "`env.world_name` = \"no_such_world\"",
        ),
        (
            "hyperparameters.json",
            "\"stack_size\": 1",
            "\"stack_size\": 17",
            "`stack_size` = 17: expected 1 ..= 16 frames",
        ),
        (
            "hyperparameters.json",
            "\"stack_size\": 1",
            "\"stack_size\": 2.5",
            "`stack_size` = 2.5: expected a whole number ≥ 1",
        ),
    ];
    for (file, from, to, want) in cases {
        let original = std::fs::read_to_string(d.join(file)).unwrap();
        assert!(original.contains(from), "{file} has no {from:?}");
        std::fs::write(d.join(file), original.replace(from, to)).unwrap();
        let o = racer(&["import-drfc", dir]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains(want), "{file}: {}", text(&o));
        std::fs::write(d.join(file), original).unwrap();
    }

    std::fs::remove_file(d.join("reward_function.py")).unwrap();
    let o = racer(&["import-drfc", dir]);
    assert!(text(&o).contains("reward_function.py: missing"), "{}", text(&o));
}

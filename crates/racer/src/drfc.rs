//! DeepRacer-for-Cloud (DRfC) model folders in: `model_metadata.json`, `hyperparameters.json`,
//! `reward_function.py` and `run.env` become one racer experiment.
//!
//! What maps where (DRfC's `defaults/` files and `template-run.env` give the keys):
//! - `model_metadata.json`: `action_space` and `sensor` as they are (racer reads the same
//!   format); `training_algorithm` must be `clipped_ppo`; `action_space_type` must agree with
//!   the action space; `neural_network` names the console's network, and racer trains its own
//!   (the paper's stereo CNN + LiDAR MLP) in its place.
//! - `hyperparameters.json`: `batch_size` → `ppo.minibatch_size`, `beta_entropy` →
//!   `ppo.ent_coef`, `discount_factor` → `ppo.gamma`, `lr` → `ppo.learning_rate`,
//!   `num_epochs` → `ppo.epochs`. The rest have no racer counterpart and are reported.
//! - `reward_function.py`: the experiment's `env.reward_function` (the embedded Python).
//! - `run.env`: the world, race type, start-position rules, obstacles and bots (every
//!   `DR_OA_*` / `DR_H2B_*` key racer's simulator has); other keys are reported.

use crate::experiment::Experiment;
use anyhow::{anyhow, bail, Context};
use racer_sim::action::ActionSpace;
use racer_sim::config::{ObjectPosition, Sensor};
use std::collections::BTreeMap;
use std::path::Path;

/// The result of reading a DRfC folder: the experiment and what happened to every key.
pub struct DrfcImport {
    pub experiment: Experiment,
    /// `"file: key = value → racer key"`, one per mapped key.
    pub mapped: Vec<String>,
    /// `"file: key = value (why it is not used)"`.
    pub ignored: Vec<String>,
}

impl DrfcImport {
    /// The experiment as TOML, headed by comments that list every mapped and ignored key.
    pub fn to_toml(&self, source: &Path) -> anyhow::Result<String> {
        let mut out = format!(
            "# Imported from the DRfC folder {} by `racer import-drfc`.\n#\n# Mapped:\n",
            source.display()
        );
        for m in &self.mapped {
            out += &format!("#   {m}\n");
        }
        out += "#\n# Not used by racer:\n";
        for m in &self.ignored {
            out += &format!("#   {m}\n");
        }
        out += "\n";
        out += &self.experiment.to_toml()?;
        Ok(out)
    }
}

fn read_json(path: &Path) -> anyhow::Result<serde_json::Map<String, serde_json::Value>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    match serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))? {
        serde_json::Value::Object(m) => Ok(m),
        _ => bail!("{}: expected a JSON object", path.display()),
    }
}

/// `KEY=VALUE` lines of a DRfC env file (comments and blank lines skipped; values may be
/// quoted). `$VAR` references are kept as text (they only name S3 prefixes and cars).
fn read_env(path: &Path) -> anyhow::Result<BTreeMap<String, (usize, String)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let line = line.strip_prefix("export ").unwrap_or(line);
        let (k, v) = line
            .split_once('=')
            .ok_or_else(|| anyhow!("{}:{}: expected KEY=VALUE, found {line:?}", path.display(), i + 1))?;
        let v = v.trim().trim_matches('"').trim_matches('\'');
        out.insert(k.trim().to_string(), (i + 1, v.to_string()));
    }
    Ok(out)
}

/// Reads `dir` into an experiment called `name` of `iterations` PPO iterations.
pub fn import(dir: &Path, name: &str, iterations: u64) -> anyhow::Result<DrfcImport> {
    if !dir.is_dir() {
        bail!(
            "{}: not a directory (expected a DRfC custom_files folder)",
            dir.display()
        );
    }
    let mut exp: Experiment =
        toml::from_str(&format!("name = {name:?}\niterations = {iterations}\n")).context("building the experiment")?;
    let (mut mapped, mut ignored) = (Vec::new(), Vec::new());

    // model_metadata.json
    let mm_path = dir.join("model_metadata.json");
    let mm = read_json(&mm_path)?;
    let file = "model_metadata.json";
    for (k, v) in &mm {
        let at = |what: &str| format!("{}: `{k}` = {v}: {what}", mm_path.display());
        match k.as_str() {
            "action_space" => {
                exp.env.action_space = serde_json::from_value::<ActionSpace>(v.clone()).map_err(|e| {
                    anyhow!(at(&format!(
                        "expected a list of {{steering_angle, speed}} or {{steering_angle: {{low, high}}, speed: {{low, high}}}} ({e})"
                    )))
                })?;
                mapped.push(format!("{file}: action_space → env.action_space"));
            }
            "sensor" => {
                exp.env.sensor = serde_json::from_value::<Vec<Sensor>>(v.clone()).map_err(|e| {
                    anyhow!(at(&format!(
                        "expected a list of STEREO_CAMERAS, FRONT_FACING_CAMERA, LIDAR, SECTOR_LIDAR ({e})"
                    )))
                })?;
                mapped.push(format!("{file}: sensor = {v} → env.sensor"));
            }
            "training_algorithm" => {
                if v.as_str() != Some("clipped_ppo") {
                    bail!(at("racer trains PPO only: expected \"clipped_ppo\""));
                }
                mapped.push(format!("{file}: training_algorithm = {v} (racer's PPO)"));
            }
            "action_space_type" | "neural_network" | "version" | "lidar_config" | "preprocess_type" => {}
            _ => ignored.push(format!("{file}: {k} = {v} (not a key racer knows)")),
        }
    }
    if !mm.contains_key("action_space") {
        bail!("{}: `action_space` is missing", mm_path.display());
    }
    if let Some(t) = mm.get("action_space_type") {
        let want = exp.env.action_space.type_name();
        if t.as_str() != Some(want) {
            bail!(
                "{}: `action_space_type` = {t}, but `action_space` is {want}",
                mm_path.display()
            );
        }
    }
    if let Some(nn) = mm.get("neural_network") {
        ignored.push(format!(
            "{file}: neural_network = {nn} (racer trains the paper's network: per-camera CNNs, a LiDAR MLP and the PPO heads)"
        ));
    }
    for (k, why) in [
        ("version", "the console's model format version"),
        ("lidar_config", "racer's LiDAR is configured in [env.lidar]"),
        ("preprocess_type", "racer feeds the sensors as the car delivers them"),
    ] {
        if let Some(v) = mm.get(k) {
            ignored.push(format!("{file}: {k} = {v} ({why})"));
        }
    }

    // hyperparameters.json
    let hp_path = dir.join("hyperparameters.json");
    if hp_path.is_file() {
        let hp = read_json(&hp_path)?;
        let file = "hyperparameters.json";
        for (k, v) in &hp {
            let num = || {
                v.as_f64()
                    .ok_or_else(|| anyhow!("{}: `{k}` = {v}: expected a number", hp_path.display()))
            };
            let count = || -> anyhow::Result<usize> {
                let x = num()?;
                if x >= 1.0 && x.fract() == 0.0 {
                    Ok(x as usize)
                } else {
                    bail!("{}: `{k}` = {v}: expected a whole number ≥ 1", hp_path.display())
                }
            };
            match k.as_str() {
                "batch_size" => {
                    exp.ppo.minibatch_size = count()?;
                    mapped.push(format!("{file}: batch_size = {v} → ppo.minibatch_size"));
                }
                "beta_entropy" => {
                    exp.ppo.ent_coef = num()?;
                    mapped.push(format!("{file}: beta_entropy = {v} → ppo.ent_coef"));
                }
                "discount_factor" => {
                    exp.ppo.gamma = num()? as f32;
                    mapped.push(format!("{file}: discount_factor = {v} → ppo.gamma"));
                }
                "lr" => {
                    exp.ppo.learning_rate = num()?;
                    mapped.push(format!("{file}: lr = {v} → ppo.learning_rate"));
                }
                "num_epochs" => {
                    exp.ppo.epochs = count()?;
                    mapped.push(format!("{file}: num_epochs = {v} → ppo.epochs"));
                }
                "num_episodes_between_training" => ignored.push(format!(
                    "{file}: {k} = {v} (racer collects a fixed ppo.rollout_steps = {} steps per iteration)",
                    exp.ppo.rollout_steps
                )),
                "loss_type" => ignored.push(format!(
                    "{file}: {k} = {v} (racer's value loss is the squared error, clipped as in PPO)"
                )),
                "e_greedy_value" | "epsilon_steps" | "exploration_type" => ignored.push(format!(
                    "{file}: {k} = {v} (PPO explores by sampling its categorical or Gaussian policy)"
                )),
                "stack_size" => {
                    let n = count()?;
                    if n > racer_rl::policy::MAX_FRAME_STACK {
                        bail!(
                            "{}: `stack_size` = {v}: expected 1 ..= {} frames",
                            hp_path.display(),
                            racer_rl::policy::MAX_FRAME_STACK
                        );
                    }
                    exp.policy.frame_stack = n;
                    mapped.push(format!("{file}: stack_size = {v} → policy.frame_stack"));
                }
                "term_cond_avg_score" | "term_cond_max_episodes" => ignored.push(format!(
                    "{file}: {k} = {v} (racer stops after `iterations`; set it with --iterations)"
                )),
                _ => ignored.push(format!("{file}: {k} = {v} (not a key racer knows)")),
            }
        }
    }

    // reward_function.py
    let reward = dir.join("reward_function.py");
    if !reward.is_file() {
        bail!(
            "{}: missing (a DRfC folder holds the reward function)",
            reward.display()
        );
    }
    let reward = std::path::absolute(&reward).unwrap_or(reward);
    exp.env.reward_function = reward.display().to_string();
    mapped.push("reward_function.py → env.reward_function".into());

    // run.env
    let env_path = dir.join("run.env");
    if env_path.is_file() {
        let vars = read_env(&env_path)?;
        apply_run_env(&mut exp, &vars, &env_path, &mut mapped, &mut ignored)?;
    }
    exp.ppo.total_iterations = exp.iterations;
    Ok(DrfcImport {
        experiment: exp,
        mapped,
        ignored,
    })
}

fn apply_run_env(
    exp: &mut Experiment,
    vars: &BTreeMap<String, (usize, String)>,
    path: &Path,
    mapped: &mut Vec<String>,
    ignored: &mut Vec<String>,
) -> anyhow::Result<()> {
    let file = "run.env";
    let env = &mut exp.env;
    // The race type first: it sets the counts the DR_OA_/DR_H2B_ keys then refine.
    let race = vars
        .get("DR_RACE_TYPE")
        .map(|(_, v)| v.as_str())
        .unwrap_or("TIME_TRIAL");
    let (obstacles, bots) = match race {
        "TIME_TRIAL" => (false, false),
        "OBJECT_AVOIDANCE" => (true, false),
        "HEAD_TO_BOT" => (false, true),
        other => {
            let line = vars.get("DR_RACE_TYPE").map_or(0, |(l, _)| *l);
            bail!(
                "{}:{line}: DR_RACE_TYPE = {other:?}: expected TIME_TRIAL, OBJECT_AVOIDANCE or HEAD_TO_BOT",
                path.display()
            );
        }
    };
    env.number_of_obstacles = 0;
    env.number_of_bot_cars = 0;
    for (k, (line, v)) in vars {
        let at = |what: &str| anyhow!("{}:{line}: {k} = {v:?}: {what}", path.display());
        let flag = || match v.to_ascii_lowercase().as_str() {
            "true" => Ok(true),
            "false" => Ok(false),
            _ => Err(at("expected True or False")),
        };
        let num = || v.parse::<f64>().map_err(|_| at("expected a number"));
        let count = || v.parse::<usize>().map_err(|_| at("expected a whole number"));
        let mut map = |to: &str| mapped.push(format!("{file}: {k} = {v} → env.{to}"));
        match k.as_str() {
            "DR_WORLD_NAME" => {
                env.world_name = v.clone();
                map("world_name");
            }
            "DR_RACE_TYPE" => mapped.push(format!("{file}: {k} = {v} → obstacle and bot counts")),
            "DR_TRAIN_CHANGE_START_POSITION" => {
                env.change_start_position = flag()?;
                map("change_start_position");
            }
            "DR_TRAIN_REVERSE_DIRECTION" => {
                env.reverse_dir = flag()?;
                map("reverse_dir");
            }
            "DR_TRAIN_ALTERNATE_DRIVING_DIRECTION" => {
                env.alternate_driving_direction = flag()?;
                map("alternate_driving_direction");
            }
            "DR_TRAIN_START_POSITION_OFFSET" => {
                env.start_position = num()?;
                map("start_position");
            }
            "DR_TRAIN_ROUND_ROBIN_ADVANCE_DIST" => {
                env.round_robin_advance_dist = num()?;
                map("round_robin_advance_dist");
            }
            "DR_OA_NUMBER_OF_OBSTACLES" if obstacles => {
                env.number_of_obstacles = count()?;
                map("number_of_obstacles");
            }
            "DR_OA_MIN_DISTANCE_BETWEEN_OBSTACLES" if obstacles => {
                env.min_distance_between_obstacles = num()?;
                map("min_distance_between_obstacles");
            }
            "DR_OA_RANDOMIZE_OBSTACLE_LOCATIONS" if obstacles => {
                env.randomize_obstacle_locations = flag()?;
                map("randomize_obstacle_locations");
            }
            "DR_OA_OBJECT_POSITIONS" if obstacles => {
                // DRfC: "progress,lane;progress,lane;..." (lane 1 inner, -1 outer).
                env.object_positions = v
                    .split(';')
                    .map(str::trim)
                    .filter(|s| !s.is_empty())
                    .map(|s| ObjectPosition::Text(s.to_string()))
                    .collect();
                if !env.object_positions.is_empty() {
                    map("object_positions");
                }
            }
            "DR_OA_IS_OBSTACLE_BOT_CAR" if obstacles => {
                if flag()? {
                    return Err(at(
                        "racer's obstacles are boxes; bot cars as static obstacles are not supported",
                    ));
                }
            }
            "DR_OA_OBSTACLE_TYPE" if obstacles => {
                if v != "box_obstacle" {
                    return Err(at("racer's obstacles are boxes: expected box_obstacle"));
                }
            }
            "DR_H2B_NUMBER_OF_BOT_CARS" if bots => {
                env.number_of_bot_cars = count()?;
                map("number_of_bot_cars");
            }
            "DR_H2B_BOT_CAR_SPEED" if bots => {
                env.bot_car_speed = num()?;
                map("bot_car_speed");
            }
            "DR_H2B_MIN_DISTANCE_BETWEEN_BOT_CARS" if bots => {
                env.min_distance_between_bot_cars = num()?;
                map("min_distance_between_bot_cars");
            }
            "DR_H2B_RANDOMIZE_BOT_CAR_LOCATIONS" if bots => {
                env.randomize_bot_car_locations = flag()?;
                map("randomize_bot_car_locations");
            }
            "DR_H2B_IS_LANE_CHANGE" if bots => {
                env.is_lane_change = flag()?;
                map("is_lane_change");
            }
            "DR_H2B_LOWER_LANE_CHANGE_TIME" if bots => {
                env.lower_lane_change_time = num()?;
                map("lower_lane_change_time");
            }
            "DR_H2B_UPPER_LANE_CHANGE_TIME" if bots => {
                env.upper_lane_change_time = num()?;
                map("upper_lane_change_time");
            }
            "DR_H2B_LANE_CHANGE_DISTANCE" if bots => {
                env.lane_change_distance = num()?;
                map("lane_change_distance");
            }
            "DR_H2B_BOT_CAR_PENALTY" if bots => {
                env.penalty_seconds = num()?;
                map("penalty_seconds");
            }
            k if k.starts_with("DR_OA_") || k.starts_with("DR_H2B_") => {
                ignored.push(format!("{file}: {k} = {v} (not used in this race type, {race})"))
            }
            k if k.starts_with("DR_EVAL_") => ignored.push(format!(
                "{file}: {k} = {v} (evaluation setting: `racer race` takes the penalties as options)"
            )),
            _ => ignored.push(format!(
                "{file}: {k} = {v} (a DRfC deployment setting: S3, cars, display, workers)"
            )),
        }
    }
    if obstacles && env.number_of_obstacles == 0 && env.object_positions.is_empty() {
        env.number_of_obstacles = 6;
        mapped.push(format!(
            "{file}: DR_RACE_TYPE = OBJECT_AVOIDANCE → 6 obstacles (the simapp's default)"
        ));
    }
    if bots && env.number_of_bot_cars == 0 {
        env.number_of_bot_cars = 3;
        mapped.push(format!(
            "{file}: DR_RACE_TYPE = HEAD_TO_BOT → 3 bot cars (the simapp's default)"
        ));
    }
    Ok(())
}

//! Experiments and manifests (paper §4, Tables 3–5).
//!
//! An **experiment** is one training stage, as a TOML table:
//!
//! ```toml
//! name = "tt_wide"
//! seed = 0
//! num_envs = 8            # vectorised envs (default 8)
//! # threads = 2           # env worker threads (default: one per core)
//! device = "auto"         # auto | cpu | cuda
//! iterations = 200
//! eval_interval = 10      # evaluate every N iterations (at least 1)
//! eval_episodes = 10      # episodes per training-time evaluation (0: no evaluation)
//! checkpoint_interval = 10
//! final_checkpoint = "last" # last | best (highest training-time evaluation progress)
//! # init_from = "runs/x/checkpoints/iter_000200.json"  # or, in a manifest, an experiment name
//! race_type = "time_trial" # time_trial | object_avoidance | head_to_bot (shorthand)
//! [env]                   # racer_sim::config::EnvConfig (GT key names; upper-case aliases)
//! world_name = "reInvent2019_wide"
//! [ppo]                   # racer_rl::PpoConfig (Table 3 defaults)
//! learning_rate = 3e-4
//! [policy]                # racer_rl::PolicyConfig
//! ```
//!
//! `race_type` sets the obstacle/bot counts and the reward function
//! ([`EnvConfig::with_race_type`]); keys given explicitly in `[env]`
//! (`number_of_obstacles`, `object_positions`, `number_of_bot_cars`, `reward_function`) win
//! over it. `ppo.total_iterations` (used only by `anneal_lr` and `anneal_ent`) is set to `iterations`.
//!
//! A **manifest** lists stages: top-level `out_dir`, `final_eval_episodes` (20),
//! `final_eval_seed`, `final_eval_max_steps` (100 000), `race_laps` (3: the laps of the
//! league-format races after the final evaluation), `race_checkpoints` (false: also race
//! every saved checkpoint of each stage, for the report's lap-time-vs-training-time figure),
//! `final_eval_tracks` (the three project tracks: where the final evaluation drives every
//! time-trial agent, e.g. a list of held-out tracks),
//! an optional `[defaults]` experiment table merged under every
//! `[[experiment]]` (TOML tables merged key by key, nested tables recursively; the
//! experiment's own keys win). `init_from` naming another experiment of the manifest makes
//! it a dependency; stages run in dependency order, and cycles are errors.

use anyhow::{anyhow, bail, Context};
use racer_rl::{DeviceChoice, PolicyConfig, PpoConfig};
use racer_sim::config::{ConfigError, EnvConfig};
use racer_sim::scenario::RaceType;
use racer_sim::EnvShared;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn default_num_envs() -> usize {
    8
}
fn default_true() -> bool {
    true
}

fn default_ten() -> u64 {
    10
}
fn default_eval_episodes() -> usize {
    10
}

/// One training stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Stage name; also its directory under the manifest's `out_dir`.
    pub name: String,
    /// Seeds the network init, the sampling RNG and the training envs.
    #[serde(default)]
    pub seed: u64,
    /// Vectorised training envs.
    #[serde(default = "default_num_envs")]
    pub num_envs: usize,
    /// Env worker threads (default: one per core, at most one per env).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
    #[serde(default)]
    pub device: DeviceChoice,
    /// PPO iterations (rollout + update).
    pub iterations: u64,
    #[serde(default = "default_ten")]
    pub eval_interval: u64,
    #[serde(default = "default_eval_episodes")]
    pub eval_episodes: usize,
    #[serde(default = "default_ten")]
    pub checkpoint_interval: u64,
    /// Write `training-simtrace/<N>-iteration.csv` (env 0's episodes, DRfC's layout; on by
    /// default).
    #[serde(default = "default_true")]
    pub training_simtrace: bool,
    /// Warm start (weights only, fresh optimizer, counters at 0 — paper §4.1): a checkpoint
    /// JSON, a stage directory (its `DONE` checkpoint), or in a manifest an experiment name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<String>,
    /// Which checkpoint is the stage's result, named in its `DONE`: the final evaluation,
    /// the league races and warm starts from the stage use it.
    #[serde(default)]
    pub final_checkpoint: FinalCheckpoint,
    /// Shorthand for the obstacle/bot counts and reward of a race type.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub race_type: Option<RaceType>,
    #[serde(default)]
    pub env: EnvConfig,
    #[serde(default)]
    pub ppo: PpoConfig,
    #[serde(default)]
    pub policy: PolicyConfig,
}

/// Which of a stage's checkpoints it hands on (`final_checkpoint`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FinalCheckpoint {
    /// The checkpoint at the last iteration.
    #[default]
    Last,
    /// The checkpoint whose training-time evaluation had the highest mean progress, ties to
    /// the later one: DRfC's best model (`DR_TRAIN_BEST_MODEL_METRIC=progress`) and SB3's
    /// `EvalCallback` best model. The training-time evaluation drives other episodes
    /// (`seed` + 1 000 000) than the final evaluation (`final_eval_seed`), so choosing by it
    /// does not choose by the final evaluation's own episodes.
    Best,
}

/// A list of stages with shared defaults.
#[derive(Debug, Clone)]
pub struct Manifest {
    /// Where the run goes (relative paths: relative to the working directory).
    pub out_dir: PathBuf,
    /// Episodes per cell of the final evaluation.
    pub final_eval_episodes: usize,
    /// Seed of the final evaluation's obstacle and bot placement.
    pub final_eval_seed: u64,
    /// Step cap of a final-evaluation episode (100 000).
    pub final_eval_max_steps: u64,
    /// Laps of each league-format race after the final evaluation (3).
    pub race_laps: u32,
    /// Also race every saved checkpoint of every stage on its native scenario (false).
    pub race_checkpoints: bool,
    /// The tracks of the final evaluation's time-trial cells (the three project tracks).
    pub final_eval_tracks: Vec<String>,
    /// Stages in file order.
    pub experiments: Vec<Experiment>,
    /// The manifest's text, as read.
    pub text: String,
}

/// Merges `over` into `base`: keys of `over` win; tables are merged recursively.
pub fn merge_tables(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

fn parse_table(text: &str, file: &str) -> anyhow::Result<toml::Table> {
    text.parse::<toml::Table>().map_err(|e| anyhow!("{file}: {e}"))
}

/// Where an experiment's keys were written, so that errors cite the user's file and line
/// (`configs/x.toml:20: experiment `a`: `ppo.lr` ...`), even for a manifest experiment
/// whose keys are merged from `[defaults]` and its own `[[experiment]]` table.
#[derive(Debug, Clone)]
pub struct Origin {
    /// The file, as the user named it.
    pub file: String,
    /// "experiment `name`".
    pub what: String,
    /// The file's text; `None` gives no line numbers.
    text: Option<String>,
    /// Tables the keys may be written in, searched in order: `[]` is the whole file,
    /// `["experiment", "3"]` the 4th `[[experiment]]`, `["defaults"]` the defaults.
    roots: Vec<Vec<String>>,
}

impl Origin {
    /// An experiment that is the whole of `file` (`racer train CONFIG`).
    pub fn whole_file(file: &str, text: &str, what: String) -> Self {
        Origin {
            file: file.to_string(),
            what,
            text: Some(text.to_string()),
            roots: vec![vec![]],
        }
    }

    /// The `index`-th `[[experiment]]` of a manifest, over its `[defaults]`.
    pub fn manifest_entry(file: &str, text: &str, index: usize, what: String) -> Self {
        Origin {
            file: file.to_string(),
            what,
            text: Some(text.to_string()),
            roots: vec![vec!["experiment".into(), index.to_string()], vec!["defaults".into()]],
        }
    }

    /// `file:line` of the dotted `key` (or of its nearest written parent), else `file`.
    pub fn at(&self, key: &str) -> String {
        match self.line_of(key) {
            Some(l) => format!("{}:{l}", self.file),
            None => self.file.clone(),
        }
    }

    fn line_of(&self, key: &str) -> Option<usize> {
        let text = self.text.as_deref()?;
        let doc = toml_edit::ImDocument::parse(text).ok()?;
        let segs: Vec<&str> = key.split('.').filter(|s| !s.is_empty()).collect();
        for root in &self.roots {
            let Some(mut table) = descend(doc.as_table(), root) else {
                continue;
            };
            // The deepest segment of `key` written in this root: an unknown key's own line,
            // or the line of the table it should have been in.
            let mut found = None;
            for (i, seg) in segs.iter().enumerate() {
                let Some((k, item)) = table.get_key_value(seg) else {
                    break;
                };
                let span = k.span().or_else(|| item.span());
                if let Some(sp) = span {
                    found = Some(sp.start);
                }
                match item.as_table_like() {
                    Some(t) if i + 1 < segs.len() => table = t,
                    _ => break,
                }
            }
            if let Some(pos) = found {
                return Some(text[..pos.min(text.len())].matches('\n').count() + 1);
            }
        }
        None
    }
}

/// The table at `path` (`["experiment", "3"]` indexes an array of tables).
fn descend<'a>(root: &'a toml_edit::Table, path: &[String]) -> Option<&'a dyn toml_edit::TableLike> {
    let mut t: &dyn toml_edit::TableLike = root;
    let mut i = 0;
    while i < path.len() {
        let item = t.get(&path[i])?;
        if let Some(arr) = item.as_array_of_tables() {
            let k: usize = path.get(i + 1)?.parse().ok()?;
            t = arr.get(k)?;
            i += 2;
        } else {
            t = item.as_table_like()?;
            i += 1;
        }
    }
    Some(t)
}

/// The `[env]` keys that override a `race_type` shorthand when given explicitly.
const RACE_KEYS: &[(&str, &str)] = &[
    ("number_of_obstacles", "NUMBER_OF_OBSTACLES"),
    ("object_positions", "OBJECT_POSITIONS"),
    ("number_of_bot_cars", "NUMBER_OF_BOT_CARS"),
    ("reward_function", "reward_function"),
];

impl Experiment {
    /// The learner's settings of this experiment: its PPO, network, seed and device.
    pub fn trainer_config(&self) -> racer_rl::TrainerConfig {
        racer_rl::TrainerConfig {
            ppo: self.ppo.clone(),
            policy: self.policy.clone(),
            seed: self.seed,
            device: self.device,
        }
    }

    /// Builds an experiment from a (merged) TOML table; errors cite `origin`'s file and the
    /// line of the offending key.
    pub fn from_table_in(table: &toml::Table, origin: &Origin) -> anyhow::Result<Self> {
        let value = toml::Value::Table(table.clone());
        let mut exp: Experiment = serde_path_to_error::deserialize(value).map_err(|e| {
            let key = e.path().to_string();
            let key = if key == "." { String::new() } else { key };
            let at = origin.at(&key);
            // The message alone: toml appends "in `table`", which the key already says.
            let inner = e.into_inner().message().trim().to_string();
            if key.is_empty() {
                anyhow!("{at}: {}: {inner}", origin.what)
            } else {
                anyhow!("{at}: {}: `{key}`: {inner}", origin.what)
            }
        })?;
        if let Some(rt) = exp.race_type {
            let explicit = table.get("env").and_then(|v| v.as_table()).cloned().unwrap_or_default();
            let user = exp.env.clone();
            exp.env = exp.env.with_race_type(rt);
            for (k, alias) in RACE_KEYS {
                if explicit.contains_key(*k) || explicit.contains_key(*alias) {
                    match *k {
                        "number_of_obstacles" => exp.env.number_of_obstacles = user.number_of_obstacles,
                        "object_positions" => exp.env.object_positions = user.object_positions.clone(),
                        "number_of_bot_cars" => exp.env.number_of_bot_cars = user.number_of_bot_cars,
                        _ => exp.env.reward_function = user.reward_function.clone(),
                    }
                }
            }
        }
        exp.ppo.total_iterations = exp.iterations;
        // A reward file is named relative to the file that names it.
        exp.env
            .resolve_reward_path(Path::new(&origin.file).parent().unwrap_or(Path::new("")));
        Ok(exp)
    }

    /// Reads a single-experiment TOML file (`racer train`).
    pub fn from_file(path: &Path) -> anyhow::Result<Self> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).with_context(|| format!("reading experiment config {file}"))?;
        let table = parse_table(&text, &file)?;
        let name = table.get("name").and_then(|v| v.as_str()).unwrap_or("?").to_string();
        let origin = Origin::whole_file(&file, &text, format!("experiment `{name}`"));
        let exp = Self::from_table_in(&table, &origin)?;
        exp.validate(&origin, true)?;
        Ok(exp)
    }

    /// Checks every value that cannot work; errors name the file and line, the experiment,
    /// the key and what was expected. `init_is_path`: `init_from` must be an existing file or
    /// stage directory (single-experiment files; in a manifest names are resolved separately).
    pub fn validate(&self, origin: &Origin, init_is_path: bool) -> anyhow::Result<()> {
        let name = &self.name;
        let what = &origin.what;
        let err = |key: &str, msg: String| anyhow!("{}: {what}: `{key}` {msg}", origin.at(key));
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            return Err(err(
                "name",
                format!("= {name:?}: expected a non-empty name of letters, digits, '_' or '-'"),
            ));
        }
        if self.iterations == 0 {
            return Err(err("iterations", "= 0: expected at least 1".into()));
        }
        if self.num_envs == 0 {
            return Err(err("num_envs", "= 0: expected at least 1".into()));
        }
        if self.threads == Some(0) {
            return Err(err("threads", "= 0: expected at least 1 (or leave it out)".into()));
        }
        if self.checkpoint_interval == 0 {
            return Err(err(
                "checkpoint_interval",
                "= 0: expected at least 1 (iterations between checkpoints; the paper uses 10)".into(),
            ));
        }
        if self.eval_interval == 0 {
            return Err(err(
                "eval_interval",
                "= 0: expected at least 1 (iterations between training-time evaluations; to turn \
                 them off, set eval_episodes = 0)"
                    .into(),
            ));
        }
        if self.final_checkpoint == FinalCheckpoint::Best {
            if self.eval_episodes == 0 {
                return Err(err(
                    "final_checkpoint",
                    "= \"best\" needs training-time evaluations to choose by: expected eval_episodes ≥ 1".into(),
                ));
            }
            if !self.checkpoint_interval.is_multiple_of(self.eval_interval) {
                return Err(err(
                    "final_checkpoint",
                    format!(
                        "= \"best\" chooses among checkpoints that have an evaluation: expected \
                         checkpoint_interval ({}) to be a multiple of eval_interval ({})",
                        self.checkpoint_interval, self.eval_interval
                    ),
                ));
            }
        }
        self.ppo.validate(self.num_envs).map_err(|e| match e {
            racer_rl::RlError::InvalidField { field, value, expected } => {
                err(&field, format!("= {value}: expected {expected}"))
            }
            other => anyhow!("{}: {what}: {other}", origin.at("ppo")),
        })?;
        self.env.validate().map_err(|e| match e {
            ConfigError::Invalid { field, message } => err(&format!("env.{field}"), format!(": {message}")),
            other => anyhow!("{}: {what}: [env]: {other}", origin.at("env")),
        })?;
        // Building the env resolves the track (built-in name or waypoint file), the sensors
        // and the reward function (a Python file is compiled here, so its syntax errors
        // come before any training).
        if self.env.extra_world_names.len() >= self.num_envs {
            return Err(err(
                "env.extra_world_names",
                format!(
                    "lists {} more tracks for {} envs: expected at most num_envs − 1 (each track needs an env)",
                    self.env.extra_world_names.len(),
                    self.num_envs
                ),
            ));
        }
        EnvShared::new_per_track(&self.env, racer_python::PYTHON_REWARDS).map_err(|e| {
            if let racer_sim::EnvBuildError::Reward(r) = &e {
                return err("env.reward_function", format!("= {:?}: {r}", self.env.reward_function));
            }
            if let racer_sim::EnvBuildError::ExtraTrack { index, error } = &e {
                return err(
                    &format!("env.extra_world_names[{index}]"),
                    format!("= {:?}: {error}", self.env.extra_world_names[*index]),
                );
            }
            err(
                "env.world_name",
                format!(
                    "= {:?}: {e} (expected a built-in track such as reInvent2019_wide, \
                     reInvent2019_track, Vegas_track, or a .npy/.csv waypoint file)",
                    self.env.world_name
                ),
            )
        })?;
        if init_is_path {
            if let Some(init) = &self.init_from {
                resolve_init_path(Path::new(init)).map_err(|e| err("init_from", format!("= {init:?}: {e:#}")))?;
            }
        }
        Ok(())
    }

    /// The DeepRacer `model_metadata.json` fields stored in every checkpoint.
    pub fn model_metadata(&self) -> serde_json::Value {
        self.env.model_metadata()
    }

    /// The resolved experiment as TOML (the stage's `config.toml`).
    pub fn to_toml(&self) -> anyhow::Result<String> {
        toml::to_string(self).context("serialising the resolved experiment")
    }
}

/// A checkpoint to warm-start from: a checkpoint JSON, or a stage directory (the checkpoint
/// named in its `DONE`, else its latest checkpoint).
pub fn resolve_init_path(p: &Path) -> anyhow::Result<PathBuf> {
    if p.is_dir() {
        let done = p.join("DONE");
        if done.is_file() {
            let text = std::fs::read_to_string(&done).with_context(|| format!("reading {}", done.display()))?;
            return Ok(PathBuf::from(text.trim()));
        }
        return racer_rl::checkpoint::latest_in(&p.join("checkpoints"))?
            .ok_or_else(|| anyhow!("{} has no DONE and no checkpoints/", p.display()));
    }
    if p.is_file() {
        racer_rl::checkpoint::read_meta(p)?;
        return Ok(p.to_path_buf());
    }
    bail!("no such checkpoint file or stage directory")
}

impl Manifest {
    /// Reads and validates a manifest.
    pub fn from_file(path: &Path) -> anyhow::Result<Self> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).with_context(|| format!("reading manifest {file}"))?;
        Self::from_str(&text, &file)
    }

    /// Parses and validates manifest text; `file` names it in errors.
    pub fn from_str(text: &str, file: &str) -> anyhow::Result<Self> {
        let top = parse_table(text, file)?;
        for k in top.keys() {
            if ![
                "out_dir",
                "final_eval_episodes",
                "final_eval_seed",
                "final_eval_max_steps",
                "race_laps",
                "race_checkpoints",
                "final_eval_tracks",
                "defaults",
                "experiment",
            ]
            .contains(&k.as_str())
            {
                bail!(
                    "{file}: unknown key `{k}`: expected out_dir, final_eval_episodes, final_eval_seed, \
                     final_eval_max_steps, race_laps, race_checkpoints, final_eval_tracks, [defaults] or \
                     [[experiment]]"
                );
            }
        }
        let out_dir = match top.get("out_dir") {
            Some(toml::Value::String(s)) if !s.is_empty() => PathBuf::from(s),
            Some(v) => bail!("{file}: `out_dir` = {v}: expected a directory path string"),
            None => bail!("{file}: `out_dir` is missing: expected a directory path string"),
        };
        let int = |k: &str, default: i64| -> anyhow::Result<i64> {
            match top.get(k) {
                None => Ok(default),
                Some(toml::Value::Integer(i)) if *i >= 0 => Ok(*i),
                Some(v) => bail!("{file}: `{k}` = {v}: expected an integer ≥ 0"),
            }
        };
        let final_eval_episodes = int("final_eval_episodes", 20)? as usize;
        if final_eval_episodes == 0 {
            bail!("{file}: `final_eval_episodes` = 0: expected at least 1");
        }
        let final_eval_seed = int("final_eval_seed", 2_000_000)? as u64;
        let final_eval_max_steps = int("final_eval_max_steps", 100_000)? as u64;
        if final_eval_max_steps == 0 {
            bail!("{file}: `final_eval_max_steps` = 0: expected at least 1");
        }
        let race_laps = int("race_laps", 3)?;
        if !(1..=1000).contains(&race_laps) {
            bail!("{file}: `race_laps` = {race_laps}: expected 1 to 1000 laps");
        }
        let race_checkpoints = match top.get("race_checkpoints") {
            None => false,
            Some(toml::Value::Boolean(b)) => *b,
            Some(v) => bail!("{file}: `race_checkpoints` = {v}: expected true or false"),
        };
        let final_eval_tracks = match top.get("final_eval_tracks") {
            None => racer_sim::scenario::PAPER_TRACKS
                .iter()
                .map(|t| t.to_string())
                .collect(),
            Some(toml::Value::Array(a)) if !a.is_empty() => {
                let mut tracks: Vec<String> = Vec::new();
                for (i, v) in a.iter().enumerate() {
                    let Some(t) = v.as_str() else {
                        bail!("{file}: `final_eval_tracks[{i}]` = {v}: expected a track name or waypoint file");
                    };
                    tracks.push(t.to_string());
                }
                check_tracks(&tracks, |i, t| format!("{file}: `final_eval_tracks[{i}]` = {t:?}"))?;
                tracks
            }
            Some(v) => bail!("{file}: `final_eval_tracks` = {v}: expected a non-empty list of track names"),
        };
        let defaults = match top.get("defaults") {
            None => toml::Table::new(),
            Some(toml::Value::Table(t)) => t.clone(),
            Some(v) => bail!("{file}: `defaults` = {v}: expected a table [defaults]"),
        };
        if defaults.contains_key("name") {
            bail!("{file}: [defaults] `name`: expected no name in the defaults (each experiment has its own)");
        }
        let entries = match top.get("experiment") {
            Some(toml::Value::Array(a)) if !a.is_empty() => a.clone(),
            Some(_) => bail!("{file}: `experiment`: expected one or more [[experiment]] tables"),
            None => bail!("{file}: no [[experiment]] tables: expected at least one"),
        };
        let mut experiments = Vec::new();
        for (i, e) in entries.iter().enumerate() {
            let toml::Value::Table(t) = e else {
                bail!("{file}: experiment[{i}]: expected a table");
            };
            let name = match t.get("name") {
                Some(toml::Value::String(s)) => s.clone(),
                _ => bail!("{file}: experiment[{i}]: `name` is missing: expected a string"),
            };
            let mut merged = defaults.clone();
            merge_tables(&mut merged, t);
            let origin = Origin::manifest_entry(file, text, i, format!("experiment `{name}`"));
            let exp = Experiment::from_table_in(&merged, &origin)?;
            exp.validate(&origin, false)?;
            if experiments.iter().any(|x: &Experiment| x.name == exp.name) {
                bail!("{file}: experiment `{name}`: `name` is used twice: expected unique names");
            }
            experiments.push(exp);
        }
        let m = Manifest {
            out_dir,
            final_eval_episodes,
            final_eval_seed,
            final_eval_max_steps,
            race_laps: race_laps as u32,
            race_checkpoints,
            final_eval_tracks,
            experiments,
            text: text.to_string(),
        };
        m.order().map_err(|e| anyhow!("{file}: {e}"))?;
        // init_from that names no experiment must be a checkpoint path.
        for e in &m.experiments {
            if let Some(init) = &e.init_from {
                if m.get(init).is_none() {
                    resolve_init_path(Path::new(init)).map_err(|err| {
                        let names: Vec<&str> = m.experiments.iter().map(|x| x.name.as_str()).collect();
                        anyhow!(
                            "{file}: experiment `{}`: `init_from` = {init:?}: names no experiment of this \
                             manifest (expected one of {}) and is not a checkpoint ({err:#})",
                            e.name,
                            names.join(", ")
                        )
                    })?;
                }
            }
        }
        Ok(m)
    }

    /// The experiment called `name`.
    pub fn get(&self, name: &str) -> Option<&Experiment> {
        self.experiments.iter().find(|e| e.name == name)
    }

    /// The stage an experiment warm-starts from, when it is another experiment.
    pub fn parent(&self, e: &Experiment) -> Option<&Experiment> {
        e.init_from.as_deref().and_then(|n| self.get(n))
    }

    /// Stage indices in dependency order (parents first, otherwise file order); errors on
    /// cycles.
    pub fn order(&self) -> anyhow::Result<Vec<usize>> {
        let idx: BTreeMap<&str, usize> = self
            .experiments
            .iter()
            .enumerate()
            .map(|(i, e)| (e.name.as_str(), i))
            .collect();
        let mut state = vec![0u8; self.experiments.len()]; // 0 new, 1 visiting, 2 done
        let mut out = Vec::new();
        fn visit(
            i: usize,
            m: &Manifest,
            idx: &BTreeMap<&str, usize>,
            state: &mut [u8],
            out: &mut Vec<usize>,
            path: &mut Vec<String>,
        ) -> anyhow::Result<()> {
            match state[i] {
                2 => return Ok(()),
                1 => {
                    path.push(m.experiments[i].name.clone());
                    bail!(
                        "experiment `{}`: `init_from` forms a cycle ({}): expected a chain that starts \
                         from an experiment without init_from",
                        m.experiments[i].name,
                        path.join(" -> ")
                    );
                }
                _ => {}
            }
            state[i] = 1;
            path.push(m.experiments[i].name.clone());
            if let Some(&p) = m.experiments[i].init_from.as_deref().and_then(|n| idx.get(n)) {
                visit(p, m, idx, state, out, path)?;
            }
            path.pop();
            state[i] = 2;
            out.push(i);
            Ok(())
        }
        for i in 0..self.experiments.len() {
            visit(i, self, &idx, &mut state, &mut out, &mut Vec::new())?;
        }
        Ok(out)
    }

    /// `--seed N`: every stage trains with seed N (the training envs' layouts and starts,
    /// the exploration noise, the minibatch order, a from-scratch network's weights), into
    /// `out_dir` + `-seedN`, so that the same manifest run with several seeds keeps each run
    /// apart. The final evaluation's episodes are the same for every seed (their seed is the
    /// protocol's, not the run's), so the runs' tables compare cell by cell.
    pub fn with_seed(mut self, seed: u64) -> Self {
        for e in &mut self.experiments {
            e.seed = seed;
        }
        self.suffix_out_dir(&format!("-seed{seed}"));
        self
    }

    /// Appends `suffix` to `out_dir`'s last component (`runs/recommended` → `runs/recommended-seed1`).
    fn suffix_out_dir(&mut self, suffix: &str) {
        let mut name = self.out_dir.file_name().map(|n| n.to_os_string()).unwrap_or_default();
        name.push(suffix);
        self.out_dir.set_file_name(name);
    }

    /// `--quick`: the same stages, shrunk to finish in minutes (documented in `racer pipeline
    /// --help`): iterations ÷ 50 (at least 2), 4 envs, a 256-step rollout in minibatches of
    /// 64, 80×60 cameras, evaluation every 2 iterations over 2 episodes, checkpoints every
    /// 2 iterations, 5 final evaluation episodes per cell, and `out_dir` + `-quick`.
    pub fn quick(mut self) -> Self {
        for e in &mut self.experiments {
            e.iterations = (e.iterations / 50).max(2);
            e.ppo.total_iterations = e.iterations;
            e.num_envs = 4;
            e.ppo.rollout_steps = 256;
            e.ppo.minibatch_size = 64;
            e.env.camera.width = 80;
            e.env.camera.height = 60;
            e.eval_interval = 2;
            e.eval_episodes = e.eval_episodes.min(2);
            e.checkpoint_interval = 2;
        }
        self.final_eval_episodes = 5;
        self.suffix_out_dir("-quick");
        self
    }
}

/// Checks a set of evaluation tracks before any is driven (a set takes minutes): each
/// listed once, each a built-in track or a waypoint file that loads. `label(i, track)`
/// names entry i in the error (the manifest key, or the command-line flag).
pub fn check_tracks(tracks: &[String], label: impl Fn(usize, &str) -> String) -> anyhow::Result<()> {
    for (i, t) in tracks.iter().enumerate() {
        if tracks[..i].contains(t) {
            anyhow::bail!("{} is listed twice: expected each track once", label(i, t));
        }
        racer_sim::track::Track::resolve(t, Default::default())
            .map_err(|e| anyhow::anyhow!("{}: {e} (`racer tracks` lists the built-in ones)", label(i, t)))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(body: &str) -> anyhow::Result<Manifest> {
        Manifest::from_str(body, "bad.toml")
    }

    const BASE: &str = r#"
out_dir = "runs/x"
[defaults]
iterations = 2
num_envs = 2
env.sensor = ["LIDAR"]
ppo.rollout_steps = 64
ppo.minibatch_size = 32
"#;

    fn with(extra: &str) -> String {
        format!("{BASE}\n{extra}")
    }

    #[track_caller]
    fn expect_err(body: &str, needles: &[&str]) {
        let e = format!("{:#}", manifest(body).expect_err("config should be rejected"));
        for n in needles {
            assert!(e.contains(n), "error {e:?} lacks {n:?}");
        }
    }

    #[test]
    fn shipped_configs_parse_and_validate() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        for f in ["paper.toml", "quick.toml"] {
            let m = Manifest::from_file(&root.join(f)).unwrap_or_else(|e| panic!("{f}: {e:#}"));
            assert_eq!(m.experiments.len(), 5, "{f}");
            let names: Vec<_> = m
                .order()
                .unwrap()
                .iter()
                .map(|&i| m.experiments[i].name.clone())
                .collect();
            assert_eq!(
                names,
                ["tt_wide", "tt_track", "tt_vegas", "oa_part2", "h2b_part2"],
                "{f}"
            );
        }
        let m = Manifest::from_file(&root.join("paper.toml")).unwrap();
        let g = |n: &str| m.get(n).unwrap();
        assert_eq!(g("tt_wide").iterations, 200);
        assert_eq!(g("tt_wide").init_from, None);
        assert_eq!(g("tt_track").iterations, 100);
        assert_eq!(g("tt_track").init_from.as_deref(), Some("tt_wide"));
        assert_eq!(g("tt_track").env.world_name, "reInvent2019_track");
        assert_eq!(g("tt_vegas").env.world_name, "Vegas_track");
        assert_eq!(g("tt_vegas").init_from.as_deref(), Some("tt_track"));
        for n in ["oa_part2", "h2b_part2"] {
            assert_eq!(g(n).iterations, 150);
            assert_eq!(g(n).init_from.as_deref(), Some("tt_vegas"));
            assert_eq!(g(n).ppo.learning_rate, 1e-4);
            assert_eq!(g(n).ppo.ent_coef, 0.02);
            assert_eq!(g(n).env.world_name, "reInvent2019_wide");
        }
        assert_eq!(g("oa_part2").env.race_type(), RaceType::ObjectAvoidance);
        assert_eq!(g("oa_part2").env.number_of_obstacles, 6);
        assert_eq!(g("h2b_part2").env.race_type(), RaceType::HeadToBot);
        assert_eq!(g("tt_wide").env.race_type(), RaceType::TimeTrial);
        // Everything else is Table 3 / the simulator's defaults.
        assert_eq!(g("tt_wide").ppo, PpoConfig::default());
        assert_eq!(g("tt_wide").policy, PolicyConfig::default());
        assert_eq!(
            g("tt_track").ppo,
            PpoConfig {
                total_iterations: 100,
                ..PpoConfig::default()
            }
        );
        assert_eq!(g("tt_wide").env, EnvConfig::default());
    }

    #[test]
    fn defaults_merge_recursively() {
        let m = manifest(&with(
            r#"
[[experiment]]
name = "a"
env.world_name = "Vegas_track"
ppo.learning_rate = 1e-3
"#,
        ))
        .unwrap();
        let a = &m.experiments[0];
        assert_eq!(a.env.world_name, "Vegas_track");
        assert_eq!(a.env.sensor, vec![racer_sim::config::Sensor::Lidar]);
        assert_eq!(a.ppo.rollout_steps, 64);
        assert_eq!(a.ppo.learning_rate, 1e-3);
        assert_eq!(a.num_envs, 2);
    }

    #[test]
    fn explicit_env_keys_win_over_race_type() {
        let m = manifest(&with(
            "[[experiment]]\nname = \"a\"\nrace_type = \"object_avoidance\"\nenv.number_of_obstacles = 3\n",
        ))
        .unwrap();
        assert_eq!(m.experiments[0].env.number_of_obstacles, 3);
        assert_eq!(m.experiments[0].env.reward_function, "object_avoidance");
    }

    #[test]
    fn resolved_config_round_trips() {
        // The manifests the project ships parse, and each resolved experiment round-trips
        // (ablation_part2.toml starts from a trained checkpoint, so it needs a run first).
        // fast.toml's reward is a Python file, as the program checks it.
        for name in [
            "paper",
            "quick",
            "fast",
            "fast_discrete",
            "fast_wide_lownoise",
            "generalization",
        ] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/{name}.toml"));
            let m = Manifest::from_file(&path).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            assert!(!m.experiments.is_empty(), "{name}");
            for e in &m.experiments {
                let text = e.to_toml().unwrap();
                let t = parse_table(&text, "x").unwrap();
                let back = Experiment::from_table_in(&t, &Origin::whole_file("x", &text, "x".into())).unwrap();
                assert_eq!(&back, e, "{name}");
            }
        }
        let fast = shipped_manifest("fast.toml");
        let e = &fast.experiments[0].env;
        assert_eq!(e.car.model, racer_sim::car::CarModel::Dynamic);
        assert_eq!(e.action_space.type_name(), "continuous");
        assert_eq!((fast.race_laps, fast.race_checkpoints), (20, true));
        // fast_wide_lownoise.toml's stages are fast.toml's fast_wide and fast_track with less
        // exploration noise and nothing else changed but the stage's length and how often it
        // is checkpointed.
        let lownoise = shipped_manifest("fast_wide_lownoise.toml");
        for (stage, original) in [
            ("fast_wide_lownoise", "fast_wide"),
            ("fast_track_lownoise", "fast_track"),
        ] {
            let loud = fast.get(original).unwrap();
            let mut quiet = lownoise.get(stage).unwrap().clone();
            assert_eq!((quiet.policy.log_std_init, quiet.ppo.ent_coef), (-1.2, 0.0));
            assert_ne!((loud.policy.log_std_init, loud.ppo.ent_coef), (-1.2, 0.0));
            quiet.policy.log_std_init = loud.policy.log_std_init;
            quiet.ppo.ent_coef = loud.ppo.ent_coef;
            quiet.name.clone_from(&loud.name);
            quiet.iterations = loud.iterations;
            quiet.ppo.total_iterations = loud.ppo.total_iterations;
            quiet.checkpoint_interval = loud.checkpoint_interval;
            assert_eq!(&quiet, loud, "{stage}");
        }
        assert_eq!((lownoise.race_laps, lownoise.race_checkpoints), (20, true));
        let discrete = shipped_manifest("fast_discrete.toml");
        let e = &discrete.experiments[0].env;
        let racer_sim::action::ActionSpace::Discrete(actions) = &e.action_space else {
            panic!("fast_discrete.toml: expected a discrete action space");
        };
        let mut speeds: Vec<f64> = actions.iter().map(|a| a.speed).collect();
        speeds.sort_by(f64::total_cmp);
        speeds.dedup();
        assert_eq!((actions.len(), speeds), (15, vec![1.5, 2.5, 3.5]));
    }

    /// How far apart two built-in tracks' circuits are, wherever each file places it: the
    /// mean distance from `a`'s centreline waypoints to `b`'s centreline (the track's own
    /// projection), with `a` moved so that both mean waypoints coincide.
    fn centreline_distance(a: &str, b: &str) -> f64 {
        use racer_sim::geometry::Vec2;
        use racer_sim::track::{LoadOptions, Track};
        let load = |name: &str| Track::builtin(name, LoadOptions::default()).unwrap();
        let (ta, tb) = (load(a), load(b));
        let mean = |t: &Track| {
            let n = t.waypoints().len() as f64;
            t.waypoints()
                .iter()
                .fold(Vec2::new(0.0, 0.0), |m, p| m + Vec2::new(p[0] / n, p[1] / n))
        };
        let shift = mean(&tb) - mean(&ta);
        let on_b = |p: &[f64; 2]| tb.center().project(Vec2::new(p[0], p[1]) + shift).dist;
        ta.waypoints().iter().map(on_b).sum::<f64>() / ta.waypoints().len() as f64
    }

    #[test]
    fn generalization_toml_holds_out_its_final_evaluation_tracks_and_every_cell_builds() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/generalization.toml");
        let m = Manifest::from_file(&path).unwrap();
        let mut training: Vec<&str> = Vec::new();
        for e in &m.experiments {
            training.push(&e.env.world_name);
            training.extend(e.env.extra_world_names.iter().map(String::as_str));
        }
        assert!(m.final_eval_tracks.len() >= 20, "{:?}", m.final_eval_tracks);
        // Not a training track under another name either: the simapp ships one circuit as
        // several tracks (directions, floors, road widths), and their centrelines lie within
        // 0.1 m of each other; distinct circuits lie 0.4 m and more apart.
        let same_circuit = 0.25;
        assert!(
            centreline_distance("2024_reinvent_champ_cw", "2022_summit_speedway") < same_circuit,
            "the measure must see a narrower copy of a circuit as the same circuit"
        );
        assert!(centreline_distance("reinvent_wood", "reInvent2019_wide") < same_circuit);
        for t in &m.final_eval_tracks {
            assert!(!training.contains(&t.as_str()), "{t} is a training track");
            for tr in &training {
                let d = centreline_distance(t, tr);
                assert!(d > same_circuit, "{t} is {tr}'s circuit ({d:.2} m apart)");
            }
        }
        // The final evaluation's env of every cell builds: randomisation included (a road
        // wider than a track's borders allow would fail only after hours of training).
        let cells = crate::commands::pipeline::plan(&m);
        assert!(cells.len() > 4 * 20, "{}", cells.len());
        for c in cells {
            let e = m.get(&c.agent).unwrap();
            let venue = racer_sim::scenario::Venue::Track {
                track: &c.track,
                race: c.race,
            };
            let protocol = racer_sim::scenario::EvalProtocol::final_eval(20, 0, 10);
            let mut env = racer_sim::scenario::evaluation_config(&e.env, &venue, &protocol);
            // The sensors, car and randomisation are what is checked, not the Python reward.
            env.reward_function = "time_trial".into();
            racer_sim::EnvShared::new(&env).unwrap_or_else(|err| panic!("{} on {}: {err}", c.agent, c.track));
        }
    }

    #[test]
    fn memory_h2b_toml_grows_one_feed_forward_agent_into_a_frame_stack_and_a_gru() {
        use racer_rl::WarmStart;
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let dir = std::env::temp_dir().join(format!("racer-memory-h2b-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        // An untrained gen_dr (the paper's network, as generalization.toml builds it)
        // stands in for the trained one the manifest starts from. (Its manifest's fast
        // agents train on a Python reward, checked when it is read.)
        let gen = Manifest::from_file(&root.join("generalization.toml")).unwrap();
        let tt = untrained_trainer(gen.get("gen_dr").unwrap());
        let ckpt = tt.save_checkpoint(&dir, "iter_000000", None).unwrap();
        let text = std::fs::read_to_string(root.join("memory_h2b.toml")).unwrap();
        let key = "init_from = \"runs/generalization/gen_dr\"";
        assert!(text.contains(key));
        let text = text.replace(key, &format!("init_from = {:?}", ckpt.display().to_string()));
        let m = Manifest::from_str(&text, "memory_h2b.toml").unwrap();
        let names: Vec<&str> = m.experiments.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(names, ["h2b_ff", "h2b_stack4", "h2b_gru"]);
        for e in &m.experiments {
            assert_eq!(e.race_type, Some(RaceType::HeadToBot), "{}", e.name);
            let fit = untrained_trainer(e)
                .warm_start(&ckpt)
                .unwrap_or_else(|err| panic!("{}: {err}", e.name));
            match e.name.as_str() {
                "h2b_ff" => assert_eq!(fit, WarmStart::default()),
                "h2b_stack4" => {
                    // Every first layer, of both eyes and of the LiDAR, reads the stack.
                    assert_eq!(
                        fit.widened,
                        [
                            "encoder.lidar.conv1.weight",
                            "encoder.stereo.left.conv1.weight",
                            "encoder.stereo.right.conv1.weight"
                        ]
                    );
                    assert!(fit.fresh.is_empty(), "{:?}", fit.fresh);
                }
                _ => {
                    // The heads read the GRU's state beside the latent: their first layers
                    // widen with zeros, and only the GRU starts fresh.
                    assert_eq!(fit.widened, ["actor.hidden.0.weight", "critic.hidden.0.weight"]);
                    assert!(fit.fresh.iter().any(|n| n == "memory.weight_hh"), "{:?}", fit.fresh);
                    assert!(fit.fresh.iter().all(|n| n.starts_with("memory.")), "{:?}", fit.fresh);
                }
            }
        }
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn gru_h2b_toml_is_the_recipes_head_to_bot_with_a_gru_that_starts_as_its_warm_start() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let dir = std::env::temp_dir().join(format!("racer-gru-h2b-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let rec = shipped_manifest("recommended.toml");
        // An untrained tt_vegas stands in for the recipe's trained one.
        let ckpt = untrained_trainer(rec.get("tt_vegas").unwrap())
            .save_checkpoint(&dir, "iter_000000", None)
            .unwrap();
        let text = std::fs::read_to_string(root.join("gru_h2b.toml")).unwrap();
        let key = "init_from = \"runs/recommended/tt_vegas\"";
        assert!(text.contains(key));
        let text = text.replace(key, &format!("init_from = {:?}", ckpt.display().to_string()));
        let m = Manifest::from_str(&text, &root.join("gru_h2b.toml").display().to_string()).unwrap();
        assert_eq!(m.final_eval_episodes, rec.final_eval_episodes);
        let [gru] = &m.experiments[..] else {
            panic!("one experiment expected")
        };
        assert_eq!(gru.policy.gru_hidden, 128);
        // Everything else is the control's: the recipe's head-to-bot stage.
        let mut same = gru.clone();
        let control = rec.get("h2b").unwrap();
        same.name.clone_from(&control.name);
        same.init_from.clone_from(&control.init_from);
        same.policy.gru_hidden = control.policy.gru_hidden;
        assert_eq!(&same, control);
        // And it starts as the checkpoint: only the GRU is fresh.
        let fit = untrained_trainer(gru).warm_start(&ckpt).unwrap();
        assert_eq!(fit.widened, ["actor.hidden.0.weight", "critic.hidden.0.weight"]);
        assert!(fit.fresh.iter().all(|n| n.starts_with("memory.")), "{:?}", fit.fresh);
        let _ = std::fs::remove_dir_all(dir);
    }

    /// A fresh trainer for experiment `e`'s network, on the CPU: what a warm start fits into.
    fn untrained_trainer(e: &Experiment) -> racer_rl::Trainer {
        let shared = racer_sim::EnvShared::with_provider(&e.env, racer_python::PYTHON_REWARDS).unwrap();
        let cfg = racer_rl::TrainerConfig {
            device: DeviceChoice::Cpu,
            ..e.trainer_config()
        };
        racer_rl::Trainer::new(cfg, shared.obs_spec(), &shared.action_space().spec()).unwrap()
    }

    /// A manifest the project ships in `configs/`.
    fn shipped_manifest(name: &str) -> Manifest {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs").join(name);
        Manifest::from_file(&file).unwrap_or_else(|e| panic!("{name}: {e:#}"))
    }

    /// A shipped manifest whose `init_from = "{trained}"` (a run it needs first) is replaced by
    /// a stand-in checkpoint: any checkpoint will do for reading the manifest. Its Python
    /// reward files are checked as it is read.
    fn manifest_from_a_stand_in(name: &str, trained: &str) -> Manifest {
        use racer_rl::{Trainer, TrainerConfig};
        use racer_sim::VectorEnv;
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs").join(name);
        let dir = std::env::temp_dir().join(format!("racer-stand-in-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cartpole = racer_rl::envs::CartPole::new(1);
        let t = Trainer::new(
            TrainerConfig::default(),
            cartpole.observation_spec(),
            cartpole.action_spec(),
        )
        .unwrap();
        let ckpt = t.save_checkpoint(&dir, "iter_000000", None).unwrap();
        let text = std::fs::read_to_string(&file).unwrap();
        let key = format!("init_from = {trained:?}");
        assert!(text.contains(&key), "{name} has no {key}");
        let text = text.replace(&key, &format!("init_from = {:?}", ckpt.display().to_string()));
        let m = Manifest::from_str(&text, &file.display().to_string()).unwrap();
        let _ = std::fs::remove_dir_all(dir);
        m
    }

    #[test]
    fn ablation_part2_scale_toml_changes_one_thing_per_stage_against_its_control() {
        let m = manifest_from_a_stand_in("ablation_part2_scale.toml", "runs/generalization/gen_dr");
        let get = |n: &str| m.get(n).unwrap_or_else(|| panic!("no stage {n}")).clone();
        // Each stage, with its one change undone, is its control.
        let undo = |mut e: Experiment, control: &Experiment| {
            e.name.clone_from(&control.name);
            e.ppo.normalize_reward = control.ppo.normalize_reward;
            e.env.reward_function.clone_from(&control.env.reward_function);
            e
        };
        let control = get("oa_paper_reward");
        assert_eq!(control.env.reward_function, "object_avoidance");
        assert!(!control.ppo.clip_value_loss && !control.ppo.normalize_reward);
        for (stage, parent, scaled, lanes) in [
            ("oa_scaled", "oa_paper_reward", true, false),
            ("oa_lanes", "oa_paper_reward", false, true),
            ("oa_lanes_scaled", "oa_lanes", true, true),
        ] {
            let e = get(stage);
            assert_eq!(e.ppo.normalize_reward, scaled, "{stage}");
            assert_eq!(e.env.reward_function.ends_with("avoid_by_lane.py"), lanes, "{stage}");
            let parent = get(parent);
            assert_eq!(undo(e, &parent), parent, "{stage} against {}", parent.name);
        }
        let h2b = get("h2b_scaled");
        assert_eq!(
            (
                h2b.race_type,
                h2b.env.reward_function.as_str(),
                h2b.ppo.normalize_reward
            ),
            (Some(RaceType::HeadToBot), "head_to_bot", true)
        );
        let h2b_lanes = get("h2b_lanes_scaled");
        assert!(h2b_lanes.env.reward_function.ends_with("avoid_by_lane.py"));
        assert_eq!(undo(h2b_lanes, &h2b), h2b);
        // The longer run continues the best short one, and only that differs.
        let mut more = get("oa_lanes_scaled_more");
        let short = get("oa_lanes_scaled");
        assert_eq!(more.init_from.as_deref(), Some("oa_lanes_scaled"));
        more.init_from.clone_from(&short.init_from);
        more.name.clone_from(&short.name);
        assert_eq!(more, short);
    }

    #[test]
    fn recommended_toml_is_the_paper_pipeline_with_only_its_documented_changes() {
        // README's paper-vs-recommended table credits every difference to one of these
        // changes; a further, unlisted difference fails here.
        let paper = shipped_manifest("paper.toml");
        let rec = shipped_manifest("recommended.toml");
        assert_eq!(rec.final_eval_episodes, paper.final_eval_episodes);
        let names = [
            ("tt_wide", "tt_wide"),
            ("tt_track", "tt_track"),
            ("tt_vegas", "tt_vegas"),
            ("oa", "oa_part2"),
            ("h2b", "h2b_part2"),
        ];
        assert_eq!(rec.experiments.len(), names.len());
        let rec_name = |paper_name: &str| names.iter().find(|(_, p)| *p == paper_name).map(|(r, _)| r.to_string());
        let mut total = 0;
        for (r, p) in names {
            let mut e = rec.get(r).unwrap_or_else(|| panic!("no stage {r}")).clone();
            let original = paper.get(p).unwrap();
            assert!(
                e.ppo.normalize_reward && !e.ppo.clip_value_loss && e.ppo.epochs == 2,
                "{r}"
            );
            // Head-to-bot anneals its learning rate to 0 and hands on its last checkpoint;
            // every other stage keeps a constant rate and hands on its best-evaluated one,
            // object avoidance judged on 20 training-time episodes instead of 10.
            let h2b = r == "h2b";
            let pick = if h2b {
                FinalCheckpoint::Last
            } else {
                FinalCheckpoint::Best
            };
            assert_eq!(e.final_checkpoint, pick, "{r}");
            assert_eq!(e.ppo.anneal_lr, h2b, "{r}");
            assert_eq!(
                e.eval_episodes,
                if r == "oa" { 20 } else { original.eval_episodes },
                "{r}"
            );
            e.final_checkpoint = original.final_checkpoint;
            e.ppo.anneal_lr = original.ppo.anneal_lr;
            e.eval_episodes = original.eval_episodes;
            let part2 = e.race_type != Some(RaceType::TimeTrial);
            // Object avoidance trains longer than the paper's 150 iterations, at four times
            // Table 5's rate; every other stage is shorter, Part II's at twice the rate.
            let oa = r == "oa";
            if oa {
                assert!(e.iterations > original.iterations, "{r}");
            } else {
                assert!(e.iterations < original.iterations, "{r}");
            }
            total += e.iterations;
            assert_eq!(e.env.reward_function.ends_with("avoid_by_lane.py"), part2, "{r}");
            if part2 {
                let rate_factor = if oa { 4.0 } else { 2.0 };
                assert_eq!(e.ppo.learning_rate, rate_factor * original.ppo.learning_rate, "{r}");
                e.ppo.learning_rate = original.ppo.learning_rate;
                e.env.reward_function.clone_from(&original.env.reward_function);
            }
            e.ppo.normalize_reward = original.ppo.normalize_reward;
            e.ppo.clip_value_loss = original.ppo.clip_value_loss;
            e.ppo.epochs = original.ppo.epochs;
            e.iterations = original.iterations;
            e.ppo.total_iterations = original.ppo.total_iterations;
            e.name.clone_from(&original.name);
            assert_eq!(e.init_from, original.init_from.as_deref().and_then(rec_name), "{r}");
            e.init_from.clone_from(&original.init_from);
            assert_eq!(&e, original, "{r} against paper.toml's {p}");
        }
        // 2.1 times fewer iterations than the paper's 700, each about half the update.
        assert_eq!(total, 330);
    }

    #[test]
    fn with_seed_changes_every_stages_seed_and_the_out_dir_only() {
        let rec = shipped_manifest("recommended.toml");
        let seeded = rec.clone().with_seed(7);
        assert_eq!(seeded.out_dir, rec.out_dir.with_file_name("recommended-seed7"));
        assert_eq!(seeded.final_eval_seed, rec.final_eval_seed);
        assert_eq!(seeded.experiments.len(), rec.experiments.len());
        for (a, b) in seeded.experiments.iter().zip(&rec.experiments) {
            assert_eq!(a.seed, 7, "{}", a.name);
            let mut a = a.clone();
            a.seed = b.seed;
            assert_eq!(&a, b);
        }
    }

    #[test]
    fn race_keys_default_and_are_checked() {
        let m = manifest(&with("[[experiment]]\nname = \"a\"\n")).unwrap();
        assert_eq!((m.race_laps, m.race_checkpoints), (3, false));
        let bad = |top: &str| {
            let text = format!("out_dir = \"o\"\n{top}\n[[experiment]]\nname = \"a\"\n");
            format!("{:#}", Manifest::from_str(&text, "m.toml").unwrap_err())
        };
        let e = bad("race_laps = 0");
        assert!(
            e.contains("m.toml") && e.contains("`race_laps` = 0") && e.contains("1 to 1000"),
            "{e}"
        );
        let e = bad("race_checkpoints = \"yes\"");
        assert!(e.contains("`race_checkpoints`") && e.contains("true or false"), "{e}");
    }

    #[test]
    fn held_out_tracks_and_extra_training_tracks_are_checked() {
        let m = manifest(&with("[[experiment]]\nname = \"a\"\n")).unwrap();
        assert_eq!(
            m.final_eval_tracks,
            racer_sim::scenario::PAPER_TRACKS.map(String::from).to_vec()
        );
        let text = |top: &str, exp: &str| {
            format!("out_dir = \"o\"\n{top}\n[[experiment]]\nname = \"a\"\niterations = 2\nenv.sensor = [\"LIDAR\"]\n{exp}\n")
        };
        let m = Manifest::from_str(&text("final_eval_tracks = [\"Oval_track\", \"Austin\"]", ""), "m.toml").unwrap();
        assert_eq!(m.final_eval_tracks, ["Oval_track", "Austin"]);
        let plan = crate::commands::pipeline::plan(&m);
        let tracks: Vec<&str> = plan.iter().map(|c| c.track.as_str()).collect();
        assert_eq!(tracks, ["reInvent2019_wide", "Oval_track", "Austin"]);
        let err = |top: &str, exp: &str| format!("{:#}", Manifest::from_str(&text(top, exp), "m.toml").unwrap_err());
        let e = err("final_eval_tracks = [\"Oval_track\", \"nowhere\"]", "");
        assert!(e.contains("`final_eval_tracks[1]`") && e.contains("nowhere"), "{e}");
        let e = err("final_eval_tracks = [\"Oval_track\", \"Oval_track\"]", "");
        assert!(e.contains("`final_eval_tracks[1]`") && e.contains("twice"), "{e}");
        let e = err("final_eval_tracks = []", "");
        assert!(e.contains("non-empty list"), "{e}");
        // Training tracks: each needs an env, and each must exist.
        let e = err("", "num_envs = 2\nenv.extra_world_names = [\"Oval_track\", \"Austin\"]");
        assert!(e.contains("env.extra_world_names") && e.contains("2 envs"), "{e}");
        let e = err("", "env.extra_world_names = [\"Oval_track\", \"nowhere\"]");
        assert!(e.contains("env.extra_world_names[1]") && e.contains("nowhere"), "{e}");
        Manifest::from_str(
            &text("", "env.extra_world_names = [\"Oval_track\", \"Austin\"]"),
            "m.toml",
        )
        .unwrap();
    }

    #[test]
    fn absurd_hyperparameters_and_intervals_are_rejected_with_the_range() {
        let one = |extra: &str| with(&format!("[[experiment]]\nname = \"a\"\n{extra}\n"));
        // Issue 8: 1e30 used to pass and turn every weight into NaN.
        expect_err(
            &one("ppo.learning_rate = 1e30"),
            &["ppo.learning_rate", "1e30", "0 < learning_rate ≤ 0.1", "3e-4"],
        );
        expect_err(&one("ppo.adam_eps = 1e9"), &["ppo.adam_eps", "≤ 1"]);
        expect_err(&one("ppo.ent_coef = 1e12"), &["ppo.ent_coef", "≤ 100"]);
        expect_err(&one("ppo.max_grad_norm = inf"), &["ppo.max_grad_norm", "≤ 1e6"]);
        expect_err(&one("ppo.clip_range = nan"), &["ppo.clip_range", "0 < clip_range"]);
        expect_err(&one("ppo.epochs = 100000"), &["ppo.epochs", "1 ..= 1000"]);
        expect_err(
            &one("checkpoint_interval = 0"),
            &["bad.toml", "`checkpoint_interval`", "at least 1"],
        );
        expect_err(&one("eval_interval = 0"), &["`eval_interval`", "eval_episodes = 0"]);
        // The way to turn training-time evaluation off.
        assert!(manifest(&one("eval_episodes = 0")).is_ok());
    }

    #[test]
    fn errors_cite_the_line_of_the_users_file() {
        // Issue 8: a bad key on line 20 was reported at "line 9" of a rewritten text.
        let body = format!(
            "{BASE}\n[[experiment]]\nname = \"a\"\n\n[[experiment]]\nname = \"b\"\nseed = 3\n\n\n\n\nppo.lr = 1e-4\n"
        );
        let line = body.lines().position(|l| l.starts_with("ppo.lr")).unwrap() + 1;
        assert_eq!(line, 20);
        expect_err(
            &body,
            &["bad.toml:20:", "experiment `b`", "`ppo.lr`", "unknown field `lr`"],
        );
        // A value error in [defaults] is cited where the defaults write it.
        let body = format!("{BASE}ppo.gamma = 2.0\n[[experiment]]\nname = \"a\"\n");
        let line = body.lines().position(|l| l.starts_with("ppo.gamma")).unwrap() + 1;
        expect_err(&body, &[&format!("bad.toml:{line}:"), "`ppo.gamma`", "[0, 1]"]);
        // A type error in a table header form, in the experiment's own table.
        let body = with("[[experiment]]\nname = \"a\"\n[experiment.ppo]\nepochs = \"four\"\n");
        let line = body.lines().position(|l| l.starts_with("epochs")).unwrap() + 1;
        expect_err(&body, &[&format!("bad.toml:{line}:"), "`ppo.epochs`", "invalid type"]);
        // A single-experiment file.
        let dir = std::env::temp_dir().join(format!("racer-exp-line-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("exp.toml");
        std::fs::write(
            &f,
            "name = \"x\"\niterations = 2\n\n[env]\nsensor = [\"LIDAR\"]\nbogus_key = 1\n",
        )
        .unwrap();
        let e = format!("{:#}", Experiment::from_file(&f).unwrap_err());
        assert!(e.contains("exp.toml:6:") && e.contains("`env.bogus_key`"), "{e}");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn bad_configs_name_file_key_and_expectation() {
        let one = |extra: &str| with(&format!("[[experiment]]\nname = \"a\"\n{extra}\n"));
        expect_err(
            &one("ppo.learning_rate = -0.1"),
            &[
                "bad.toml",
                "`a`",
                "ppo.learning_rate",
                "-0.1",
                "0 < learning_rate ≤ 0.1",
            ],
        );
        expect_err(
            &one("ppo.minibatch_size = 128"),
            &["bad.toml", "ppo.minibatch_size", "128", "rollout_steps = 64"],
        );
        expect_err(
            &one("env.world_name = \"Nowhere_track\""),
            &["bad.toml", "env.world_name", "Nowhere_track", "built-in track"],
        );
        expect_err(&one("iterations = 0"), &["bad.toml", "`iterations`", "at least 1"]);
        expect_err(
            &one("init_from = \"ghost\""),
            &["bad.toml", "init_from", "ghost", "expected one of a"],
        );
        expect_err(
            &one("learning_rate = 1e-4"),
            &["bad.toml", "unknown field `learning_rate`"],
        );
        expect_err(
            &one("ppo.lr = 1e-4"),
            &["bad.toml", "unknown field `lr`", "learning_rate"],
        );
        expect_err(&one("ppo.epochs = \"four\""), &["bad.toml", "epochs", "invalid type"]);
        expect_err(
            &one("race_type = \"drag_race\""),
            &["bad.toml", "race_type", "drag_race"],
        );
        expect_err(
            &one("ppo.rollout_steps = 63"),
            &["ppo.rollout_steps", "multiple of num_envs = 2"],
        );
        expect_err(&one("env.start_position = 1.5"), &["env.start_position", "[0, 1)"]);
        expect_err(&one("device = \"tpu\""), &["bad.toml", "device", "tpu"]);
        expect_err(&one("ppo.gamma = 1.5"), &["ppo.gamma", "[0, 1]"]);
        expect_err(
            &with("[[experiment]]\nname = \"a\"\ninit_from = \"b\"\n[[experiment]]\nname = \"b\"\ninit_from = \"a\"\n"),
            &["bad.toml", "cycle", "a -> b -> a"],
        );
        expect_err(
            &with("[[experiment]]\nname = \"a\"\n[[experiment]]\nname = \"a\"\n"),
            &["bad.toml", "used twice"],
        );
        expect_err(
            &format!("bogus = 1\n{BASE}\n[[experiment]]\nname = \"a\"\n"),
            &["bad.toml", "unknown key `bogus`"],
        );
        expect_err(
            "[[experiment]]\nname = \"a\"\niterations = 1\n",
            &["bad.toml", "`out_dir` is missing"],
        );
        expect_err(
            &with("[[experiment]]\nname = \"a b\"\n"),
            &["bad.toml", "`name`", "letters, digits"],
        );
        expect_err(
            &one("final_checkpoint = \"best\"\neval_episodes = 0"),
            &["bad.toml", "`final_checkpoint`", "eval_episodes ≥ 1"],
        );
        expect_err(
            &one("final_checkpoint = \"best\"\neval_interval = 4\ncheckpoint_interval = 10"),
            &[
                "bad.toml",
                "`final_checkpoint`",
                "checkpoint_interval (10)",
                "eval_interval (4)",
            ],
        );
        expect_err(
            &one("final_checkpoint = \"first\""),
            &["bad.toml", "final_checkpoint", "first", "last", "best"],
        );
        assert!(manifest(&one("final_checkpoint = \"best\"\neval_interval = 5")).is_ok());
    }
}

//! Scenarios: the race types, and how an agent's [`EnvConfig`] becomes the env of an
//! evaluation or a race (a training run drives its config as it is: `VecEnv::new`, or
//! `VecEnv::with_provider` for a reward file).
//!
//! This is the one room for "what is a time trial" and "how is an agent evaluated": the
//! race types' names live in [`RaceType::ALL`] alone (serde, the command line, tables and
//! the Python package read them from there), and every caller that evaluates or races an
//! agent (training-time evaluation, the final evaluation, `racer eval`, `race`, `video`, the
//! Python `Trainer.evaluate`) builds its env here, from an [`EnvConfig`], instead of
//! adjusting one by hand.
//!
//! **Adding a race type** touches [`RaceType`], its row in [`RaceType::ALL`], this module's
//! tests and the docs; the program's tables and the Python package pick it up.
//!
//! **The evaluation protocol** ([`EvalProtocol`]): the policy acts deterministically; the car
//! drives forward from the start line (or, for training-time evaluation, the training track
//! as trained); env k of N starts at k/N of the lap so that N episodes of a deterministic
//! policy differ and cover the lap; obstacles and bots are placed from the protocol's seed
//! (env k's RNG from `(seed, k)`); each env drives one episode, capped at `max_steps`.

use crate::config::EnvConfig;
use crate::env::EnvShared;
use crate::vec_env::VecEnv;
use serde::{Deserialize, Serialize};

/// The paper's three tracks, its curriculum's order (time-trial Part I; Part II and the
/// no-adaptation baselines run on the first).
pub const PAPER_TRACKS: [&str; 3] = ["reInvent2019_wide", "reInvent2019_track", "Vegas_track"];

/// The three DeepRacer race types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(into = "&'static str", try_from = "String")]
pub enum RaceType {
    TimeTrial,
    ObjectAvoidance,
    HeadToBot,
}

/// One race type's names and objects: the only place they are spelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RaceTypeInfo {
    pub race: RaceType,
    /// The snake_case name of configs, files and flags (`time_trial`).
    pub name: &'static str,
    /// Other spellings accepted on input (`tt`, DRfC's `TIME_TRIAL` once lower-cased).
    pub aliases: &'static [&'static str],
    /// The table heading (the paper's Table 6: `Time-Trial`).
    pub title: &'static str,
    /// The short column prefix (`TT`).
    pub abbrev: &'static str,
    /// Obstacle boxes (the paper: 6 for object avoidance).
    pub obstacles: usize,
    /// Bot cars (the paper: 3 for head-to-bot).
    pub bots: usize,
    /// The built-in reward function of this race type (`reward::REWARD_FUNCTIONS`).
    pub reward: &'static str,
}

impl RaceType {
    /// Every race type, in the paper's order (Table 6's column groups).
    pub const ALL: [RaceTypeInfo; 3] = [
        RaceTypeInfo {
            race: RaceType::TimeTrial,
            name: "time_trial",
            aliases: &["tt"],
            title: "Time-Trial",
            abbrev: "TT",
            obstacles: 0,
            bots: 0,
            reward: "time_trial",
        },
        RaceTypeInfo {
            race: RaceType::ObjectAvoidance,
            name: "object_avoidance",
            aliases: &["obstacle_avoidance", "oa"],
            title: "Object-Avoidance",
            abbrev: "OA",
            obstacles: 6,
            bots: 0,
            reward: "object_avoidance",
        },
        RaceTypeInfo {
            race: RaceType::HeadToBot,
            name: "head_to_bot",
            aliases: &["h2b"],
            title: "Head-to-Bot",
            abbrev: "H2B",
            obstacles: 0,
            bots: 3,
            reward: "head_to_bot",
        },
    ];

    /// This race type's row of [`RaceType::ALL`].
    pub fn info(self) -> &'static RaceTypeInfo {
        Self::ALL
            .iter()
            .find(|i| i.race == self)
            .expect("every race type has a row in RaceType::ALL")
    }

    /// The snake_case name (`time_trial`).
    pub fn name(self) -> &'static str {
        self.info().name
    }

    /// The race type named `name` (the name itself, or an alias).
    pub fn from_name(name: &str) -> Option<RaceType> {
        Self::ALL
            .iter()
            .find(|i| i.name == name || i.aliases.contains(&name))
            .map(|i| i.race)
    }

    /// `time_trial, object_avoidance or head_to_bot`, for error messages.
    pub fn expected() -> String {
        let names: Vec<&str> = Self::ALL.iter().map(|i| i.name).collect();
        match names.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
            _ => names.join(""),
        }
    }

    /// The race type an env's obstacle and bot counts describe (the simapp decides it the
    /// same way: bots make head-to-bot, else objects make object avoidance).
    pub fn of(cfg: &EnvConfig) -> RaceType {
        if cfg.number_of_bot_cars > 0 {
            RaceType::HeadToBot
        } else if cfg.number_of_obstacles > 0 || !cfg.object_positions.is_empty() {
            RaceType::ObjectAvoidance
        } else {
            RaceType::TimeTrial
        }
    }
}

impl std::fmt::Display for RaceType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RaceType {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        RaceType::from_name(&s.to_ascii_lowercase().replace('-', "_"))
            .ok_or_else(|| format!("unknown race type {s:?}; expected {}", RaceType::expected()))
    }
}

impl From<RaceType> for &'static str {
    fn from(r: RaceType) -> &'static str {
        r.name()
    }
}

impl TryFrom<String> for RaceType {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl EnvConfig {
    /// Sets obstacle/bot counts and the reward function for a race type, as the GT
    /// project does (time trial 0/0, object avoidance 6 boxes, head-to-bot 3 bots).
    pub fn with_race_type(mut self, race: RaceType) -> Self {
        let info = race.info();
        self.number_of_obstacles = info.obstacles;
        self.object_positions.clear();
        self.number_of_bot_cars = info.bots;
        self.reward_function = info.reward.into();
        self
    }

    /// The race type these counts describe ([`RaceType::of`]).
    pub fn race_type(&self) -> RaceType {
        RaceType::of(self)
    }

    /// Evaluation defaults: fixed start, fixed direction (the simapp's evaluation worker),
    /// one track. The training tracks of a multi-track agent (`extra_world_names`) are
    /// dropped: evaluation drives `world_name` alone, so it may name one of them.
    pub fn for_evaluation(mut self) -> Self {
        self.change_start_position = false;
        self.alternate_driving_direction = false;
        self.extra_world_names.clear();
        self
    }
}

/// Where an evaluation or a race drives.
#[derive(Debug, Clone, PartialEq)]
pub enum Venue<'a> {
    /// The agent's own (first) training track, in the direction it trained, with its race
    /// type: training-time evaluation.
    AsTrained,
    /// `track` forward from the start line, as `race`: the final evaluation, `racer eval`.
    Track { track: &'a str, race: RaceType },
}

/// How an agent is evaluated: N episodes, one per env, from a fixed seed, each capped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EvalProtocol {
    /// Episodes, one per env.
    pub episodes: usize,
    /// The reset seed: env k places its obstacles and bots from `(seed, k)`.
    pub seed: u64,
    /// Step cap of an episode (replaces the agent's `max_steps`).
    pub max_steps: u64,
}

impl EvalProtocol {
    /// Training-time evaluation's seed is the run seed plus this: other layouts than
    /// training's and than the final evaluation's (`final_eval_seed`).
    pub const TRAINING_SEED_OFFSET: u64 = 1_000_000;
    /// A deterministic untrained policy can circle on the track without ever being reversed
    /// or immobilised: training-time evaluation episodes stop after ~5 slow laps.
    pub const TRAINING_MAX_STEPS: u64 = 5_000;
    /// The final evaluation's longest episode.
    pub const MAX_STEPS: u64 = 100_000;
    /// The final evaluation's default placement seed.
    pub const FINAL_SEED: u64 = 2_000_000;

    /// Training-time evaluation of a run with seed `run_seed` and env `agent` (the
    /// pipeline's stages, `racer train` and the Python `Trainer.evaluate`).
    pub fn training_time(agent: &EnvConfig, run_seed: u64, episodes: usize) -> Self {
        EvalProtocol {
            episodes,
            seed: run_seed.wrapping_add(Self::TRAINING_SEED_OFFSET),
            max_steps: agent.max_steps.min(Self::TRAINING_MAX_STEPS),
        }
    }

    /// The final evaluation and `racer eval`: `max_steps` clamped to 1..=[`Self::MAX_STEPS`].
    pub fn final_eval(episodes: usize, seed: u64, max_steps: u64) -> Self {
        EvalProtocol {
            episodes,
            seed,
            max_steps: max_steps.clamp(1, Self::MAX_STEPS),
        }
    }
}

/// The env an agent trained with `agent` drives at `venue`: its sensors, car, actions and
/// randomisation; one track, fixed start and direction ([`EnvConfig::for_evaluation`]),
/// from the start line. A named track is driven forward.
pub fn agent_at(agent: &EnvConfig, venue: &Venue<'_>) -> EnvConfig {
    let mut cfg = match venue {
        Venue::AsTrained => agent.clone().for_evaluation(),
        Venue::Track { track, race } => {
            let mut cfg = agent.clone().with_race_type(*race).for_evaluation();
            cfg.world_name = track.to_string();
            cfg.reverse_dir = false;
            cfg
        }
    };
    cfg.start_position = 0.0;
    cfg
}

/// The config of an evaluation at `venue` under `protocol` (see the module docs): env k of
/// N starts at k/N of the lap, each episode capped.
pub fn evaluation_config(agent: &EnvConfig, venue: &Venue<'_>, protocol: &EvalProtocol) -> EnvConfig {
    let mut cfg = agent_at(agent, venue);
    // Spreads env k's first start to k/N of the lap (RacerEnv::new).
    cfg.change_start_position = true;
    cfg.max_steps = protocol.max_steps.max(1);
    cfg
}

/// The evaluation env of `protocol` on a built `shared` env (an [`evaluation_config`]): one
/// env per episode, seeded from the protocol's seed. [`crate::episodes::run_episodes`]
/// drives each env through exactly one episode (auto-reset off while it runs).
pub fn evaluation_env(shared: std::sync::Arc<EnvShared>, protocol: &EvalProtocol, threads: Option<usize>) -> VecEnv {
    VecEnv::from_shared(shared, protocol.episodes.max(1), protocol.seed, threads)
}

/// The config of a league-format race of `race` on `track` (`reverse`: clockwise): the
/// agent at the start line, its own limits off (the race's rules end it).
pub fn race_config(agent: &EnvConfig, track: &str, race: RaceType, reverse: bool) -> EnvConfig {
    let mut cfg = agent_at(agent, &Venue::Track { track, race });
    cfg.reverse_dir = reverse;
    cfg.max_steps = 1_000_000;
    cfg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_through_serde_and_from_str() {
        for info in RaceType::ALL {
            let json = serde_json::to_string(&info.race).unwrap();
            assert_eq!(json, format!("\"{}\"", info.name));
            assert_eq!(serde_json::from_str::<RaceType>(&json).unwrap(), info.race);
            assert_eq!(info.name.parse::<RaceType>().unwrap(), info.race);
            for alias in info.aliases {
                assert_eq!(alias.parse::<RaceType>().unwrap(), info.race, "{alias}");
            }
            assert_eq!(info.race.info().name, info.name);
        }
        assert_eq!("Head-To-Bot".parse::<RaceType>().unwrap(), RaceType::HeadToBot);
        let e = "drift".parse::<RaceType>().unwrap_err();
        assert!(e.contains("time_trial, object_avoidance or head_to_bot"), "{e}");
        assert!(serde_json::from_str::<RaceType>("\"drift\"").is_err());
    }

    #[test]
    fn a_race_type_sets_its_objects_and_reward_and_is_read_back() {
        for info in RaceType::ALL {
            let c = EnvConfig::default().with_race_type(info.race);
            assert_eq!(
                (c.number_of_obstacles, c.number_of_bot_cars, c.reward_function.as_str()),
                (info.obstacles, info.bots, info.reward)
            );
            assert_eq!(c.race_type(), info.race);
            assert!(
                crate::reward::REWARD_FUNCTIONS.contains(&info.reward),
                "{}",
                info.reward
            );
        }
        // Placed objects alone make object avoidance, as in the simapp.
        let placed = EnvConfig {
            object_positions: vec![crate::config::ObjectPosition::Text("0.25,1".into())],
            ..EnvConfig::default()
        };
        assert_eq!(RaceType::of(&placed), RaceType::ObjectAvoidance);
        let e = EnvConfig::default().for_evaluation();
        assert!(!e.change_start_position && !e.alternate_driving_direction);
    }

    #[test]
    fn evaluation_configs_follow_the_protocol() {
        let mut agent = EnvConfig::default().with_race_type(RaceType::ObjectAvoidance);
        agent.reverse_dir = true;
        agent.start_position = 0.3;
        agent.max_steps = 3_000;
        agent.extra_world_names = vec!["Vegas_track".into()];

        // Training-time: the training track as trained, the smaller of the two caps.
        let p = EvalProtocol::training_time(&agent, 7, 4);
        assert_eq!((p.seed, p.max_steps, p.episodes), (1_000_007, 3_000, 4));
        let c = evaluation_config(&agent, &Venue::AsTrained, &p);
        assert!(c.reverse_dir && c.change_start_position && !c.alternate_driving_direction);
        assert_eq!((c.start_position, c.max_steps), (0.0, 3_000));
        assert!(c.extra_world_names.is_empty());
        assert_eq!(c.race_type(), RaceType::ObjectAvoidance);
        agent.max_steps = 100_000;
        assert_eq!(EvalProtocol::training_time(&agent, 7, 4).max_steps, 5_000);

        // Final: a named track forward, with the cell's race type and the protocol's cap.
        let p = EvalProtocol::final_eval(20, 5, 0);
        assert_eq!(p.max_steps, 1);
        let p = EvalProtocol::final_eval(20, 5, 10_000_000);
        assert_eq!(p.max_steps, EvalProtocol::MAX_STEPS);
        let venue = Venue::Track {
            track: "Vegas_track",
            race: RaceType::HeadToBot,
        };
        let c = evaluation_config(&agent, &venue, &p);
        assert_eq!(c.world_name, "Vegas_track");
        assert!(!c.reverse_dir && c.change_start_position);
        assert_eq!((c.number_of_bot_cars, c.number_of_obstacles), (3, 0));

        // A race: the start line, the direction asked, no step cap of its own.
        let r = race_config(&agent, "Vegas_track", RaceType::TimeTrial, true);
        assert!(r.reverse_dir && !r.change_start_position);
        assert_eq!((r.start_position, r.max_steps), (0.0, 1_000_000));
    }
}

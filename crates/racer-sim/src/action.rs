//! Action spaces in the DeepRacer `model_metadata.json` form, and how an action becomes a
//! commanded steering angle and speed (facts §3.1).

use crate::car::Command;
use crate::vector::ActionSpec;
use serde::{Deserialize, Serialize};

/// One entry of a discrete `action_space` list.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiscreteAction {
    /// Degrees, positive = left.
    pub steering_angle: f64,
    /// m/s.
    pub speed: f64,
    /// Older model_metadata files number their actions; accepted and ignored.
    #[serde(default, skip_serializing)]
    pub index: Option<u32>,
}

/// A `{low, high}` range of a continuous action space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Range {
    pub low: f64,
    pub high: f64,
}

/// The `action_space` of `model_metadata.json`: a list of discrete actions, or continuous
/// `{steering_angle: {low, high}, speed: {low, high}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ActionSpace {
    Discrete(Vec<DiscreteAction>),
    Continuous { steering_angle: Range, speed: Range },
}

/// An action that cannot be carried out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ActionError {
    #[error("discrete action index {index} is out of range: the action space has {n} actions (0..{n})")]
    IndexOutOfRange { index: i64, n: usize },
    #[error("continuous action {values:?} has a non-finite value; expected [steering, speed] in [-1, 1]")]
    NonFinite { values: Vec<f32> },
    #[error("continuous action has {got} values; expected 2 ([steering, speed])")]
    WrongLength { got: usize },
}

impl Default for ActionSpace {
    /// The paper's five actions (Table 1): steering +30, +15, 0, −15, −30 degrees at 0.6 m/s.
    fn default() -> Self {
        ActionSpace::Discrete(
            [30.0, 15.0, 0.0, -15.0, -30.0]
                .iter()
                .map(|&s| DiscreteAction {
                    steering_angle: s,
                    speed: 0.6,
                    index: None,
                })
                .collect(),
        )
    }
}

impl ActionSpace {
    /// The space as the learner sees it: `Discrete(n)`, or `Box(-1, 1, (2,))`.
    pub fn spec(&self) -> ActionSpec {
        match self {
            ActionSpace::Discrete(list) => ActionSpec::Discrete { n: list.len() },
            ActionSpace::Continuous { .. } => ActionSpec::Continuous {
                low: vec![-1.0; 2],
                high: vec![1.0; 2],
            },
        }
    }

    /// `"discrete"` or `"continuous"` (model_metadata `action_space_type`).
    pub fn type_name(&self) -> &'static str {
        match self {
            ActionSpace::Discrete(_) => "discrete",
            ActionSpace::Continuous { .. } => "continuous",
        }
    }

    /// The largest speed any action can command (used to normalise speed in rewards).
    pub fn max_speed(&self) -> f64 {
        match self {
            ActionSpace::Discrete(list) => list.iter().map(|a| a.speed).fold(0.0, f64::max),
            ActionSpace::Continuous { speed, .. } => speed.high,
        }
    }

    /// Checks for values no car could use. Steering beyond ±30° or speed outside
    /// [0.1, 4] is allowed (the simapp reports the command and the car clips it).
    pub fn validate(&self) -> Result<(), String> {
        match self {
            ActionSpace::Discrete(list) => {
                if list.is_empty() {
                    return Err("action_space is an empty list; give at least one action".into());
                }
                for (i, a) in list.iter().enumerate() {
                    if !a.steering_angle.is_finite() || !a.speed.is_finite() || a.speed <= 0.0 {
                        return Err(format!(
                            "action_space[{i}]: steering_angle {} and speed {} must be finite, speed > 0",
                            a.steering_angle, a.speed
                        ));
                    }
                }
            }
            ActionSpace::Continuous { steering_angle, speed } => {
                for (name, r) in [("steering_angle", steering_angle), ("speed", speed)] {
                    if !(r.low.is_finite() && r.high.is_finite() && r.low <= r.high) {
                        return Err(format!(
                            "action_space.{name}: low {} and high {} must be finite with low <= high",
                            r.low, r.high
                        ));
                    }
                }
                if speed.high <= 0.0 {
                    return Err(format!("action_space.speed.high must be > 0, got {}", speed.high));
                }
            }
        }
        Ok(())
    }

    /// The command of row `row` of a batch of actions (env `row`'s action): the one decoding
    /// path of every caller (the vectorised env, evaluation, video), with the row width taken
    /// from this space. [`Actions::Commands`] pass through whatever the space.
    ///
    /// [`Actions::Commands`]: crate::vector::Actions::Commands
    pub fn decode_row(&self, actions: &crate::vector::Actions<'_>, row: usize) -> Result<Command, ActionError> {
        use crate::vector::Actions;
        match actions {
            Actions::Discrete(a) => {
                let index = *a.get(row).ok_or(ActionError::WrongLength { got: a.len() })?;
                self.decode_discrete(index)
            }
            Actions::Continuous(a) => {
                let dim = self.spec().dim();
                let values = a
                    .get(dim * row..dim * (row + 1))
                    .ok_or(ActionError::WrongLength { got: a.len() })?;
                self.decode_continuous(values)
            }
            // A scripted driver's command is already in degrees and m/s.
            Actions::Commands(c) => c.get(row).copied().ok_or(ActionError::WrongLength { got: c.len() }),
        }
    }

    /// The command of discrete action `index`.
    pub fn decode_discrete(&self, index: i64) -> Result<Command, ActionError> {
        let list = match self {
            ActionSpace::Discrete(l) => l,
            ActionSpace::Continuous { .. } => return Err(ActionError::IndexOutOfRange { index, n: 0 }),
        };
        let a = usize::try_from(index)
            .ok()
            .and_then(|i| list.get(i))
            .ok_or(ActionError::IndexOutOfRange { index, n: list.len() })?;
        Ok(Command {
            steering_angle_deg: a.steering_angle,
            speed: a.speed,
        })
    }

    /// The command of continuous action `[steering, speed]`: each clipped to [−1, 1], then
    /// scaled linearly to [low, high] (the simapp's `ScalableBoxActionSpace`).
    pub fn decode_continuous(&self, values: &[f32]) -> Result<Command, ActionError> {
        if values.len() != 2 {
            return Err(ActionError::WrongLength { got: values.len() });
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(ActionError::NonFinite {
                values: values.to_vec(),
            });
        }
        let (steer, speed) = match self {
            ActionSpace::Continuous { steering_angle, speed } => (steering_angle, speed),
            ActionSpace::Discrete(_) => return Err(ActionError::WrongLength { got: values.len() }),
        };
        let scale = |v: f32, r: &Range| {
            let t = (f64::from(v).clamp(-1.0, 1.0) + 1.0) * 0.5;
            r.low + t * (r.high - r.low)
        };
        Ok(Command {
            steering_angle_deg: scale(values[0], steer),
            speed: scale(values[1], speed),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_default_and_json_forms() {
        let d = ActionSpace::default();
        assert_eq!(d.spec(), ActionSpec::Discrete { n: 5 });
        assert_eq!(d.decode_discrete(0).unwrap().steering_angle_deg, 30.0);
        assert_eq!(d.decode_discrete(4).unwrap().steering_angle_deg, -30.0);
        assert!(matches!(
            d.decode_discrete(5),
            Err(ActionError::IndexOutOfRange { index: 5, n: 5 })
        ));
        assert!(d.decode_discrete(-1).is_err());

        let json = r#"[{"steering_angle": -30, "speed": 1.5, "index": 0}, {"steering_angle": 0, "speed": 4.0}]"#;
        let a: ActionSpace = serde_json::from_str(json).unwrap();
        assert_eq!(a.decode_discrete(1).unwrap().speed, 4.0);
        let c: ActionSpace =
            serde_json::from_str(r#"{"speed":{"high":2,"low":1},"steering_angle":{"high":30,"low":-30}}"#).unwrap();
        assert_eq!(c.type_name(), "continuous");
        let cmd = c.decode_continuous(&[1.0, -1.0]).unwrap();
        assert_eq!((cmd.steering_angle_deg, cmd.speed), (30.0, 1.0));
        let cmd = c.decode_continuous(&[0.0, 3.0]).unwrap(); // clipped to 1 → high
        assert_eq!((cmd.steering_angle_deg, cmd.speed), (0.0, 2.0));
        assert!(matches!(
            c.decode_continuous(&[f32::NAN, 0.0]),
            Err(ActionError::NonFinite { .. })
        ));
        assert!(c.decode_continuous(&[0.0, f32::INFINITY]).is_err());
        assert!(c.decode_continuous(&[0.0]).is_err());
    }

    #[test]
    fn validation_rejects_impossible_spaces() {
        assert!(ActionSpace::Discrete(vec![]).validate().is_err());
        let bad = ActionSpace::Continuous {
            steering_angle: Range { low: 30.0, high: -30.0 },
            speed: Range { low: 1.0, high: 2.0 },
        };
        assert!(bad.validate().unwrap_err().contains("steering_angle"));
        let neg = ActionSpace::Discrete(vec![DiscreteAction {
            steering_angle: 0.0,
            speed: -1.0,
            index: None,
        }]);
        assert!(neg.validate().is_err());
        assert!(ActionSpace::default().validate().is_ok());
    }
}

//! Small reference environments behind the same [`racer_sim::VectorEnv`] interface
//! as the racing simulator, used by the learner's smoke tests.

pub mod cartpole;
pub mod memory;
pub mod target;

pub use cartpole::CartPole;
pub use memory::CueRecall;
pub use target::Target1D;

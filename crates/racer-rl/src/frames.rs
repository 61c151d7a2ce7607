//! Frame stacking without a stacked copy of the observations: the env gives one frame per
//! step, and the learner keeps each frame once.
//!
//! - Acting: [`FrameHistory`] is a ring of the last `k` frames per env on the policy's
//!   device; a step writes one frame into it and reads the `k` in order as the network
//!   input (the one pass over the pixels that the u8 → float conversion needs anyway).
//! - Training: the rollout stores single frames as before, and [`stack_index`] gives each
//!   row the rows of its `k` frames, so a minibatch is gathered straight from that storage.
//!
//! An episode's first frame stands in for the frames before it, in both (gymnasium's
//! `FrameStackObservation` "reset" padding), so the two give the network the same stacks.

use tch::Tensor;

use crate::policy::ObsTensors;

/// The last `k` frames of N envs, as acting sees them.
#[derive(Debug)]
pub struct FrameHistory {
    k: i64,
    /// `[N, k, f32_len]` and `[N, k, u8_len]`; slot `newest` holds the latest frame.
    f32: Tensor,
    u8: Tensor,
    newest: i64,
    /// Envs whose next frame begins an episode: it fills all their slots.
    fresh: Vec<bool>,
}

impl FrameHistory {
    /// An empty history for `k` frames of the rows of `like`: every env starts fresh.
    fn new(k: i64, like: &ObsTensors) -> Self {
        let n = like.len();
        let ring = |t: &Tensor| Tensor::zeros([n, k, t.size()[1]], (t.kind(), t.device()));
        FrameHistory {
            k,
            f32: ring(&like.f32),
            u8: ring(&like.u8),
            newest: k - 1,
            fresh: vec![true; n as usize],
        }
    }

    fn fits(&self, k: i64, obs: &ObsTensors) -> bool {
        self.k == k && self.f32.size()[0] == obs.len() && self.f32.size()[2] == obs.f32.size()[1]
    }

    /// Slot order oldest → newest.
    fn order(&self) -> Tensor {
        let order: Vec<i64> = (1..=self.k).map(|j| (self.newest + j) % self.k).collect();
        Tensor::from_slice(&order).to_device(self.f32.device())
    }

    /// The history's frames in order, `[N, k, len]` each.
    fn ordered(&self) -> (Tensor, Tensor) {
        let order = self.order();
        (self.f32.index_select(1, &order), self.u8.index_select(1, &order))
    }

    /// Adds each env's new frame and returns the stacks `[N, k · len]`, oldest first.
    fn push(&mut self, obs: &ObsTensors) -> ObsTensors {
        self.newest = (self.newest + 1) % self.k;
        self.f32.select(1, self.newest).copy_(&obs.f32);
        self.u8.select(1, self.newest).copy_(&obs.u8);
        for (i, fresh) in self.fresh.iter_mut().enumerate().filter(|(_, f)| **f) {
            let i = i as i64;
            self.f32
                .get(i)
                .copy_(&obs.f32.get(i).unsqueeze(0).expand([self.k, -1], false));
            self.u8
                .get(i)
                .copy_(&obs.u8.get(i).unsqueeze(0).expand([self.k, -1], false));
            *fresh = false;
        }
        let (f, u) = self.ordered();
        flat(f, u)
    }

    /// The stacks rows `rows` would get if `obs` (one row per entry of `rows`) were pushed
    /// now, without pushing it: for the critic's look at an observation the policy will not
    /// act on (a truncated episode's final one, the rollout's next one).
    fn peek(&self, rows: &[i64], obs: &ObsTensors) -> ObsTensors {
        let (f, u) = self.ordered();
        let index = Tensor::from_slice(rows).to_device(self.f32.device());
        let (f, u) = (f.index_select(0, &index), u.index_select(0, &index));
        let fresh: Vec<f32> = rows
            .iter()
            .map(|&i| {
                if self.fresh.get(i as usize).copied().unwrap_or(true) {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        let fresh = Tensor::from_slice(&fresh).to_device(f.device()).view([-1, 1, 1]);
        let shift = |old: Tensor, new: &Tensor| {
            let kept = Tensor::cat(&[old.narrow(1, 1, self.k - 1), new.unsqueeze(1)], 1);
            let filled = new.unsqueeze(1).expand([-1, self.k, -1], false).to_kind(old.kind());
            // Fresh rows: the new frame in every slot.
            let fresh = fresh.to_kind(old.kind());
            &kept * (fresh.ones_like() - &fresh) + filled * &fresh
        };
        flat(shift(f, &obs.f32), shift(u, &obs.u8))
    }

    /// The `k − 1` frames before the newest, `[N, (k − 1) · len]`, oldest first: what a
    /// rollout that starts at the newest frame needs from before it.
    fn before_newest(&self) -> ObsTensors {
        let (f, u) = self.ordered();
        flat(f.narrow(1, 0, self.k - 1), u.narrow(1, 0, self.k - 1))
    }
}

/// `[N, frames, len]` → `[N, frames · len]` (explicit sizes: a part may have no elements).
fn flat(f32: Tensor, u8: Tensor) -> ObsTensors {
    let rows = |t: Tensor| {
        let s = t.size();
        t.reshape([s[0], s[1] * s[2]])
    };
    ObsTensors {
        f32: rows(f32),
        u8: rows(u8),
    }
}

/// A policy's frame history for acting: nothing for a single-frame policy.
#[derive(Debug, Default)]
pub struct Frames(Option<FrameHistory>);

impl Frames {
    /// The stacks of `k` frames ending in `obs` (one row per env), after adding `obs` to the
    /// history. `k = 1` gives `obs` back.
    pub fn push(&mut self, k: usize, obs: ObsTensors) -> ObsTensors {
        if k <= 1 {
            return obs;
        }
        let k = k as i64;
        if !self.0.as_ref().is_some_and(|h| h.fits(k, &obs)) {
            self.0 = Some(FrameHistory::new(k, &obs));
        }
        match &mut self.0 {
            Some(h) => h.push(&obs),
            None => obs,
        }
    }

    /// See [`FrameHistory::peek`]; rows with no history yet are stacked as fresh.
    pub fn peek(&self, k: usize, rows: &[i64], obs: ObsTensors) -> ObsTensors {
        match &self.0 {
            Some(h) if k > 1 && h.k == k as i64 => h.peek(rows, &obs),
            _ if k > 1 => obs.repeat_frames(k as i64),
            _ => obs,
        }
    }

    /// Marks envs whose next frame begins an episode.
    pub fn episode_starts(&mut self, done: &[bool]) {
        if let Some(h) = &mut self.0 {
            for (f, &d) in h.fresh.iter_mut().zip(done) {
                *f |= d;
            }
        }
    }

    /// Forgets every env's frames.
    pub fn clear(&mut self) {
        self.0 = None;
    }

    /// The `k − 1` frames before each env's newest one (after a [`Frames::push`]).
    pub fn before_newest(&self) -> Option<ObsTensors> {
        self.0.as_ref().map(FrameHistory::before_newest)
    }
}

/// For a rollout of `num_steps × num_envs` rows (`t · num_envs + env`) whose rows `starts`
/// begin episodes, the rows of each row's `k` frames, oldest first, `[rows · k]`, into
/// storage that holds the `k − 1` frames before the rollout first (`j · num_envs + env`,
/// [`Frames::before_newest`]) and the rollout's rows after them.
pub fn stack_index(num_steps: usize, num_envs: usize, k: usize, starts: &[bool]) -> Vec<i64> {
    let before = (k - 1) * num_envs;
    let mut index = Vec::with_capacity(num_steps * num_envs * k);
    // The latest episode start at or before t, per env (none yet: before the rollout).
    let mut episode_start: Vec<Option<usize>> = vec![None; num_envs];
    for t in 0..num_steps {
        for (e, start) in episode_start.iter_mut().enumerate() {
            if starts[t * num_envs + e] {
                *start = Some(t);
            }
            for j in 0..k {
                let back = k - 1 - j;
                let row = match (*start, t.checked_sub(back)) {
                    (Some(s0), Some(s)) if s < s0 => before + s0 * num_envs + e,
                    (Some(s0), None) => before + s0 * num_envs + e,
                    (_, Some(s)) => before + s * num_envs + e,
                    // Before the rollout: slot k − 1 − (back − t) of the frames before it.
                    (None, None) => (k - 1 - (back - t)) * num_envs + e,
                };
                index.push(row as i64);
            }
        }
    }
    index
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Kind;

    fn frame(values: &[f32]) -> ObsTensors {
        let n = values.len() as i64;
        ObsTensors {
            f32: Tensor::from_slice(values).view([n, 1]),
            u8: Tensor::from_slice(&values.iter().map(|&v| v as u8).collect::<Vec<u8>>()).view([n, 1]),
        }
    }

    fn rows(t: &Tensor) -> Vec<Vec<f32>> {
        let n = t.size()[0];
        (0..n)
            .map(|i| Vec::<f32>::try_from(t.get(i).to_kind(Kind::Float)).unwrap())
            .collect()
    }

    #[test]
    fn the_ring_stacks_oldest_first_and_pads_new_episodes() {
        let mut frames = Frames::default();
        // Two envs, k = 3.
        let s = frames.push(3, frame(&[1.0, 10.0]));
        assert_eq!((s.f32.kind(), s.u8.kind()), (Kind::Float, Kind::Uint8));
        assert_eq!(rows(&s.f32), [[1.0, 1.0, 1.0], [10.0, 10.0, 10.0]]);
        let s = frames.push(3, frame(&[2.0, 20.0]));
        assert_eq!(rows(&s.f32), [[1.0, 1.0, 2.0], [10.0, 10.0, 20.0]]);
        let s = frames.push(3, frame(&[3.0, 30.0]));
        assert_eq!(rows(&s.u8), [[1.0, 2.0, 3.0], [10.0, 20.0, 30.0]]);
        // Env 1's episode ends: its next frame fills its stack; env 0 slides on.
        frames.episode_starts(&[false, true]);
        let peek = frames.peek(3, &[0, 1], frame(&[4.0, 40.0]));
        let s = frames.push(3, frame(&[4.0, 40.0]));
        assert_eq!(rows(&s.f32), [[2.0, 3.0, 4.0], [40.0, 40.0, 40.0]]);
        assert_eq!(rows(&peek.f32), rows(&s.f32));
        assert_eq!(rows(&frames.before_newest().unwrap().f32), [[2.0, 3.0], [40.0, 40.0]]);
    }

    #[test]
    fn the_rollout_index_matches_the_ring() {
        // One env, k = 3, 5 steps; an episode begins at step 2. Storage: 2 frames before
        // the rollout (rows 0, 1), then steps 0..5 at rows 2..7.
        let starts = [false, false, true, false, false];
        let index = stack_index(5, 1, 3, &starts);
        let expect = [
            [0, 1, 2], // step 0: two frames from before the rollout
            [1, 2, 3],
            [4, 4, 4], // the episode's first frame pads its stack
            [4, 4, 5],
            [4, 5, 6],
        ];
        assert_eq!(index, expect.concat());
        // Two envs interleave: env 1 at odd rows.
        let index = stack_index(2, 2, 2, &[false, false, false, true]);
        assert_eq!(index, [0, 2, 1, 3, 2, 4, 5, 5]);
    }
}

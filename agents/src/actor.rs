//! What a vehicle computer calls to turn one observation into one action, and
//! the guard that keeps a bad action away from the actuators.
//!
//! On board the [`Actor`] is an ONNX [`Policy`]; in training it is the
//! trainer's sampling network. The computers only ever see actions that passed
//! [`Guard::check`]: a failed call, a NaN, an infinity or a value outside the
//! role's contract is counted, logged (rate-limited) and replaced by the
//! caller's safe default (docs/architecture.md#bad-input-is-counted-never-fatal).

use crate::policy::{Policy, Role};

/// One observation row in physical units → one action row in physical units.
pub trait Actor: Send {
    /// The action for `obs` (`role.obs_dim()` floats); an error describes a
    /// failed inference.
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String>;
}

impl Actor for Policy {
    fn act(&mut self, obs: &[f32]) -> Result<Vec<f32>, String> {
        self.run(obs, 1).map_err(|e| e.to_string())
    }
}

/// Log the first few fallbacks of a guard, then one in this many.
const LOG_EVERY: u64 = 1000;
const LOG_FIRST: u64 = 3;

/// Counts and logs the actions of one role that had to be replaced.
#[derive(Clone, Debug)]
pub struct Guard {
    role: Role,
    fallbacks: u64,
}

impl Guard {
    pub fn new(role: Role) -> Self {
        Guard { role, fallbacks: 0 }
    }

    /// Runs `actor` on `obs` and returns its action when it is finite and
    /// inside the contract's bounds; otherwise counts a fallback and returns
    /// `None`, so the caller applies its safe default.
    pub fn check(&mut self, actor: &mut dyn Actor, obs: &[f32]) -> Option<Vec<f32>> {
        let verdict = actor.act(obs).and_then(|a| {
            self.role
                .check_action(&a)
                .map(|()| a)
                .map_err(|e| e.to_string())
        });
        match verdict {
            Ok(a) => Some(a),
            Err(why) => {
                self.fallbacks += 1;
                let n = self.fallbacks;
                if n <= LOG_FIRST || n.is_multiple_of(LOG_EVERY) {
                    tracing::warn!(role = %self.role, fallbacks = n, "policy action replaced by the safe default: {why}");
                }
                None
            }
        }
    }

    /// Actions replaced so far.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }
}

#[cfg(test)]
pub(crate) mod testing {
    use super::Actor;

    /// An actor that always answers the same row (or fails), for tests.
    pub struct Fixed(pub Result<Vec<f32>, String>);

    impl Actor for Fixed {
        fn act(&mut self, _obs: &[f32]) -> Result<Vec<f32>, String> {
            self.0.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::Fixed;
    use super::*;

    #[test]
    fn nan_infinite_out_of_bounds_and_failed_actions_are_replaced_and_counted() {
        let mut g = Guard::new(Role::Moving);
        let ok = vec![0.1, 0.0, -0.2, 0.0, 0.0];
        assert_eq!(g.check(&mut Fixed(Ok(ok.clone())), &[0.0; 13]), Some(ok));
        for bad in [
            Ok(vec![f32::NAN, 0.0, 0.0, 0.0, 0.0]),
            Ok(vec![0.0, f32::INFINITY, 0.0, 0.0, 0.0]),
            Ok(vec![0.0, 0.0, 0.9, 0.0, 0.0]),
            Ok(vec![0.0; 4]),
            Err("session died".to_string()),
        ] {
            assert_eq!(g.check(&mut Fixed(bad), &[0.0; 13]), None);
        }
        assert_eq!(g.fallbacks(), 5);
    }
}

//! The oracle: knows where the target is and sends every UUV straight at it. No
//! method can search faster, so it is the lower bound of the comparison table.

use super::{Plan, PlanInput, Planner};

pub struct Oracle;

impl Planner for Oracle {
    fn plan(&mut self, input: &PlanInput) -> Plan {
        let Some(t) = input.oracle_target else {
            return Plan::default();
        };
        let wp = [t.x as f32, t.y as f32, t.z as f32];
        Plan {
            waypoints: std::array::from_fn(|_| vec![wp]),
            estimate: Some([t.x, t.y, t.z, 1.0]),
        }
    }
}

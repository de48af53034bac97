//! Helpers shared by the unit tests of several modules.

use crate::VehicleId;
use proptest::prelude::*;
use std::path::PathBuf;

/// Every vehicle id the parser accepts (UUV indices start at 1).
pub fn vehicle() -> impl Strategy<Value = VehicleId> {
    prop_oneof![
        Just(VehicleId::Uav),
        any::<u8>().prop_map(|f| VehicleId::Usv { f }),
        (any::<u8>(), 1..=u8::MAX).prop_map(|(f, i)| VehicleId::Uuv { f, i }),
    ]
}

/// Asserts that `k` of `n` Bernoulli(p) trials lies within the two-sided 99.9 %
/// normal bound of Binomial(n, p) (z = 3.2905), plus one trial of continuity slack.
pub fn assert_binomial(k: u64, n: u64, p: f64) {
    let (n, k) = (n as f64, k as f64);
    let bound = 3.2905 * (n * p * (1.0 - p)).sqrt() + 1.0;
    assert!(
        (k - n * p).abs() <= bound,
        "{k} of {n} lost, p = {p}, allowed ±{bound:.1} around {:.1}",
        n * p
    );
}

/// Path of a shipped preset in `configs/links/`.
pub fn preset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../configs/links")
        .join(name)
}

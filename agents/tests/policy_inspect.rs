//! `inspect` reports what a file declares and cross-checks the backends.

mod policy_support;

use hhma_agents::policy::contract::{CONTRACT_VERSION, META_ROLE};
use hhma_agents::policy::{inspect, Backend, CrossCheck, PolicyError, Role};
use policy_support::{edit_model, exported, set_metadata, HIDDEN};

#[test]
fn inspect_reports_contract_parameters_and_backend_agreement() {
    let dir = tempfile::tempdir().unwrap();
    for role in Role::ALL {
        let (_, path) = exported(dir.path(), role, 3);
        let report = inspect(&path).unwrap();
        assert_eq!(report.model.role, role);
        assert_eq!(report.model.contract_version, CONTRACT_VERSION);
        let (o, h1, h2, a) = (role.obs_dim(), HIDDEN[0], HIDDEN[1], role.act_dim());
        let weights = o * h1 + h1 + h1 * h2 + h2 + h2 * a + a;
        assert_eq!(
            report.model.parameters,
            weights + 2 * o + 1 + 2 * a,
            "layers plus normalisation and bounds"
        );
        assert_eq!(report.rows_out_of_bounds, 0);
        match &report.cross_check {
            CrossCheck::Compared { max_abs_diff, .. } => assert!(
                *max_abs_diff <= 1e-5 * 200.0,
                "1e-5 of the 200 m action scale: {report}"
            ),
            // Only one engine: tract runs the batch, or tract is not built.
            CrossCheck::Unavailable(why) => assert!(
                report.backend == Backend::Tract || !cfg!(feature = "tract"),
                "{why}"
            ),
        }
        let text = report.to_string();
        for needle in [
            format!("role        {role} (contract {CONTRACT_VERSION})"),
            format!("float32 [N, {o}]"),
            "opset ai.onnx 17".to_string(),
            "hhma.obs_layout".to_string(),
        ] {
            assert!(text.contains(&needle), "missing {needle:?} in\n{text}");
        }
        println!("{text}\n");
    }
}

#[test]
fn inspect_refuses_a_file_that_breaks_its_contract() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Estimating, 3);
    edit_model(&path, |m| set_metadata(m, META_ROLE, Some("planning")));
    let err = inspect(&path).unwrap_err();
    assert!(
        matches!(
            err,
            PolicyError::ObsLayout {
                role: Role::Planning,
                ..
            }
        ),
        "{err}"
    );
}

/// The shipped policies meet their contracts and both engines agree on them
/// within 1e-5 of each action's range (float32 rounding on actions of ~100 m).
#[test]
fn shipped_policies_meet_their_contracts_on_both_backends() {
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    for role in Role::ALL {
        let report = inspect(models.join(format!("{role}.onnx"))).unwrap();
        assert_eq!(report.model.role, role);
        assert_eq!(report.rows_out_of_bounds, 0, "{report}");
        let range = role
            .action_low()
            .iter()
            .zip(role.action_high())
            .map(|(l, h)| h - l)
            .fold(0.0f32, f32::max);
        if let CrossCheck::Compared { max_abs_diff, .. } = &report.cross_check {
            assert!(*max_abs_diff <= 1e-5 * range, "{report}");
        }
    }
}

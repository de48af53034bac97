//! Loading policy files: good files run; every kind of bad file is refused
//! with its own error naming the file and the expectation
//! (docs/architecture.md#policy-contract).

mod policy_support;

use hhma_agents::policy::contract::{META_CONTRACT, META_OBS_LAYOUT, META_ROLE};
use hhma_agents::policy::pb::{
    tensor_proto::DataType, tensor_shape_proto::dimension::Value as DimValue, type_proto,
    ValueInfoProto,
};
use hhma_agents::policy::{active_backend, Backend, Policy, PolicyError, Role};
use policy_support::{edit_model, exported, max_rel_diff, set_metadata};

fn load_err(path: &std::path::Path, role: Role) -> PolicyError {
    match Policy::load(path, role, Backend::Auto) {
        Ok(_) => panic!("{} loaded as {role}, expected a refusal", path.display()),
        Err(e) => {
            let message = e.to_string();
            assert!(
                message.contains(&path.display().to_string()),
                "message names the file: {message}"
            );
            e
        }
    }
}

/// Second dimension of a graph input or output's declared shape.
fn width_dim(value: &mut ValueInfoProto) -> &mut Option<DimValue> {
    let Some(type_proto::Value::TensorType(t)) =
        value.r#type.as_mut().and_then(|t| t.value.as_mut())
    else {
        panic!("fixture tensors are typed")
    };
    &mut t.shape.as_mut().unwrap().dim[1].value
}

#[test]
fn every_role_loads_and_runs_batches_like_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    for role in Role::ALL {
        let (reference, path) = exported(dir.path(), role, 11);
        let mut policy = Policy::load(&path, role, Backend::Auto).unwrap();
        assert_eq!(policy.role(), role);
        assert_eq!(Some(policy.backend()), active_backend());
        for rows in [1, 7] {
            let obs = reference.sample_observations(rows, 3);
            let actions = policy.run(&obs, rows).unwrap();
            assert_eq!(actions.len(), rows * role.act_dim());
            assert!(max_rel_diff(role, &actions, &reference.forward(&obs)) <= 1e-5);
            for row in actions.chunks_exact(role.act_dim()) {
                role.check_action(row).unwrap();
            }
        }
        assert!(policy.run(&[], 0).unwrap().is_empty());
    }
}

#[test]
fn missing_file_is_refused() {
    let path = tempfile::tempdir().unwrap().path().join("nowhere.onnx");
    assert!(matches!(
        load_err(&path, Role::Moving),
        PolicyError::NotFound { .. }
    ));
}

#[test]
fn non_onnx_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("moving.onnx");
    std::fs::write(&path, "[policy]\nrole = \"moving\"\n").unwrap();
    let err = load_err(&path, Role::Moving);
    assert!(matches!(err, PolicyError::NotOnnx { .. }), "{err}");
}

#[test]
fn truncated_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = load_err(&path, Role::Moving);
    assert!(matches!(err, PolicyError::Truncated { .. }), "{err}");
}

#[test]
fn wrong_input_dimension_is_refused() {
    // An estimating network (31 inputs) relabelled as a moving policy.
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Estimating, 1);
    edit_model(&path, |m| {
        set_metadata(m, META_ROLE, Some("moving"));
        set_metadata(m, META_OBS_LAYOUT, Some(Role::Moving.obs_layout()));
    });
    let err = load_err(&path, Role::Moving);
    assert!(
        matches!(
            err,
            PolicyError::InputShape {
                role: Role::Moving,
                ..
            }
        ),
        "{err}"
    );
    assert!(
        err.to_string().contains("[N, 31], expected [N, 9]"),
        "{err}"
    );
}

#[test]
fn wrong_output_dimension_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Planning, 1);
    edit_model(&path, |m| {
        *width_dim(&mut m.graph.as_mut().unwrap().output[0]) = Some(DimValue::DimValue(6))
    });
    let err = load_err(&path, Role::Planning);
    assert!(
        matches!(
            err,
            PolicyError::OutputShape {
                role: Role::Planning,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("[N, 6], expected [N, 9]"), "{err}");
}

#[test]
fn wrong_dtype_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    edit_model(&path, |m| {
        let input = &mut m.graph.as_mut().unwrap().input[0];
        if let Some(type_proto::Value::TensorType(t)) =
            input.r#type.as_mut().and_then(|t| t.value.as_mut())
        {
            t.elem_type = DataType::Double as i32;
        }
    });
    let err = load_err(&path, Role::Moving);
    assert!(
        matches!(err, PolicyError::Dtype { tensor: "obs", .. }),
        "{err}"
    );
    assert!(
        err.to_string().contains("DOUBLE, expected float32"),
        "{err}"
    );
}

#[test]
fn missing_role_metadata_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    edit_model(&path, |m| set_metadata(m, META_ROLE, None));
    let err = load_err(&path, Role::Moving);
    assert!(matches!(err, PolicyError::MissingRole { .. }), "{err}");
}

#[test]
fn unknown_role_metadata_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    edit_model(&path, |m| set_metadata(m, META_ROLE, Some("steering")));
    let err = load_err(&path, Role::Moving);
    assert!(
        matches!(err, PolicyError::UnknownRole { ref found, .. } if found == "steering"),
        "{err}"
    );
}

#[test]
fn role_mismatch_with_the_slot_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Planning, 1);
    let err = load_err(&path, Role::Moving);
    assert!(
        matches!(
            err,
            PolicyError::RoleMismatch {
                expected: Role::Moving,
                found: Role::Planning,
                ..
            }
        ),
        "{err}"
    );
    assert!(
        err.to_string().contains("float32 [N, 9]"),
        "states the slot's contract: {err}"
    );
}

#[test]
fn other_contract_version_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    edit_model(&path, |m| set_metadata(m, META_CONTRACT, Some("1")));
    let err = load_err(&path, Role::Moving);
    assert!(
        matches!(err, PolicyError::ContractVersion { found: Some(ref v), .. } if v == "1"),
        "{err}"
    );
    assert!(
        err.to_string().contains("retrain"),
        "says how to fix it: {err}"
    );
    // Contract 2 reads as 3 wherever the prior is centred: still loaded.
    edit_model(&path, |m| set_metadata(m, META_CONTRACT, Some("2")));
    let p = Policy::load(&path, Role::Moving, Backend::Auto).unwrap();
    assert_eq!(p.info().contract_version, "2");
}

#[test]
fn an_opset_outside_the_contract_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    for (domain, version, found) in [
        ("", 16, Some(16)),
        ("ai.onnx", 22, Some(22)),
        ("com.example", 1, None),
    ] {
        edit_model(&path, |m| {
            m.opset_import[0].domain = domain.into();
            m.opset_import[0].version = version;
        });
        let err = load_err(&path, Role::Moving);
        assert!(
            matches!(err, PolicyError::Opset { found: f, .. } if f == found),
            "{err}"
        );
        assert!(
            err.to_string().contains("opset 17–21"),
            "names the range: {err}"
        );
    }
}

#[test]
fn other_observation_layout_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    edit_model(&path, |m| {
        set_metadata(m, META_OBS_LAYOUT, Some("u,v,w,q,r,theta,ahead,left,up"))
    });
    let err = load_err(&path, Role::Moving);
    assert!(matches!(err, PolicyError::ObsLayout { .. }), "{err}");
}

#[test]
fn run_with_a_partial_row_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    let mut policy = Policy::load(&path, Role::Moving, Backend::Auto).unwrap();
    let err = policy.run(&[0.0; 20], 2).unwrap_err();
    assert!(
        matches!(
            err,
            PolicyError::BatchShape {
                rows: 2,
                got: 20,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn a_second_backend_in_one_process_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, path) = exported(dir.path(), Role::Moving, 1);
    let active = Policy::load(&path, Role::Moving, Backend::Auto)
        .unwrap()
        .backend();
    let other = if active == Backend::Tract {
        Backend::OnnxRuntime
    } else {
        Backend::Tract
    };
    let err = Policy::load(&path, Role::Moving, other)
        .err()
        .expect("the other backend is refused");
    assert!(
        matches!(err, PolicyError::BackendUnavailable { requested, .. } if requested == other),
        "{err}"
    );
}

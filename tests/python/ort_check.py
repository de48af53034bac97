"""Reference client for hhma's ONNX policies (agents/tests/policy_python.rs).

Usage: ort_check.py MODEL.onnx OBS.f32 ACT.f32 OBS_DIM

Runs `onnx.checker.check_model(full_check=True)` on MODEL, then feeds the
little-endian float32 rows of OBS (OBS_DIM wide) through Python's own
onnxruntime and writes the actions to ACT as little-endian float32. Prints the
model's hhma.* metadata so the caller can see the file as a third party does.
Exit codes: 0 ok, 3 onnx/onnxruntime/numpy missing (run scripts/setup-python.sh).
"""

import sys

try:
    import numpy as np
    import onnx
    import onnxruntime as ort
except ImportError as e:  # a Python without the pinned packages
    print(f"missing Python package: {e.name}; run scripts/setup-python.sh", file=sys.stderr)
    sys.exit(3)


def main() -> None:
    model_path, obs_path, act_path, obs_dim = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    model = onnx.load(model_path)
    onnx.checker.check_model(model, full_check=True)
    meta = {p.key: p.value for p in model.metadata_props}
    print("metadata", {k: v for k, v in meta.items() if k.startswith("hhma.")})

    obs = np.fromfile(obs_path, dtype="<f4").reshape(-1, obs_dim)
    session = ort.InferenceSession(model_path, providers=["CPUExecutionProvider"])
    (action,) = session.run(["action"], {"obs": obs})
    assert action.dtype == np.float32, action.dtype
    assert action.shape[0] == obs.shape[0], action.shape
    action.astype("<f4").tofile(act_path)
    print("onnxruntime", ort.__version__, "onnx", onnx.__version__, "rows", obs.shape[0], "ok")


if __name__ == "__main__":
    main()

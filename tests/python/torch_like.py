"""A network as `torch.onnx.export` writes a Stable-Baselines3 actor (tests/adopt.rs).

Usage:
  torch_like.py make OUT.onnx OBS_DIM ACT_DIM [--final-tanh] [--external]
                [--outputs K] [--int-input] [--seed S]
  torch_like.py run MODEL.onnx OBS.f32 ACT.f32

`make` builds, with the onnx helper API, what PyTorch's exporters produce and
`hhma policy adopt` has to take: input `input`, output `output`, batch fixed at
1 (no dynamic_axes), opset 18 and IR 10, intermediate shapes in value_info, an
extra PyTorch opset domain, no hhma.* metadata, normalised actions (an MLP of
SB3's default shape: Gemm + Tanh twice, then the action head, with `--final-tanh`
a Tanh after it), random weights from the seed. `--external` saves the weights
in OUT.onnx.data beside it (ONNX external data), `--outputs 2` adds a value head
as a second output, `--int-input` takes int64 observations and casts them.

`run` feeds the little-endian float32 rows of OBS through the model on Python's
onnxruntime one row at a time (its batch is fixed at 1) and writes its first
output to ACT as little-endian float32.
Exit codes: 0 ok, 3 onnx/onnxruntime/numpy missing (run scripts/setup-python.sh).
"""

import argparse
import os
import sys

try:
    import numpy as np
    import onnx
    import onnxruntime as ort
    from onnx import TensorProto, helper, numpy_helper
except ImportError as e:  # a Python without the pinned packages
    print(f"missing Python package: {e.name}; run scripts/setup-python.sh", file=sys.stderr)
    sys.exit(3)

HIDDEN = 64


def make(args: argparse.Namespace) -> None:
    rng = np.random.default_rng(args.seed)
    nodes, inits, infos = [], [], []

    def linear(x: str, name: str, out: str, n_in: int, n_out: int) -> str:
        limit = np.sqrt(6.0 / (n_in + n_out))
        w = rng.uniform(-limit, limit, (n_out, n_in)).astype(np.float32)
        b = rng.uniform(-0.1, 0.1, n_out).astype(np.float32)
        inits.extend([numpy_helper.from_array(w, f"{name}.weight"), numpy_helper.from_array(b, f"{name}.bias")])
        nodes.append(helper.make_node("Gemm", [x, f"{name}.weight", f"{name}.bias"], [out], name=f"node_{out}", transB=1))
        return out

    def tanh(x: str, out: str) -> str:
        nodes.append(helper.make_node("Tanh", [x], [out], name=f"node_{out}"))
        return out

    def info(name: str, width: int) -> None:
        infos.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, width]))

    in_type = TensorProto.INT64 if args.int_input else TensorProto.FLOAT
    inputs = [helper.make_tensor_value_info("input", in_type, [1, args.obs_dim])]
    x = "input"
    if args.int_input:
        nodes.append(helper.make_node("Cast", ["input"], ["_to_copy"], name="node__to_copy", to=TensorProto.FLOAT))
        x = "_to_copy"
        info(x, args.obs_dim)
    width = args.obs_dim
    for i, suffix in enumerate(["", "_1"]):
        x = linear(x, f"mlp_extractor.policy_net.{2 * i}", f"linear{suffix}", width, HIDDEN)
        info(x, HIDDEN)
        x = tanh(x, f"tanh{suffix}")
        info(x, HIDDEN)
        width = HIDDEN
    features = x
    if args.final_tanh:
        x = linear(x, "action_net", "linear_2", width, args.act_dim)
        info(x, args.act_dim)
        tanh(x, "output")
    else:
        linear(x, "action_net", "output", width, args.act_dim)
    outputs = [helper.make_tensor_value_info("output", TensorProto.FLOAT, [1, args.act_dim])]
    for k in range(1, args.outputs):
        name = f"value_{k}"
        linear(features, f"value_net_{k}", name, width, 1)
        outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, [1, 1]))

    graph = helper.make_graph(nodes, "main_graph", inputs, outputs, inits, value_info=infos)
    model = helper.make_model(
        graph,
        ir_version=10,
        opset_imports=[helper.make_opsetid("", 18), helper.make_opsetid("pkg.onnxscript.torch_lib.common", 1)],
        producer_name="pytorch",
        producer_version="2.5.0",
    )
    onnx.checker.check_model(model, full_check=True)
    if args.external:
        location = os.path.basename(args.out) + ".data"
        onnx.save_model(model, args.out, save_as_external_data=True, all_tensors_to_one_file=True, location=location)
    else:
        onnx.save_model(model, args.out)
    print("wrote", args.out, "external" if args.external else "self-contained")


def run(args: argparse.Namespace) -> None:
    session = ort.InferenceSession(args.model, providers=["CPUExecutionProvider"])
    (inp,) = session.get_inputs()
    obs = np.fromfile(args.obs, dtype="<f4").reshape(-1, inp.shape[1])
    first = session.get_outputs()[0].name
    rows = [session.run([first], {inp.name: row[None, :]})[0] for row in obs]
    np.concatenate(rows).astype("<f4").tofile(args.act)
    print("onnxruntime", ort.__version__, "rows", obs.shape[0], "ok")


def main() -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("make")
    m.add_argument("out")
    m.add_argument("obs_dim", type=int)
    m.add_argument("act_dim", type=int)
    m.add_argument("--final-tanh", action="store_true")
    m.add_argument("--external", action="store_true")
    m.add_argument("--outputs", type=int, default=1)
    m.add_argument("--int-input", action="store_true")
    m.add_argument("--seed", type=int, default=0)
    r = sub.add_parser("run")
    r.add_argument("model")
    r.add_argument("obs")
    r.add_argument("act")
    args = parser.parse_args()
    make(args) if args.cmd == "make" else run(args)


if __name__ == "__main__":
    main()

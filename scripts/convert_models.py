"""Converts MediaPipe's hand models from TFLite to ONNX for ONNX Runtime, and checks them.

Run by scripts/setup.sh inside its converter venv (tf2onnx 1.17.0, tensorflow-cpu 2.19.1,
onnxruntime 1.31.1). Usage: convert_models.py MODULES_DIR OUT_DIR, where MODULES_DIR is the
wheel's mediapipe/modules folder.

Two steps per model:
1. tf2onnx converts the .tflite (opset 13).
2. Every PRelu(x, a) is rewritten as Relu(x) - a * Relu(-x): the same function, but ONNX
   Runtime's CPU PRelu kernel took ~41% of the palm detector's time (measured here).
Then the ONNX model and the original TFLite model are run on the same random inputs and their
outputs compared; a relative error above 1e-4 stops the set-up.

Each landmark model is also cut into three parts, NAME.stem.onnx, NAME.body.onnx and
NAME.head.onnx, for the pose node's `mixed` precision (OpenVINO runs the stem and the head in
f32, the body in bf16). The stem ends where the first residual block begins; the head starts at
the global average pool's output, so the 1152 pooled features reach the fully connected layers
in f32. Measured on the four real-photo crops (AMD EPYC with AVX512-BF16): bf16 throughout put
the keypoints 0.63 px from f32, bf16 with this stem and head in f32 0.28 px. The three parts run
in a chain must give the whole model's outputs (relative error 1e-5), or the set-up stops.
"""
import os
import sys

import numpy as np
import onnx
import onnx.utils
import onnxruntime as ort
import tensorflow as tf
import tf2onnx
from onnx import helper

MODELS = {
    "palm_detection_full": "palm_detection/palm_detection_full.tflite",
    "palm_detection_lite": "palm_detection/palm_detection_lite.tflite",
    "hand_landmark_full": "hand_landmark/hand_landmark_full.tflite",
    "hand_landmark_lite": "hand_landmark/hand_landmark_lite.tflite",
}


def rewrite_prelu(model: onnx.ModelProto) -> int:
    graph = model.graph
    nodes = []
    count = 0
    for node in graph.node:
        if node.op_type != "PRelu":
            nodes.append(node)
            continue
        x, slope = node.input
        (y,) = node.output
        base = node.name or f"prelu_{count}"
        pos, neg_x, neg, scaled = (f"{base}/{s}" for s in ("pos", "neg_x", "neg", "scaled"))
        nodes += [
            helper.make_node("Relu", [x], [pos], name=pos),
            helper.make_node("Neg", [x], [neg_x], name=neg_x),
            helper.make_node("Relu", [neg_x], [neg], name=neg),
            helper.make_node("Mul", [slope, neg], [scaled], name=scaled),
            helper.make_node("Sub", [pos, scaled], [y], name=f"{base}/sub"),
        ]
        count += 1
    del graph.node[:]
    graph.node.extend(nodes)
    return count


def check(tflite_path: str, onnx_path: str) -> float:
    interp = tf.lite.Interpreter(model_path=tflite_path)
    interp.allocate_tensors()
    session = ort.InferenceSession(onnx_path, providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    (inp,) = interp.get_input_details()
    x = rng.random(inp["shape"], dtype=np.float32)
    interp.set_tensor(inp["index"], x)
    interp.invoke()
    expected = {o["name"]: interp.get_tensor(o["index"]) for o in interp.get_output_details()}
    got = session.run(None, {session.get_inputs()[0].name: x})
    worst = 0.0
    # tf2onnx names the outputs Identity, Identity_1, ...; match them by shape and order.
    exp_sorted = sorted(expected.values(), key=lambda a: (a.size, a.shape))
    got_sorted = sorted(got, key=lambda a: (a.size, a.shape))
    for e, g in zip(exp_sorted, got_sorted):
        if e.shape != g.shape:
            raise SystemExit(f"{onnx_path}: output shape {g.shape} != TFLite's {e.shape}")
        err = float(np.max(np.abs(e - g)) / (np.max(np.abs(e)) + 1e-6))
        worst = max(worst, err)
    return worst


PARTS = ("stem", "body", "head")


def single_crossing(nodes, outputs, k):
    """The one tensor that nodes[:k] pass to nodes[k:] (or the graph's outputs), else None."""
    made = {o for n in nodes[:k] for o in n.output}
    used = {i for n in nodes[k:] for i in n.input} | set(outputs)
    live = [t for t in made if t in used]
    return live[0] if len(live) == 1 else None


def split_landmark(path: str) -> list:
    """Writes the stem, body and head of the landmark model at `path`; returns their paths."""
    model = onnx.load(path)
    nodes = list(model.graph.node)
    outputs = [o.name for o in model.graph.output]
    first_add = next(k for k, n in enumerate(nodes) if n.op_type == "Add")
    stem_end = next(
        t for t in (single_crossing(nodes, outputs, k) for k in range(first_add, 0, -1)) if t
    )
    pools = [n for n in nodes if n.op_type == "GlobalAveragePool"]
    if len(pools) != 1:
        raise SystemExit(f"{path}: expected one GlobalAveragePool, found {len(pools)}; cannot split")
    pooled = pools[0].output[0]
    cuts = [model.graph.input[0].name, stem_end, pooled]
    base = path[: -len(".onnx")]
    written = []
    for i, part in enumerate(PARTS):
        out = [cuts[i + 1]] if i + 1 < len(cuts) else outputs
        dst = f"{base}.{part}.onnx"
        onnx.utils.extract_model(path, dst + ".tmp", [cuts[i]], out, check_model=True)
        written.append(dst + ".tmp")
    return written


def check_chain(whole: str, parts: list) -> float:
    """The worst relative difference between the whole model and its parts run in a chain."""
    opts = ort.SessionOptions()
    run = lambda p: ort.InferenceSession(p, opts, providers=["CPUExecutionProvider"])
    full = run(whole)
    chain = [run(p) for p in parts]
    rng = np.random.default_rng(1)
    x = rng.random([d if isinstance(d, int) else 1 for d in full.get_inputs()[0].shape], dtype=np.float32)
    expected = dict(zip([o.name for o in full.get_outputs()], full.run(None, {full.get_inputs()[0].name: x})))
    t = x
    for s in chain[:-1]:
        (t,) = s.run(None, {s.get_inputs()[0].name: t})
    last = chain[-1]
    got = dict(zip([o.name for o in last.get_outputs()], last.run(None, {last.get_inputs()[0].name: t})))
    if set(got) != set(expected):
        raise SystemExit(f"{whole}: the head's outputs {sorted(got)} are not the model's {sorted(expected)}")
    return max(float(np.max(np.abs(expected[k] - got[k])) / (np.max(np.abs(expected[k])) + 1e-6)) for k in expected)


def main() -> None:
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    modules, out = sys.argv[1], sys.argv[2]
    os.makedirs(out, exist_ok=True)
    for name, rel in MODELS.items():
        src = os.path.join(modules, rel)
        dst = os.path.join(out, f"{name}.onnx")
        model, _ = tf2onnx.convert.from_tflite(src, opset=13)
        rewritten = rewrite_prelu(model)
        onnx.checker.check_model(model)
        tmp = dst + ".tmp"
        onnx.save(model, tmp)
        err = check(src, tmp)
        if err > 1e-4:
            raise SystemExit(f"{name}: ONNX output differs from TFLite by {err:.2e} (relative); not installed")
        os.replace(tmp, dst)
        print(f"setup: {name}.onnx: {rewritten} PRelu rewritten, max relative error vs TFLite {err:.1e}", file=sys.stderr)
        if name.startswith("hand_landmark"):
            parts = split_landmark(dst)
            err = check_chain(dst, parts)
            if err > 1e-5:
                raise SystemExit(f"{name}: its stem, body and head differ from the whole by {err:.2e}; not installed")
            for p in parts:
                os.replace(p, p[: -len(".tmp")])
            print(f"setup: {name}.{{stem,body,head}}.onnx: chained, max relative error vs the whole {err:.1e}", file=sys.stderr)


if __name__ == "__main__":
    main()

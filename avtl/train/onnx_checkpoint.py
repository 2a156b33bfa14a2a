"""Rebuild a trainable Ultralytics checkpoint from a YOLOv8 detector that avtl exported to ONNX.

A user who has only the shipped ``models/ptl-detector-*.onnx`` (the ``.pt`` it came from is not shipped:
it is 6 MB of pickle, and no pretrained weights can be downloaded) can still fine-tune it. Ultralytics'
exporter fuses each convolution with its batch norm before export, so the ONNX graph keeps the
initializers ``model.<i>...conv.weight`` and ``...conv.bias`` under the names of the PyTorch modules.
Loading those into a freshly built ``yolov8n.yaml`` network whose batch norms are set to the identity
plus the fused bias (weight 1, bias b, running mean 0, running variance 1 - eps) gives a network that
computes exactly what the ONNX graph computes in evaluation mode.

Training mode normalises by the statistics of each batch instead, which an identity batch norm would turn
into a different network on the first step. :func:`calibrate_batchnorm` therefore measures, on a few
training images, the mean m and variance v of each convolution's output and sets the batch norm to
weight sqrt(v + eps), bias b + m, running mean m, running variance v: still exactly the ONNX graph in
evaluation mode, and close to it on a training batch, so fine-tuning starts from the shipped detector.

Everything is checked: an initializer of the graph that no module takes, or a module that no initializer
fills, means the ONNX file is not a YOLOv8 export of this architecture, and nothing is written.
"""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np

from avtl.train import configure_offline_ultralytics

#: Weights keep the PyTorch module path (``model.22.cv3.0.2.weight``); the exporter's own constants (split
#: sizes, ``/model.22/Constant_output_0``, ``onnx::Split_138``) are named otherwise.
_WEIGHT_PREFIX = "model."


def onnx_initializers(onnx_path: Path) -> dict[str, np.ndarray]:
    """The named weight tensors of an ONNX graph (constants the exporter made are left out)."""
    import onnx
    from onnx import numpy_helper

    graph = onnx.load(str(onnx_path)).graph
    return {
        init.name: numpy_helper.to_array(init)
        for init in graph.initializer
        if init.name.startswith(_WEIGHT_PREFIX)
    }


def detection_model_from_onnx(
    onnx_path: Path, model_yaml: str = "yolov8n.yaml", names: list[str] | None = None
):
    """An Ultralytics ``DetectionModel`` (training mode, un-fused) holding the weights of ``onnx_path``."""
    configure_offline_ultralytics()
    import torch
    from ultralytics.nn.modules import Conv
    from ultralytics.nn.tasks import DetectionModel

    weights = onnx_initializers(Path(onnx_path))
    cls_key = next((k for k in weights if k.endswith(".cv3.0.2.weight")), None)
    if cls_key is None:
        raise ValueError(f"{onnx_path}: no YOLOv8 detection head (cv3.0.2) among the ONNX initializers")
    nc = int(weights[cls_key].shape[0])
    if names is not None and len(names) != nc:
        raise ValueError(f"{onnx_path}: the graph predicts {nc} classes, the manifest names {len(names)}")
    model = DetectionModel(cfg=model_yaml, nc=nc, verbose=False)
    model.names = {i: n for i, n in enumerate(names or [f"class{i}" for i in range(nc)])}

    used: set[str] = set()

    def take(key: str, like: torch.Tensor) -> torch.Tensor:
        if key not in weights:
            raise ValueError(f"{onnx_path}: no initializer {key!r}; not a {model_yaml} export")
        value = torch.from_numpy(np.array(weights[key], dtype=np.float32))  # a writable copy
        if tuple(value.shape) != tuple(like.shape):
            raise ValueError(
                f"{onnx_path}: {key} has shape {tuple(value.shape)}, {model_yaml} expects {tuple(like.shape)}"
            )
        used.add(key)
        return value

    with torch.no_grad():
        for module_name, module in model.named_modules():
            if isinstance(module, Conv):
                conv, bn = module.conv, module.bn
                conv.weight.copy_(take(f"{module_name}.conv.weight", conv.weight))
                bias = take(f"{module_name}.conv.bias", bn.bias)
                # The identity batch norm: (x - 0) / sqrt((1 - eps) + eps) * 1 + bias = x + bias.
                bn.weight.fill_(1.0)
                bn.bias.copy_(bias)
                bn.running_mean.zero_()
                bn.running_var.fill_(1.0 - bn.eps)
            elif isinstance(module, torch.nn.Conv2d) and module.bias is not None:
                # The head's last 1x1 convolutions carry their own bias and no batch norm.
                if module_name.endswith(".conv") and f"{module_name}.bias" not in weights:
                    continue  # a Conv's inner conv, filled above
                module.weight.copy_(take(f"{module_name}.weight", module.weight))
                module.bias.copy_(take(f"{module_name}.bias", module.bias))
    # The DFL's fixed 0..15 projection may be folded into a constant of the graph; it is not trained.
    left = sorted(k for k in weights if k not in used and not k.endswith("dfl.conv.weight"))
    if left:
        raise ValueError(
            f"{onnx_path}: {len(left)} initializers fit no module of {model_yaml}, e.g. {left[:3]}"
        )
    return model


def calibrate_batchnorm(model, images: list[np.ndarray], imgsz: int = 320) -> int:
    """Set every identity batch norm of ``model`` to the statistics of its input on ``images`` (BGR
    arrays), keeping the network's evaluation-mode output unchanged; returns the images used."""
    import cv2
    import torch
    from ultralytics.nn.modules import Conv

    batch = []
    for img in images:
        h, w = img.shape[:2]
        s = imgsz / max(h, w)
        small = cv2.resize(img, (max(32, round(w * s / 32) * 32), max(32, round(h * s / 32) * 32)))
        batch.append(small)
    if not batch:
        return 0
    stats: dict[str, list] = {}
    hooks = []
    for name, module in model.named_modules():
        if isinstance(module, Conv):

            def hook(_m, inputs, _out, name=name):
                z = inputs[0].detach().double()
                stats.setdefault(name, []).append(
                    (z.mean((0, 2, 3)), (z * z).mean((0, 2, 3)), z[0, 0].numel())
                )

            hooks.append(module.bn.register_forward_hook(hook))
    model.eval()
    with torch.no_grad():
        for img in batch:  # one at a time: the images need not share a size
            x = (
                torch.from_numpy(np.ascontiguousarray(img[..., ::-1].transpose(2, 0, 1))).float()[None]
                / 255.0
            )
            model(x)
    for h in hooks:
        h.remove()
    modules = dict(model.named_modules())
    with torch.no_grad():
        for name, parts in stats.items():
            weights = torch.tensor([n for _, _, n in parts], dtype=torch.float64)
            mean = sum(m * n for m, _, n in parts) / weights.sum()
            square = sum(q * n for _, q, n in parts) / weights.sum()
            var = (square - mean * mean).clamp_min(1e-6)
            bn = modules[name].bn
            fused_bias = bn.bias.double() - bn.running_mean.double()  # identity norm: running mean 0
            bn.running_mean.copy_(mean.float())
            bn.running_var.copy_(var.float())
            bn.weight.copy_(torch.sqrt(var + bn.eps).float())
            bn.bias.copy_((fused_bias + mean).float())
    return len(batch)


def checkpoint_from_onnx(
    onnx_path: Path,
    out_pt: Path,
    model_yaml: str = "yolov8n.yaml",
    names: list[str] | None = None,
    calibration_images: list[np.ndarray] | None = None,
    imgsz: int = 320,
) -> Path:
    """Write ``out_pt``, an Ultralytics checkpoint that ``YOLO(out_pt)`` loads and ``train`` fine-tunes;
    with ``calibration_images`` its batch norms carry their statistics (:func:`calibrate_batchnorm`)."""
    import torch
    import ultralytics

    model = detection_model_from_onnx(onnx_path, model_yaml, names)
    if calibration_images:
        calibrate_batchnorm(model, calibration_images, imgsz)
    model.args = {"task": "detect", "model": model_yaml}
    out_pt = Path(out_pt)
    out_pt.parent.mkdir(parents=True, exist_ok=True)
    torch.save(
        {
            "date": datetime.datetime.now(datetime.UTC).isoformat(),
            "version": ultralytics.__version__,
            "epoch": -1,
            "best_fitness": None,
            "model": model,
            "ema": None,
            "updates": None,
            "optimizer": None,
            "train_args": {"task": "detect", "model": model_yaml},
            "train_metrics": None,
            "source": f"rebuilt from {Path(onnx_path).name} by avtl.train.onnx_checkpoint",
        },
        out_pt,
    )
    return out_pt

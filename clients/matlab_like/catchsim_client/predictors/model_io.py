"""Model files: one ``.npz`` holding every sub-network's arrays and a JSON metadata string.

Loading needs numpy only (no torch, no pickle), so the control loop can read a model and
predict with :meth:`NumpyFNN.predict` in microseconds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .fnn import MinMax, NumpyFNN, Subnet

FORMAT = "catchsim-fnn/1"
_ARRAYS = ("W1", "b1", "W2", "b2")


def save_model(path: str | Path, model: NumpyFNN) -> Path:
    """Write ``model`` to ``path`` (``.npz``); its metadata goes in as JSON.

    The metadata should hold L, the archetype, layouts, the training-data hash, training
    options and versions; :func:`.mccv.run_mccv` fills these in.
    """
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    for i, net in enumerate(model.subnets):
        for name in _ARRAYS:
            arrays[f"s{i}_{name}"] = getattr(net, name)
        arrays[f"s{i}_columns"] = np.asarray(net.columns, dtype=np.int64)
        for which, scale in (("x", net.x_scale), ("y", net.y_scale)):
            arrays[f"s{i}_{which}_gain"] = scale.gain
            arrays[f"s{i}_{which}_offset"] = scale.offset
    meta = {"format": FORMAT, "n_subnets": len(model.subnets), **model.metadata}
    arrays["metadata_json"] = np.array(json.dumps(meta))
    with path.open("wb") as fh:
        # mypy matches the unpacked arrays against numpy 2's allow_pickle: bool keyword; naming
        # allow_pickle here instead would store it as an array under numpy 1.26, which we support.
        np.savez(fh, **arrays)  # type: ignore[arg-type]
    return path


def load_model(path: str | Path) -> NumpyFNN:
    """Read a model written by :func:`save_model`."""
    with np.load(Path(path), allow_pickle=False) as data:
        meta = json.loads(str(data["metadata_json"]))
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: not a {FORMAT} model file")
        subnets = [
            Subnet(
                columns=tuple(int(c) for c in data[f"s{i}_columns"]),
                x_scale=MinMax(data[f"s{i}_x_gain"], data[f"s{i}_x_offset"]),
                y_scale=MinMax(data[f"s{i}_y_gain"], data[f"s{i}_y_offset"]),
                **{name: data[f"s{i}_{name}"] for name in _ARRAYS},
            )
            for i in range(meta.pop("n_subnets"))
        ]
    meta.pop("format")
    return NumpyFNN(subnets, meta)

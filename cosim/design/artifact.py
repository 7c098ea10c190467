"""The design artifact: a :class:`Design` (in-process) and its JSON form (on disk)."""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.infra.outputs import write_json_atomic

#: Keys whose values are matrices/vectors (numpy arrays after load_artifact).
MATRIX_KEYS = (
    "A",
    "B",
    "C",
    "B_r",
    "C_c",
    "B_v",
    "B1",
    "B2",
    "G",
    "H",
    "E",
    "L1",
    "L2",
    "L",
    "A0",
    "A_h",
    "F",
    "L_r",
    "Q",
    "R",
    "x0_obs",
    "A_p",
    "B_p",
    "C_p",
    "A_delta",
    "A_delta_design",
    "N",
)
NESTED_MATRIX_KEYS = {
    "coordinates": ("T_x", "T_y", "T_u"),
    "adaptive": ("P0",),
    "lmi_solution": ("X1", "X11", "X12", "X2", "Y", "Z", "N"),
}


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if np.iscomplexobj(obj):
            return [[float(z.real), float(z.imag)] for z in obj.ravel()]
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, float) and not np.isfinite(obj):
        return None if np.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, Path):
        return str(obj)
    return obj


@dataclass
class Design:
    """A finished design. ``data`` holds every artifact key (numpy arrays for matrices, design
    coordinates unless a key says physical); ``table`` the paper-vs-computed comparison rows."""

    data: dict
    table: list = field(default_factory=list)

    def __getitem__(self, key):
        return self.data[key]

    def to_dict(self):
        """JSON-ready dict (lists, not arrays); includes the comparison table under
        ``comparison``."""
        out = _jsonable(self.data)
        out["comparison"] = _jsonable(self.table)
        return out


def save_artifact(design_or_dict, path):
    """Write the artifact as JSON, atomically (a temporary file renamed into place)."""
    obj = (
        design_or_dict.to_dict()
        if isinstance(design_or_dict, Design)
        else _jsonable(design_or_dict)
    )
    write_json_atomic(path, obj)


def load_artifact(path):
    """Read an artifact written by :func:`save_artifact`; matrices come back as numpy arrays."""
    with open(path, encoding="utf-8") as fh:
        data = json.load(fh)
    return arrays_from_dict(data)


def arrays_from_dict(data):
    """Convert the matrix entries of a JSON-form artifact dict to float numpy arrays (in place
    copy)."""
    data = dict(data)
    for key in MATRIX_KEYS:
        if key in data and data[key] is not None:
            data[key] = np.array(data[key], dtype=float)
    for outer, keys in NESTED_MATRIX_KEYS.items():
        if isinstance(data.get(outer), dict):
            data[outer] = dict(data[outer])
            for key in keys:
                if key in data[outer]:
                    data[outer][key] = np.array(data[outer][key], dtype=float)
    return data

"""Design settings beyond the gain set: checking the allocation weights and the gain bound, the
memo key of a design, the allocation split.

No cvxpy or python-control here: the scenario loader and the campaign parent call these cheaply,
before any design is built.

The weights ``W = diag(w_elevator, w_stabilizer) > 0`` define the design inputs ``ũ`` by
``u_phys = W^(1/2) ũ`` (:func:`cosim.design.model.design_coordinates`). ``W = I`` is the paper's
case and gives the unweighted artifact exactly.
"""

import math
from pathlib import Path

import numpy as np

from cosim.infra.errors import InputError

#: Surfaces the weights are given for, in order (the design model's ``plant.surface_inputs``).
WEIGHT_NAMES = ("w_elevator", "w_stabilizer")

#: Why the paper's printed gains are refused with a weighted allocation.
PAPER_REFUSAL = (
    "the paper's printed F was designed for the unweighted allocation (W = I); a weighted "
    "allocation changes B_v and the design coordinates, so the printed F is not a design for it: "
    'use gains = "synthesized"'
)


def normalise_allocation_weights(
    weights, gains=None, source="allocation_weights", key="", error=InputError
):
    """Check allocation weights and return their canonical, hashable form.

    Parameters
    ----------
    weights : sequence of two numbers, or None
        ``[w_elevator, w_stabilizer]``, each finite and > 0 (dimensionless; only their ratio moves
        the allocation, but both are kept as given). None means ``W = I``.
    gains : {"paper", "synthesized"}, optional
        When given, the combination is checked too: ``"paper"`` with ``W != I`` is refused
        (:data:`PAPER_REFUSAL`).
    source, key : str
        Named in the error (e.g. the scenario file and ``controller.allocation_weights``).
    error : type
        The :class:`~cosim.infra.errors.InputError` subclass raised (e.g. ``ScenarioError``).

    Returns
    -------
    tuple of float or None
        None for ``W = I`` (every weight exactly 1), else ``(w_elevator, w_stabilizer)`` as floats.

    Raises
    ------
    error
        A weight that is not a number, not finite or not > 0, the wrong count, or paper gains with
        ``W != I``.
    """
    if weights is None:
        return None
    if (
        isinstance(weights, (str, bytes))
        or not hasattr(weights, "__len__")
        or len(weights) != len(WEIGHT_NAMES)
    ):
        raise error(
            source,
            key,
            f"must be a list of {len(WEIGHT_NAMES)} numbers [{', '.join(WEIGHT_NAMES)}], got "
            f"{weights!r}",
        )
    out = []
    for name, w in zip(WEIGHT_NAMES, weights):
        if isinstance(w, bool) or not isinstance(w, (int, float, np.integer, np.floating)):
            raise error(source, key, f"{name} must be a number, got {w!r}")
        w = float(w)
        if not math.isfinite(w) or w <= 0.0:
            raise error(source, key, f"{name} must be finite and > 0, got {w!r}")
        out.append(w)
    if all(w == 1.0 for w in out):
        return None
    if gains == "paper":
        raise error(source, key, PAPER_REFUSAL)
    return tuple(out)


#: Why the paper's printed gains are refused with a gain bound.
GAIN_BOUND_REFUSAL = (
    'needs gains = "synthesized": the bound is a constraint of the LMI synthesis, and the '
    "paper's printed F is not synthesized"
)


def normalise_gain_bound(bound, gains=None, source="gain_bound", key="", error=InputError):
    """Check a bound on ``||F||_2`` and return it as a float (or None).

    Parameters
    ----------
    bound : number or None
        ``b``, finite and > 0: the synthesized state-feedback gain must satisfy ``||F||_2 <= b``
        (spectral norm, design coordinates: rad of virtual control per unit of design state).
        None: no bound.
    gains : {"paper", "synthesized"}, optional
        When given, ``"paper"`` with a bound is refused (:data:`GAIN_BOUND_REFUSAL`).
    source, key, error
        As in :func:`normalise_allocation_weights`.
    """
    if bound is None:
        return None
    if isinstance(bound, bool) or not isinstance(bound, (int, float, np.integer, np.floating)):
        raise error(source, key, f"must be a number, got {bound!r}")
    bound = float(bound)
    if not math.isfinite(bound) or bound <= 0.0:
        raise error(source, key, f"must be finite and > 0 (a bound on ||F||_2), got {bound!r}")
    if gains == "paper":
        raise error(source, key, GAIN_BOUND_REFUSAL)
    return bound


def design_key(gains="paper", model_path=None, allocation_weights=None, gain_bound=None):
    """A hashable key naming one design: what :func:`cosim.design.build_design` memoises on.

    Two calls with equal keys build the same artifact (up to ``solver.solve_time_s`` and the
    provenance stamp). Reads and hashes the design-model file (a few kB), nothing else.

    Returns
    -------
    tuple
        ``(gains, resolved model path, model file SHA-256, weights)`` with the weights as
        :func:`normalise_allocation_weights` returns them (None for ``W = I``), and the gain bound
        (:func:`normalise_gain_bound`) appended when there is one.
    """
    from cosim.design.model import DEFAULT_MODEL_PATH
    from cosim.infra.provenance import hash_file

    path = Path(model_path) if model_path is not None else DEFAULT_MODEL_PATH
    weights = normalise_allocation_weights(allocation_weights, gains=gains)
    bound = normalise_gain_bound(gain_bound, gains=gains)
    digest = hash_file(path) if path.is_file() else None
    key = (gains, str(path.resolve()), digest, weights)
    return key if bound is None else key + (("gain_bound", bound),)


def allocation_split(design):
    """Where the fixed allocation sends the virtual control, per surface.

    Parameters
    ----------
    design : Design or dict
        An ISM/UIO artifact (``B2``, ``coordinates.T_u``, ``input_names``).

    Returns
    -------
    dict
        ``u_per_v``: ``T_u B2ᵀ`` (rad of each surface per unit of virtual control, physical
        deflections about trim), ``fraction``: ``|u_i| / ||u||`` per surface for ``l = 1`` (the
        figure quoted as "~0.91 of the virtual control goes to the stabilizer" for ``W = I``), and
        ``allocation_weights`` (``[1, 1]`` when the artifact carries none).
    """
    design = getattr(design, "data", design)
    B2 = np.atleast_2d(np.asarray(design["B2"], dtype=float))
    T_u = np.asarray(design["coordinates"]["T_u"], dtype=float)
    u = T_u @ B2.T
    names = list(design["input_names"])
    out = {
        "u_per_v": {name: u[i].tolist() for i, name in enumerate(names)},
        "allocation_weights": list(design.get("allocation_weights") or [1.0] * len(names)),
    }
    if u.shape[1] == 1:
        norm = float(np.linalg.norm(u[:, 0]))
        out["fraction"] = {name: abs(float(u[i, 0])) / norm for i, name in enumerate(names)}
    return out

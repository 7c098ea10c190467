"""The design model as data, the augmented plant (62), and the design coordinates.

Physical coordinates (what the plants and sensors speak) are deviations from trim: ``x_phys = [x_r,
q_rad_s, vtas_mps, alpha_rad, theta_rad]``, ``y_phys = [x_r, q_rad_s, vtas_mps, theta_rad]``,
``u_phys = [elevator_rad, stabilizer_rad]``. The paper's Section 2 needs the last ``l`` states to
carry the dominant control action, scaled so that ``B2 B2ᵀ = I_l``. Here those are the ``l`` states
whose rows of ``B`` have the largest norm (for the B747: pitch rate, ``||B_q|| = 1.49`` against
``||B_V|| = 0.18``, ``||B_alpha|| = 0.09``), moved to the end and scaled by ``(B2 B2ᵀ)^(-1/2)``.
Outputs are not changed (``T_y = I``), so the paper's printed ``G`` and ``E`` (which act on the
unscaled ``y``) apply as printed.

Inputs are not changed either (``T_u = I``) unless the allocation is weighted: with
``W = diag(w_elevator, w_stabilizer) > 0`` the design inputs are ``ũ`` with ``u_phys = W^(1/2) ũ``
(``T_u = W^(1/2)``), the design ``B`` is ``B W^(1/2)``, and the channel choice and scaling above are
made on that weighted ``B``, so that the fixed allocation (6) ``B2 B2ᵀ = I`` holds for ``ũ``. The
allocation ``u_phys = T_u B2ᵀ v`` then sends a share ``w_i B_qi`` of the virtual control to surface
``i`` (for ``l = 1``): a small ``w_stabilizer`` keeps the slow stabilizer out of the fast loop.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim import PROJECT_ROOT
from cosim.design.linalg import numerical_rank
from cosim.infra.errors import DesignModelError
from cosim.infra.files import read_toml

DEFAULT_MODEL_PATH = PROJECT_ROOT / "aircraft" / "b747_ftc" / "design_model.toml"


@dataclass(frozen=True)
class DesignModel:
    """The design-model file, parsed and checked. Matrices are float numpy arrays, SI/radians."""

    source: str
    A_p: np.ndarray
    B_p: np.ndarray
    C_p: np.ndarray
    plant_state_names: tuple
    plant_input_names: tuple
    surface_inputs: tuple
    engine_input: str
    Kp: float
    Ki: float
    C_1: np.ndarray
    state_names: tuple
    output_names: tuple
    C_c: np.ndarray
    l: int
    A_delta: np.ndarray
    E: np.ndarray
    x0_obs: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    rho: float
    delta: float
    operating_point: dict
    printed: dict


def _get(data, source, dotted):
    node = data
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            raise DesignModelError(source, dotted, "missing")
        node = node[part]
    return node


def _matrix(data, source, key, shape=None):
    raw = _get(data, source, key)
    try:
        arr = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise DesignModelError(source, key, "must be a list of rows of numbers") from None
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.size == 0:
        raise DesignModelError(source, key, f"must be a non-empty matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DesignModelError(source, key, "contains a non-finite number")
    if shape is not None and arr.shape != shape:
        raise DesignModelError(
            source, key, f"shape {arr.shape[0]}x{arr.shape[1]}, expected {shape[0]}x{shape[1]}"
        )
    return arr


def _number(data, source, key, positive=False):
    raw = _get(data, source, key)
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not np.isfinite(raw):
        raise DesignModelError(source, key, f"must be a finite number, got {raw!r}")
    if positive and raw <= 0:
        raise DesignModelError(source, key, f"must be > 0, got {raw}")
    return float(raw)


def _names(data, source, key, length):
    raw = _get(data, source, key)
    if not isinstance(raw, list) or not all(isinstance(s, str) for s in raw) or len(raw) != length:
        raise DesignModelError(source, key, f"must be a list of {length} names")
    return tuple(raw)


def _spd(arr, source, key, semi=False):
    if arr.shape[0] != arr.shape[1]:
        raise DesignModelError(
            source, key, f"must be square, got shape {arr.shape[0]}x{arr.shape[1]}"
        )
    if not np.allclose(arr, arr.T, rtol=0, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise DesignModelError(source, key, "must be symmetric")
    low = np.linalg.eigvalsh(arr).min()
    if low < 0 or (low == 0 and not semi):
        raise DesignModelError(
            source,
            key,
            f"must be positive {'semi-' if semi else ''}definite (smallest eigenvalue {low:.3g})",
        )


def _validate_file(data, source):
    """Every table and key present, typed, matrices rectangular and finite (the typed schema of
    :mod:`cosim.config.design_models`); the dimensions' agreement is checked below."""
    from pydantic import ValidationError

    from cosim.config.design_models import DesignModelFile
    from cosim.config.schema import first_error

    try:
        DesignModelFile.model_validate(data)
    except ValidationError as exc:
        raise DesignModelError(source, *first_error(exc)) from None


def load_design_model(path=None):
    """Read and check a design-model TOML file.

    Parameters
    ----------
    path : path-like, optional
        Defaults to ``aircraft/b747_ftc/design_model.toml``.

    Raises
    ------
    DesignModelError
        Naming the file, the key and what is wrong (missing key, wrong shape, non-square or
        indefinite weight, bad number).
    """
    path = Path(path) if path is not None else DEFAULT_MODEL_PATH
    source = str(path)
    data = read_toml(path, DesignModelError, missing="file not found")
    _validate_file(data, source)

    A_p = _matrix(data, source, "plant.A_p")
    n_p = A_p.shape[0]
    if A_p.shape != (n_p, n_p):
        raise DesignModelError(
            source, "plant.A_p", f"must be square, got shape {A_p.shape[0]}x{A_p.shape[1]}"
        )
    B_p = _matrix(data, source, "plant.B_p")
    if B_p.shape[0] != n_p:
        raise DesignModelError(source, "plant.B_p", f"has {B_p.shape[0]} rows, A_p has {n_p}")
    C_p = _matrix(data, source, "plant.C_p")
    if C_p.shape[1] != n_p:
        raise DesignModelError(source, "plant.C_p", f"has {C_p.shape[1]} columns, A_p has {n_p}")
    input_names = _names(data, source, "plant.input_names", B_p.shape[1])
    surface_inputs = tuple(_get(data, source, "plant.surface_inputs"))
    engine_input = _get(data, source, "plant.engine_input")
    for key, names in (
        ("plant.surface_inputs", surface_inputs),
        ("plant.engine_input", (engine_input,)),
    ):
        if not names or any(name not in input_names for name in names):
            raise DesignModelError(source, key, f"must name inputs among {list(input_names)}")
    if len(surface_inputs) + 1 != len(input_names) or engine_input in surface_inputs:
        raise DesignModelError(
            source,
            "plant.surface_inputs",
            "surfaces plus the engine input must be all the inputs, once each",
        )

    n = n_p + 1
    m = len(surface_inputs)
    p = C_p.shape[0] + 1
    l = _get(data, source, "augmented.l")
    if isinstance(l, bool) or not isinstance(l, int) or not 1 <= l < m:
        raise DesignModelError(
            source, "augmented.l", f"must be an integer with 1 <= l < m = {m}, got {l!r}"
        )
    Q = _matrix(data, source, "lqr.Q")
    _spd(Q, source, "lqr.Q", semi=True)
    if Q.shape != (n, n):
        raise DesignModelError(
            source, "lqr.Q", f"shape {Q.shape[0]}x{Q.shape[1]}, expected {n}x{n} (augmented state)"
        )
    R = _matrix(data, source, "lqr.R")
    _spd(R, source, "lqr.R")
    if R.shape != (l, l):
        raise DesignModelError(
            source, "lqr.R", f"shape {R.shape[0]}x{R.shape[1]}, expected {l}x{l} (virtual control)"
        )

    printed = dict(data.get("printed", {}))
    if "F" in printed:
        printed["F"] = _matrix(data, source, "printed.F", (l, n)).tolist()

    model = DesignModel(
        source=source,
        A_p=A_p,
        B_p=B_p,
        C_p=C_p,
        plant_state_names=_names(data, source, "plant.state_names", n_p),
        plant_input_names=input_names,
        surface_inputs=surface_inputs,
        engine_input=engine_input,
        Kp=_number(data, source, "autothrottle.Kp"),
        Ki=_number(data, source, "autothrottle.Ki"),
        C_1=_matrix(data, source, "autothrottle.C_1", (1, n_p)),
        state_names=_names(data, source, "augmented.state_names", n),
        output_names=_names(data, source, "augmented.output_names", p),
        C_c=_matrix(data, source, "augmented.C_c", (l, n)),
        l=l,
        A_delta=_matrix(data, source, "damage.A_delta", (n, n)),
        E=_matrix(data, source, "observer.E", (m, p)),
        x0_obs=_matrix(data, source, "observer.x0_obs", (1, n))[0],
        Q=Q,
        R=R,
        rho=_number(data, source, "ism.rho", positive=True),
        delta=_number(data, source, "ism.delta", positive=True),
        operating_point=dict(_get(data, source, "operating_point")),
        printed=printed,
    )
    return model


@dataclass(frozen=True)
class AugmentedPlant:
    """The plant (62) with the PI autothrottle, in physical coordinates (deviations from trim).

    ``x = [x_r, x_p]``, ``u = surface deflections (rad)``, ``r_1`` = airspeed reference (m/s).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    B_r: np.ndarray
    C_c: np.ndarray


def augment(model):
    """Build (62): ``A = [[0, -C1], [Be Ki, Ap - Be Kp C1]]``, ``B = [0; Bs]``, ``B_r = [1; Be
    Kp]``,
    ``C = diag(1, C_p)``."""
    idx_s = [model.plant_input_names.index(name) for name in model.surface_inputs]
    idx_e = model.plant_input_names.index(model.engine_input)
    B_s = model.B_p[:, idx_s]
    B_e = model.B_p[:, [idx_e]]
    n_p = model.A_p.shape[0]
    A = np.block(
        [[np.zeros((1, 1)), -model.C_1], [B_e * model.Ki, model.A_p - model.Kp * B_e @ model.C_1]]
    )
    B = np.vstack([np.zeros((1, B_s.shape[1])), B_s])
    B_r = np.vstack([np.ones((1, 1)), model.Kp * B_e])
    C = np.zeros((model.C_p.shape[0] + 1, n_p + 1))
    C[0, 0] = 1.0
    C[1:, 1:] = model.C_p
    return AugmentedPlant(A=A, B=B, C=C, B_r=B_r, C_c=model.C_c.copy())


@dataclass(frozen=True)
class DesignCoordinates:
    """``x_design = T_x @ x_phys``, ``y_design = T_y @ y_phys``, ``u_phys = T_u @ u_design``."""

    T_x: np.ndarray
    T_y: np.ndarray
    T_u: np.ndarray
    channel_states: tuple  # physical names of the l channel states
    order: tuple  # physical state index of each design state
    state_names: tuple
    output_names: tuple


def _inv_sqrt_spd(M):
    w, V = np.linalg.eigh(M)
    return V @ np.diag(1.0 / np.sqrt(w)) @ V.T


def design_coordinates(model, plant, allocation_weights=None):
    """The state permutation and scaling that make ``B2 B2ᵀ = I_l`` with ``B2`` the last ``l`` rows.

    The ``l`` channel states are the ones whose rows of ``B`` have the largest norm: the paper
    assumes ``||B1|| << ||B2||`` (Section 2, after (4)), i.e. the control acts predominantly there.

    Parameters
    ----------
    model : DesignModel
    plant : AugmentedPlant
    allocation_weights : sequence of float, optional
        ``[w_i]`` per surface input (``model.surface_inputs`` order), each > 0 (checked by the
        caller, :func:`cosim.design.weights.normalise_allocation_weights`): ``u_phys = W^(1/2) ũ``,
        and the coordinates are chosen on the weighted ``B W^(1/2)``. None is ``W = I`` (the paper's
        case).
    """
    source = model.source
    n, l = plant.A.shape[0], model.l
    m = plant.B.shape[1]
    # Elementwise, so that W = I multiplies by 1.0 (exact: the unweighted coordinates bit for bit).
    w_sqrt = (
        np.ones(m)
        if allocation_weights is None
        else np.sqrt(np.asarray(allocation_weights, dtype=float))
    )
    B_w = plant.B * w_sqrt[None, :]
    row_norms = np.linalg.norm(B_w, axis=1)
    channel = [int(i) for i in np.argsort(-row_norms, kind="stable")[:l]]
    channel.sort()
    others = [i for i in range(n) if i not in channel]
    order = others + channel
    P = np.eye(n)[order]
    B2_raw = (P @ B_w)[n - l :]
    gram = B2_raw @ B2_raw.T
    if numerical_rank(B2_raw) < l:
        raise DesignModelError(
            source,
            "plant.B_p",
            f"the {l} dominant rows of B have rank < l; B2 B2ᵀ = I is impossible",
        )
    S = np.eye(n)
    S[n - l :, n - l :] = _inv_sqrt_spd(gram)
    T_x = S @ P
    names = list(model.state_names)
    design_names = [names[i] for i in others]
    if l == 1:
        design_names.append(f"{names[channel[0]]}_scaled")
    else:
        design_names += [f"{names[i]}_scaled" for i in channel]
    p = plant.C.shape[0]
    return DesignCoordinates(
        T_x=T_x,
        T_y=np.eye(p),
        T_u=np.diag(w_sqrt),
        channel_states=tuple(names[i] for i in channel),
        order=tuple(order),
        state_names=tuple(design_names),
        output_names=tuple(model.output_names),
    )


@dataclass(frozen=True)
class DesignPlant:
    """The augmented plant in design coordinates, with the partition (4) and ``B_v`` of (8)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    B_r: np.ndarray
    C_c: np.ndarray
    A_delta: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    B_v: np.ndarray
    l: int


def to_design(plant, coords, A_delta_phys, l):
    """Express the physical augmented plant in design coordinates and form ``B_v = [B1 B2ᵀ;
    I_l]``."""
    T_x, T_y, T_u = coords.T_x, coords.T_y, coords.T_u
    Ti = np.linalg.inv(T_x)
    A = T_x @ plant.A @ Ti
    B = T_x @ plant.B @ T_u
    C = T_y @ plant.C @ Ti
    n = A.shape[0]
    B1, B2 = B[: n - l], B[n - l :]
    B_v = np.vstack([B1 @ B2.T, np.eye(l)])
    return DesignPlant(
        A=A,
        B=B,
        C=C,
        B_r=T_x @ plant.B_r,
        C_c=plant.C_c @ Ti,
        A_delta=T_x @ A_delta_phys @ Ti,
        B1=B1,
        B2=B2,
        B_v=B_v,
        l=l,
    )


def printed_F_readings(model, coords):
    """The printed F under each coordinate reading, mapped to design coordinates (``v = -F x``).

    Readings: the vector acts on (a) the physical state ``[x_r, q, V, alpha, theta]`` with ``q``
    in rad/s, (b) the same order with ``q`` scaled by ``1/||B_q||``, (c) the design order
    ``[x_r, V, alpha, theta, q_scaled]``; each with the printed sign and the opposite sign.
    """
    F = np.atleast_2d(np.array(model.printed["F"], dtype=float))
    perm = np.eye(len(coords.order))[list(coords.order)]  # x_design_unscaled = perm @ x_phys
    readings = {
        "a: physical [x_r,q,V,alpha,theta], q in rad/s": F @ np.linalg.inv(coords.T_x),
        "b: physical order, q scaled by 1/||B_q||": F @ perm.T,
        "c: design order [x_r,V,alpha,theta,q_scaled]": F,
    }
    out = {}
    for name, Fd in readings.items():
        out[name + ", v = -F x"] = Fd
        out[name + ", v = +F x"] = -Fd
    return out


PAPER_F_READING = "a: physical [x_r,q,V,alpha,theta], q in rad/s, v = -F x"

"""Were the flown faults inside the set the design covers?

The seed paper models actuator faults by an effectiveness matrix K = diag(k_1..k_m), k_i = 0 healthy
and k_i = 1 total failure (paper, eq. (1)), and Proposition 2 guarantees the sliding motion for
faults in D = {K : lambda_max(B2 K B2^T) < lambda_0 < 1}. Closed-loop stability under airframe
damage rests on the small-gain condition gamma_2 * gamma_a < 1 (eq. (34)), with gamma_a computed for
the paper's 10 % aerodynamic change A^delta (Section 4). This module maps a scenario's faults onto K
and evaluates both.
"""

import numpy as np

#: Input order of the design's B and B2 (contract: u_phys = [elevator_rad, stabilizer_rad]).
SURFACE_INDEX = {"elevator": 0, "stabilizer": 1}

#: The airframe damage the design's gamma_a was computed for: the paper's 10 % change (Section 4,
# A^delta).
DESIGN_DAMAGE_FRACTION = 0.10


def _get(obj, key, default=None):
    return obj.get(key, default) if isinstance(obj, dict) else getattr(obj, key, default)


def fault_k(fault):
    """The paper's k (0 healthy, 1 failed) for one fault spec, and a note on how it was mapped."""
    kind = _get(fault, "kind")
    if kind == "loss_of_effectiveness":
        effectiveness = float(_get(fault, "effectiveness"))
        return (
            1.0 - effectiveness,
            f"effectiveness {effectiveness:g} -> k = {1.0 - effectiveness:.3g}",
        )
    if kind in ("jam", "runaway", "hardover"):
        return 1.0, (
            f"{kind}: the surface no longer follows its command -> k = 1; its stuck or moving "
            "offset is an additive disturbance outside the paper's multiplicative model"
        )
    return None, f"{kind}: not an actuator effectiveness fault"


def fault_coverage(design, faults):
    """Evaluate the flown faults against the design's fault set and small-gain margin.

    Parameters
    ----------
    design : dict
        Design artifact (``B2``, ``adaptive.lambda_0``, ``gamma_a``, ``gamma_2``,
        ``small_gain_product``).
    faults : sequence
        Fault specs (``FaultSpec`` or dicts with ``kind``, ``surface``, ``effectiveness``,
        ``damage_fraction``). All are taken as acting together (the worst case of the run).

    Returns
    -------
    dict
        ``k`` per surface, ``lambda_max`` of B2 K B2^T, ``lambda_0``, ``inside_D`` (None when the
        design gives no lambda_0), robustness figures, ``damage`` check and ``notes``.
    """
    b2 = np.atleast_2d(np.asarray(design["B2"], dtype=float))
    k = np.zeros(b2.shape[1])
    notes, damage = [], None
    for fault in faults:
        kind = _get(fault, "kind")
        if kind == "airframe_damage":
            fraction = float(_get(fault, "damage_fraction"))
            damage = {
                "flown_fraction": fraction,
                "design_fraction": DESIGN_DAMAGE_FRACTION,
                "inside": fraction <= DESIGN_DAMAGE_FRACTION + 1e-12,
            }
            continue
        value, note = fault_k(fault)
        notes.append(f"{_get(fault, 'surface')}: {note}")
        if value is not None:
            index = SURFACE_INDEX[_get(fault, "surface")]
            k[index] = max(k[index], value)
    lam_max = float(np.max(np.linalg.eigvalsh(b2 @ np.diag(k) @ b2.T)))
    lambda_0 = _get(design.get("adaptive") or {}, "lambda_0")
    gamma_a, gamma_2 = design.get("gamma_a"), design.get("gamma_2")
    product = design.get("small_gain_product")
    if product is None and gamma_a is not None and gamma_2 is not None:
        product = float(gamma_a) * float(gamma_2)
    return {
        "k": {surface: float(k[i]) for surface, i in SURFACE_INDEX.items() if i < k.size},
        "lambda_max": lam_max,
        "lambda_0": None if lambda_0 is None else float(lambda_0),
        "inside_D": None if lambda_0 is None else bool(lam_max < float(lambda_0) < 1.0),
        "gamma_a": None if gamma_a is None else float(gamma_a),
        "gamma_2": None if gamma_2 is None else float(gamma_2),
        "small_gain_product": None if product is None else float(product),
        "small_gain_ok": None if product is None else bool(float(product) < 1.0),
        "damage": damage,
        "notes": notes,
    }


def find_design(manifest):
    """The design artifact dict inside a run manifest (the first nested dict holding
    ``gamma_a``)."""
    if isinstance(manifest, dict):
        if "gamma_a" in manifest and "B2" in manifest:
            return manifest
        for value in manifest.values():
            found = find_design(value)
            if found is not None:
                return found
    elif isinstance(manifest, list):
        for value in manifest:
            found = find_design(value)
            if found is not None:
                return found
    return None

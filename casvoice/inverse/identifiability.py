"""What the data of a glottis fit determine, from its residual at the optimum
(:mod:`.glottis_residual`, whose rows it reads by name).

The singular values of the data rows' Jacobian in the log-values x, with the alignment s
profiled out, and their right singular vectors; the Laplace approximation of the posterior,
C = (J_dᵀJ_d + J_pᵀJ_p)⁻¹ (J_d the data rows, J_p the prior's), with each data term's noise
the larger of its tolerance and its misfit at the optimum (a misfit larger than the
tolerance widens the intervals instead of being taken for information; the shape and the
spectrum are blocks, one observation each), and 95 % intervals value · exp(±1.96 √C_ii). A
quantity is ``determined`` when its posterior standard deviation is below a third of the
prior's; otherwise the prior (the start) sets it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..layout import Layout


@dataclass
class Identifiability:
    """What the data determine (module text).

    singular_values : of the data Jacobian in the log-values (shift profiled out), descending,
        relative to the largest; directions : their right singular vectors, by name (rows in
        the same order); std_log : posterior standard deviation of ln(value);
        prior_std_log : the prior's; interval : {name: [lo, hi]} 95 % (SI units);
        determined : {name: bool}; noise_scale : {term: the factor its tolerance was
        widened by, ≥ 1} (module text)
    """

    singular_values: list
    directions: list
    std_log: dict
    prior_std_log: float
    interval: dict
    determined: dict
    noise_scale: dict

    def to_dict(self) -> dict:
        return {
            "singular_values": self.singular_values,
            "directions": self.directions,
            "std_log": self.std_log,
            "prior_std_log": self.prior_std_log,
            "interval_95": self.interval,
            "determined": self.determined,
            "noise_scale": self.noise_scale,
        }


def identifiability(rows: Layout, r, J, values: dict, prior_factor: float) -> Identifiability:
    """The :class:`Identifiability` of the residual ``r`` and its Jacobian ``J`` (columns:
    the free log-values, then the alignment) at the optimum, whose rows are laid out as
    ``rows`` (:func:`~.glottis_residual.residual_layout`: the data terms, then ``prior``).

    values : {name: value (SI)} of the free quantities there, in the columns' order;
    prior_factor : the prior's width, a factor at one standard deviation.
    """
    free = list(values)
    n, md = len(free), rows["prior"].start
    Jd, rd = J[:md], r[:md]
    Jx, Js = Jd[:, :n], Jd[:, n:]
    Jx_p = Jx - Js @ np.linalg.lstsq(Js, Jx, rcond=None)[0]  # the shift profiled out
    _, sv, Vt = np.linalg.svd(Jx_p, full_matrices=False)
    rel = (sv / sv[0]).tolist() if sv[0] > 0 else sv.tolist()
    # each data term's noise: the larger of its tolerance and its misfit (module text)
    noise, scale = {}, np.empty(md)
    for term in rows.names[: rows.names.index("prior")]:
        pos = rows[term]
        if isinstance(pos, slice):  # a block, one observation
            noise[term] = max(float(np.sqrt(rd[pos] @ rd[pos])), 1.0)
            scale[pos] = noise[term]
        else:
            scale[pos] = max(abs(rd[pos]), 1.0)
            noise[term] = float(scale[pos])
    Jd = Jd / scale[:, None]
    Jp = J[md:]
    C = np.linalg.pinv(Jd.T @ Jd + Jp.T @ Jp)
    std = np.sqrt(np.maximum(np.diag(C)[:n], 0.0))
    prior = math.log(prior_factor)
    return Identifiability(
        singular_values=rel,
        directions=[{f: float(v[i]) for i, f in enumerate(free)} for v in Vt],
        std_log={f: float(std[i]) for i, f in enumerate(free)},
        prior_std_log=prior,
        interval={f: [values[f] * math.exp(-1.96 * std[i]), values[f] * math.exp(1.96 * std[i])]
                  for i, f in enumerate(free)},
        determined={f: bool(std[i] < prior / 3) for i, f in enumerate(free)},
        noise_scale=noise,
    )

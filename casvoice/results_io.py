"""A simulation on disk: the ``.npz`` layout written by ``casvoice simulate --out``.

:func:`save_npz` writes a :class:`casvoice.engines.Simulation` (or a
:class:`casvoice.engines.coupled.CoupledSimulation`) as one compressed NumPy archive;
:func:`load_npz` reads it back as a plain ``dict``. Fields (SI units; ``n`` samples, the
initial time first; ``k`` located mode switches):

=================  ===========  ==========================================================
field              shape        meaning
=================  ===========  ==========================================================
``t``              (n,)         time (s)
``x``              (n, 9)       the glottis state, in ``state_names`` order: fold
                                displacements w11, w12, w21, w22 (m), their velocities
                                dw11 … dw22 (m/s) and the glottal flow velocity v_o (m/s)
``mode``           (n,)         1 glottis open, 0 closed
``state_names``    (9,)         names of the columns of ``x`` (str)
``switch_times``   (k,)         located mode switches (s)
``switch_to_open`` (k,)         True where the switch opens the glottis (bool)
``parameter_names`` (P,)        :class:`casvoice.parameters.GlottisParameters` field names
``parameters``     (P,)         their values, same order (SI units, see ``casvoice presets
                                --show NAME``); for a coupled run the lumped flow constants
                                taken from the tract geometry
``dt``             ()           time step (s)
``every``          ()           the samples are every ``every``-th step (1: all of them);
                                ``switch_times`` are complete either way
``scheme``         ()           engine: ``"thesis"`` or ``"accurate"`` (str)
=================  ===========  ==========================================================

Coupled runs (glottis + vocal tract) add, each of shape (n,):

==============  ==========================================================================
``p_c``         supraglottal pressure μ_1 (Pa)
``p_mouth``     mouth pressure μ_{N+1} (Pa)
``v_mouth``     mouth particle velocity (m/s)
==============  ==========================================================================

The glottal volume flow is ``A_o * x[:, 8]`` (m³/s), with ``A_o`` from ``parameters``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .parameters import STATE_NAMES, GlottisParameters

#: The fields every archive has, in the order of the table above.
FIELDS = (
    "t",
    "x",
    "mode",
    "state_names",
    "switch_times",
    "switch_to_open",
    "parameter_names",
    "parameters",
    "dt",
    "every",
    "scheme",
)
#: The fields a coupled run adds.
COUPLED_FIELDS = ("p_c", "p_mouth", "v_mouth")


def save_npz(sim, path) -> Path:
    """Write ``sim`` to ``path`` (a ``.npz`` file; the name is used as given) atomically:
    a temporary file beside it is renamed into place, so nothing half-written is left."""
    path = Path(path)
    data = {
        "t": sim.t,
        "x": sim.x,
        "mode": sim.mode,
        "state_names": np.array(STATE_NAMES),
        "switch_times": sim.switch_times,
        "switch_to_open": sim.switch_to_open,
        "parameter_names": np.array(GlottisParameters.names()),
        "parameters": sim.params.vector(),
        "dt": sim.dt,
        "every": getattr(sim, "every", 1),
        "scheme": sim.scheme,
    }
    if getattr(sim, "p_mouth", None) is not None:
        data.update(p_c=sim.p_c, p_mouth=sim.p_mouth, v_mouth=sim.v_mouth)
    def write(tmp):
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **data)

    return atomic_write(path, write)


def load_npz(path) -> dict:
    """Read an archive written by :func:`save_npz`: arrays as NumPy arrays, ``dt`` a float,
    ``scheme`` a str, ``state_names`` and ``parameter_names`` tuples of str."""
    with np.load(path, allow_pickle=False) as f:
        out = {k: f[k] for k in f.files}
    if "dt" in out:
        out["dt"] = float(out["dt"])
    out["every"] = int(out["every"]) if "every" in out else 1  # archives before `every`
    if "scheme" in out:
        out["scheme"] = str(out["scheme"])
    for k in ("state_names", "parameter_names"):
        if k in out:
            out[k] = tuple(str(s) for s in out[k])
    return out

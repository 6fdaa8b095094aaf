"""The one registry of named presets: the glottis alone and the glottis coupled to a tract.

``get_preset(name)`` returns a :class:`~casvoice.parameters.Preset` (glottis alone:
parameters and initial state) or a :class:`~casvoice.coupled_model.CoupledModel` (glottis + tract).
Both have ``name``, ``description``, ``parameters`` and ``initial_state``, so
:func:`casvoice.simulate` takes either, or the name. The coupled presets load their tract
geometry, so they are built on first use (the command line starts faster without).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

from .errors import ParameterError
from .parameters import GLOTTIS_PRESETS


def _coupled():
    from .coupled_model import coupled_presets

    return coupled_presets()


class _Registry(Mapping):
    """Name → preset, the coupled ones built when first looked up."""

    def __init__(self):
        self._built: dict = dict(GLOTTIS_PRESETS)
        self._lazy = ("feedforward", "feedback")

    def _build(self) -> None:
        if any(n not in self._built for n in self._lazy):
            self._built.update(_coupled())

    def __getitem__(self, name: str):
        if name in self._lazy:
            self._build()
        return self._built[name]

    def __iter__(self) -> Iterator[str]:
        yield from GLOTTIS_PRESETS
        yield from self._lazy

    def __len__(self) -> int:
        return len(GLOTTIS_PRESETS) + len(self._lazy)

    def coupled(self, name: str) -> bool:
        """True for a preset of the coupled model (glottis + tract)."""
        return name in self._lazy


#: Every preset by name; iterating does not build the coupled ones.
PRESETS = _Registry()


def get_preset(name: str):
    """The preset called ``name`` (a glottis :class:`~casvoice.parameters.Preset` or a
    :class:`~casvoice.coupled_model.CoupledModel`), with the list of names in the error."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ParameterError(f"unknown preset {name!r}; available: {', '.join(PRESETS)}")
    return PRESETS[name]


def is_coupled(name: str) -> bool:
    """True if the preset ``name`` couples the glottis to a vocal tract."""
    return PRESETS.coupled(name)

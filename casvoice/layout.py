"""Named layouts of packed vectors: which entries of a state, output or input vector mean what.

The compiled functions take and return flat vectors (CasADi's fastest interface). A
:class:`Layout` names their entries once, so that every caller reads ``z[Z["mode"]]`` or
``Y[Y_LAYOUT["p_c"]]`` instead of ``z[20]`` or ``Y[13]``, and a scheme that carries more
numbers changes its layout, not its callers (do-mpc's named ``casadi.Function`` slots play
the same role).

An entry is a scalar (indexed by an ``int``) or a block (indexed by a ``slice``); a block may
name its own entries, which are then scalars of the layout too::

    Z = Layout(("x", STATE_NAMES), "t", "mode")
    Z["x"]    -> slice(0, 9)
    Z["v_o"]  -> 8
    Z["mode"] -> 10
"""

from __future__ import annotations

import numpy as np


class Layout:
    """Names → positions of a packed vector.

    Each entry is ``"name"`` (a scalar), ``("name", size)`` (an unnamed block of ``size``)
    or ``("name", ("a", "b", …))`` (a block whose entries are named scalars as well).
    """

    def __init__(self, *entries):
        self._pos: dict[str, int | slice] = {}
        self._order: list[str] = []
        k = 0
        for e in entries:
            if isinstance(e, str):
                self._add(e, k)
                k += 1
                continue
            name, inner = e
            size = inner if isinstance(inner, int) else len(inner)
            self._add(name, slice(k, k + size))
            if not isinstance(inner, int):
                for i, sub in enumerate(inner):
                    self._add(sub, k + i, top=False)
            k += size
        self.size = k

    def _add(self, name: str, pos, top: bool = True) -> None:
        if name in self._pos:
            raise ValueError(f"layout entry {name!r} is defined twice")
        self._pos[name] = pos
        if top:
            self._order.append(name)

    def __getitem__(self, name: str) -> int | slice:
        try:
            return self._pos[name]
        except KeyError:
            raise KeyError(f"no entry {name!r} in this layout; it has {self._order}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._pos

    def __len__(self) -> int:
        return self.size

    @property
    def names(self) -> tuple[str, ...]:
        """The top-level entries in order."""
        return tuple(self._order)

    def size_of(self, name: str) -> int:
        pos = self[name]
        return 1 if isinstance(pos, int) else pos.stop - pos.start

    def then(self, *entries) -> Layout:
        """This layout followed by more entries (a longer vector that starts with this one)."""
        return Layout(*self._entries(), *entries)

    def _entries(self) -> list:
        out = []
        for name in self._order:
            pos = self._pos[name]
            if isinstance(pos, int):
                out.append(name)
                continue
            inner = [n for n, p in self._pos.items() if isinstance(p, int)
                     and n not in self._order and pos.start <= p < pos.stop]
            out.append((name, tuple(inner) if len(inner) == pos.stop - pos.start
                        else pos.stop - pos.start))
        return out

    def pack(self, **values) -> np.ndarray:
        """A float vector with every top-level entry given by name (blocks as sequences)."""
        missing = set(self._order) - set(values)
        unknown = set(values) - set(self._order)
        if missing or unknown:
            raise ValueError(f"pack needs exactly {self._order}; missing {sorted(missing)}, "
                             f"unknown {sorted(unknown)}")
        out = np.empty(self.size)
        for name, v in values.items():
            pos = self._pos[name]
            if isinstance(pos, int):
                out[pos] = float(v)
            else:
                v = np.asarray(v, dtype=float).ravel()
                if v.shape[0] != pos.stop - pos.start:
                    raise ValueError(f"entry {name!r} needs {pos.stop - pos.start} numbers, "
                                     f"got {v.shape[0]}")
                out[pos] = v
        return out

    def unpack(self, vec) -> dict:
        """The top-level entries of ``vec`` by name (views for NumPy arrays)."""
        return {name: vec[self._pos[name]] for name in self._order}

    def __repr__(self) -> str:
        parts = [n if isinstance(self._pos[n], int) else f"{n}[{self.size_of(n)}]"
                 for n in self._order]
        return f"Layout({', '.join(parts)}; size {self.size})"


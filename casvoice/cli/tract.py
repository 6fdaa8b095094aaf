"""``casvoice formants`` and ``casvoice geometry``: the vocal tract from the command line.

JSON contract (``--json``):

* ``formants`` → ``{"geometry": str, "mouth": "dirichlet"|"resistive", "curved": bool,
  "elements": int, "formants_hz": [float, ...]}`` plus ``"bandwidths_hz": [float, ...]``
  (−3 dB, Hz) for the resistive mouth.
* ``geometry`` → ``{"name": str, "length": m, "A_o": m², "A_m": m², "C_iner": kg/m⁴,
  "C_VT": kg/(m² s), "max_eta": float, "max_eta_s": m}`` plus ``"plot": path`` with ``--plot``.
"""

from __future__ import annotations

from ..errors import ParameterError
from ._common import PLOT_SUFFIXES, Outputs, emit, save_figure


def _add_geometry_args(p):
    p.add_argument(
        "--geometry",
        default="oe",
        metavar="NAME|FILE.csv|vtl:SHAPE",
        help="oe (default, bundled [ø]-like tract), uniform, expansion, a CSV "
        "table, or vtl:SHAPE (VocalTractLab, extra [vtl])",
    )
    p.add_argument(
        "--length",
        type=float,
        default=None,
        help="tube length in m (uniform: default 0.17; expansion: default 0.3)",
    )
    p.add_argument(
        "--area",
        type=float,
        default=None,
        help="area in m^2 (uniform: default 3e-4; expansion: mouth area)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "formants",
        help="Webster resonances (formants) of a vocal tract",
        description="Formants of the Webster FEM (the thesis' Chapter 3, Table 3.1).",
    )
    _add_geometry_args(p)
    p.add_argument("--uncurved", action="store_true", help="ignore the curvature (Σ ≡ 1)")
    p.add_argument(
        "--mouth",
        choices=("dirichlet", "resistive"),
        default="dirichlet",
        help="mouth condition: pressure release (default) or resistance θ",
    )
    p.add_argument("--theta", type=float, default=0.06, help="normalized mouth resistance")
    p.add_argument("--elements", type=int, default=100, help="FEM elements N (default 100)")
    p.add_argument("--count", type=int, default=4, help="number of formants (default 4)")
    p.set_defaults(handler=_formants)

    p = subparsers.add_parser(
        "geometry",
        help="vocal-tract geometry and lumped constants",
        description="Length, A_o, A_m, C_iner, C_VT and max η of a tract; optionally plot it.",
    )
    _add_geometry_args(p)
    p.add_argument(
        "--plot",
        metavar="FILE.png",
        default=None,
        help="save area, hydraulic radius, curvature ratio and centerline (.png, .pdf, .svg)",
    )
    p.set_defaults(handler=_geometry)


def _load(args):
    from ..tract.geometry import load

    return load(args.geometry, length=args.length, area=args.area)


def _formants(args) -> int:
    from ..tract.resonances import resonances

    if args.elements < 2:
        raise ParameterError(f"--elements must be >= 2, got {args.elements}")
    if args.count < 1 or args.count > args.elements - 1:
        raise ParameterError(f"--count must be between 1 and {args.elements - 1}, got {args.count}")
    if not args.theta > 0:
        raise ParameterError(f"--theta must be positive, got {args.theta}")
    g = _load(args)
    r = resonances(
        g, args.elements, args.count, args.mouth, curved=not args.uncurved, theta=args.theta
    )
    result = {
        "geometry": g.name,
        "mouth": args.mouth,
        "curved": not args.uncurved,
        "elements": args.elements,
        "formants_hz": [float(f) for f in r.frequencies_hz],
    }
    lines = [
        f"{g.name}: L = {g.length * 100:.2f} cm, {args.mouth} mouth, "
        f"{'uncurved' if args.uncurved else 'curved'}, N = {args.elements}"
    ]
    if r.bandwidths_hz is not None:
        result["bandwidths_hz"] = [float(b) for b in r.bandwidths_hz]
        lines += [
            f"F{i + 1} = {f:8.1f} Hz   B = {b:6.1f} Hz"
            for i, (f, b) in enumerate(zip(r.frequencies_hz, r.bandwidths_hz, strict=True))
        ]
    else:
        lines += [f"F{i + 1} = {f:8.1f} Hz" for i, f in enumerate(r.frequencies_hz)]
    emit(result, args.json, "\n".join(lines))
    return 0


def _geometry(args) -> int:
    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    g = _load(args)
    result = g.summary()
    if args.plot:
        from ..tract.tract_plots import plot_geometry

        with outputs:
            fig = plot_geometry(g)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp, dpi=120))
        result["plot"] = args.plot
    text = "\n".join(
        [
            f"name:    {result['name']}",
            f"length:  {result['length']:.4f} m",
            f"A_o:     {result['A_o']:.4e} m^2",
            f"A_m:     {result['A_m']:.4e} m^2",
            f"C_iner:  {result['C_iner']:.4e} kg/m^4",
            f"C_VT:    {result['C_VT']:.4e} kg/(m^2 s)",
            f"max eta: {result['max_eta']:.4f} (at s = {result['max_eta_s']:.4f} m)",
        ]
        + ([f"plot:    {args.plot}"] if args.plot else [])
    )
    emit(result, args.json, text)
    return 0

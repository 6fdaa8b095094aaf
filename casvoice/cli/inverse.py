"""``casvoice stiffness`` (inverse problem (2.23)) and ``casvoice modes`` (Fig. 2.3)."""

from __future__ import annotations

from ..presets import get_preset
from ._common import PLOT_SUFFIXES, Outputs, emit, save_figure


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "stiffness",
        help="spring constants k1, k2 (N/m) from two target natural frequencies (2.23)",
        description="Solve r(2πi f1) = r(2πi f2) = 0 for (k1, k2); exit status 2 with the "
        "admissible range of l/L and f2/f1 when no real solution exists.",
    )
    p.add_argument("--f1", type=float, required=True, metavar="HZ", help="lower target (Hz)")
    p.add_argument("--f2", type=float, required=True, metavar="HZ", help="upper target (Hz)")
    p.add_argument(
        "--l",
        type=float,
        default=0.35,
        metavar="FRACTION_OF_L",
        dest="l_ratio",
        help="spring offset l as a fraction of L (default 0.35)",
    )
    p.add_argument("--preset", default="glottis", help="masses from this preset (default glottis)")
    p.add_argument("--fold", type=int, default=1, choices=(1, 2), help="fold whose masses to use")
    p.add_argument(
        "--branch",
        default="thesis",
        choices=("thesis", "other"),
        help="which real branch to report as k1, k2 (default thesis: smaller k1)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_stiffness)

    p = subparsers.add_parser(
        "modes",
        help="in-vacuo eigenfrequencies (Hz) and mode shapes of each fold (Fig. 2.3)",
    )
    p.add_argument("--preset", default="glottis", help="parameter preset (default glottis)")
    p.add_argument(
        "--plot", metavar="FILE.png", help="write the mode figure to this file (.png, .pdf, .svg)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(handler=_modes)


def _stiffness(args) -> int:
    from ..inverse.stiffness import invert_stiffness

    params = get_preset(args.preset).parameters
    r = invert_stiffness(args.f1, args.f2, args.l_ratio, params, args.fold, args.branch)
    result = {
        "k1": r.k1,
        "k2": r.k2,
        "f1_hz": r.f1_hz,
        "f2_hz": r.f2_hz,
        "branch": r.branch,
        "branches": {k: {"k1": v[0], "k2": v[1]} for k, v in r.branches.items()},
        "l_ratio": r.l_ratio,
        "fold": r.fold,
        "residual": r.residual,
        "admissible_l_ratio": list(r.ranges.l_ratio_range),
        "min_frequency_ratio": r.ranges.min_ratio,
    }
    lo, hi = r.ranges.l_ratio_range
    text = "\n".join(
        [
            f"k1 = {r.k1:.6g} N/m, k2 = {r.k2:.6g} N/m  ({r.branch} branch, fold {r.fold}, "
            f"l = {r.l_ratio:g} L)",
            f"natural frequencies: {r.f1_hz:.9g} Hz, {r.f2_hz:.9g} Hz",
            *(f"  branch {k}: k1 = {v[0]:.6g}, k2 = {v[1]:.6g} N/m" for k, v in r.branches.items()),
            f"admissible l/L for f2/f1 = {r.ranges.ratio:.6g}: [{lo:.6g}, {hi:.6g}]",
        ]
    )
    emit(result, args.json, text)
    return 0


def _modes(args) -> int:
    from ..analysis.modes import all_fold_modes

    outputs = Outputs()
    outputs.add(args.plot, "--plot", PLOT_SUFFIXES)
    preset = get_preset(args.preset)
    modes = all_fold_modes(preset.parameters)
    result = {
        "preset": preset.name,
        "frequencies_hz": {k: m.frequencies_hz.tolist() for k, m in modes.items()},
        "mode_shapes": {k: m.shapes.T.tolist() for k, m in modes.items()},
        "nodes_x_m": {k: [m.node(n) for n in range(2)] for k, m in modes.items()},
    }
    if args.plot:
        from ..analysis.mode_plots import plot_fold_modes

        with outputs:
            fig = plot_fold_modes(preset.parameters)
            outputs.write(args.plot, lambda tmp: save_figure(fig, tmp, dpi=150))
        result["plot"] = args.plot
    lines = [f"preset {preset.name}: in-vacuo fold modes (shapes as [w_j1 at x=L, w_j2 at x=0])"]
    for k, m in modes.items():
        for n in range(2):
            w1, w2 = m.shapes[:, n]
            lines.append(
                f"  {k} mode {n + 1}: {m.frequencies_hz[n]:.4f} Hz, shape [{w1:+.4f}, {w2:+.4f}]"
            )
    if args.plot:
        lines.append(f"figure written to {args.plot}")
    emit(result, args.json, "\n".join(lines))
    return 0

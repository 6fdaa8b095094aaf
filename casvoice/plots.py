"""One function per figure of the thesis (spec §9); each returns a matplotlib Figure.

Uses the non-interactive Agg backend unless one is already chosen, so the CLI and the
tests run headless.
"""

from __future__ import annotations

import matplotlib

if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
    try:
        matplotlib.use("Agg", force=False)
    except Exception:  # pragma: no cover - a GUI backend is already active
        pass

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .analysis.iaif import flow_agreement, simulation_iaif  # noqa: E402
from .analysis.metrics import pulse_metrics  # noqa: E402
from .analysis.pulses import fant_fit as fit_fant  # noqa: E402
from .analysis.spectra import spectrum  # noqa: E402
from .parameters import parameter_label  # noqa: E402,F401  (re-exported: plots.parameter_label)
from .tract.resonances import resistive  # noqa: E402


def _window(sim, span: float | None):
    if span is None:
        return np.ones_like(sim.t, dtype=bool)
    return sim.t >= sim.t[-1] - span


def glottis_positions(sim, span: float | None = 0.05):
    """Fig. 2.4: narrow-end positions w11, w21, wide-end positions w12, w22 and the glottal area."""
    w = _window(sim, span)
    t = sim.t[w] * 1e3
    fig, ax = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True, constrained_layout=True)
    ax[0].plot(t, sim.state("w11")[w] * 1e3, label="$w_{11}$ (lower fold)")
    ax[0].plot(t, sim.state("w21")[w] * 1e3, label="$w_{21}$ (upper fold)")
    ax[0].set_ylabel("narrow end (mm)")
    ax[1].plot(t, sim.state("w12")[w] * 1e3, label="$w_{12}$")
    ax[1].plot(t, sim.state("w22")[w] * 1e3, label="$w_{22}$")
    ax[1].set_ylabel("wide end (mm)")
    ax[2].plot(t, sim.glottal_area[w] * 1e6, color="k")
    ax[2].set_ylabel("glottal area (mm²)")
    ax[2].set_xlabel("time (ms)")
    for a in ax[:2]:
        a.legend(loc="best", fontsize=8)
    m = pulse_metrics(sim)
    fig.suptitle(
        f"{sim.scheme} scheme, dt = {sim.dt:g} s: F0 = {m.f0_hz:.1f} Hz, OQ = {m.open_quotient:.2f}, "
        f"mean flow = {m.mean_flow_lps:.3f} L/s"
    )
    return fig


def one_pulse(sim):
    """Fig. 2.5: one pulse of glottal flow and area (the last whole period)."""
    opens = sim.switch_times[sim.switch_to_open]
    fig, ax = plt.subplots(figsize=(6, 3.5), constrained_layout=True)
    if len(opens) >= 2:
        a, b = opens[-2], opens[-1]
    else:
        a, b = sim.t[0], sim.t[-1]
    w = (sim.t >= a) & (sim.t <= b)
    t = (sim.t[w] - a) * 1e3
    ax.plot(t, sim.flow[w] * 1e3, label="flow $A_o v_o$ (L/s)")
    ax2 = ax.twinx()
    ax2.plot(t, sim.glottal_area[w] * 1e6, "--", color="C1", label="area (mm²)")
    ax.set_xlabel("time from opening (ms)")
    ax.set_ylabel("flow (L/s)")
    ax2.set_ylabel("glottal area (mm²)")
    fig.legend(loc="upper left", fontsize=8)
    return fig


def phase_portraits(sim, span: float | None = 0.1):
    """Fig. 2.6: phase portraits (w11, w12) and (w12, w22) (mm)."""
    w = _window(sim, span)
    fig, ax = plt.subplots(1, 2, figsize=(8, 3.8), constrained_layout=True)
    ax[0].plot(sim.state("w11")[w] * 1e3, sim.state("w12")[w] * 1e3, lw=0.8)
    ax[0].set_xlabel("$w_{11}$ (mm)")
    ax[0].set_ylabel("$w_{12}$ (mm)")
    ax[1].plot(sim.state("w12")[w] * 1e3, sim.state("w22")[w] * 1e3, lw=0.8, color="C2")
    ax[1].set_xlabel("$w_{12}$ (mm)")
    ax[1].set_ylabel("$w_{22}$ (mm)")
    return fig


def glottis_summary(sim, span: float | None = 0.05):
    """The CLI's figure: positions, glottal area, flow, and the (w11, w12) phase portrait."""
    w = _window(sim, span)
    t = sim.t[w] * 1e3
    fig, ax = plt.subplots(2, 2, figsize=(10, 6.5), constrained_layout=True)
    ax[0, 0].plot(t, sim.state("w11")[w] * 1e3, label="$w_{11}$")
    ax[0, 0].plot(t, sim.state("w21")[w] * 1e3, label="$w_{21}$")
    ax[0, 0].plot(t, sim.state("w12")[w] * 1e3, label="$w_{12}$")
    ax[0, 0].plot(t, sim.state("w22")[w] * 1e3, label="$w_{22}$")
    ax[0, 0].set_ylabel("displacement (mm)")
    ax[0, 0].legend(fontsize=8, ncol=2)
    ax[1, 0].plot(t, sim.glottal_area[w] * 1e6, color="k")
    ax[1, 0].set_ylabel("glottal area (mm²)")
    ax[1, 0].set_xlabel("time (ms)")
    ax[0, 1].plot(t, sim.flow[w] * 1e3, color="C3")
    ax[0, 1].set_ylabel("glottal flow (L/s)")
    ax[0, 1].set_xlabel("time (ms)")
    ax[1, 1].plot(sim.state("w11")[w] * 1e3, sim.state("dw11")[w], lw=0.8)
    ax[1, 1].set_xlabel("$w_{11}$ (mm)")
    ax[1, 1].set_ylabel("$\\dot w_{11}$ (m/s)")
    m = pulse_metrics(sim)
    fig.suptitle(
        f"glottis, {sim.scheme} scheme: F0 = {m.f0_hz:.1f} Hz, OQ = {m.open_quotient:.2f}, "
        f"mean flow {m.mean_flow_lps:.3f} L/s, skew {m.pulse_skew:.2f}"
    )
    return fig


#: What the Quick-start run (``casvoice simulate --preset feedback --duration 1 --plot``)
#: shows of p_c at the glottal closures, measured with both schemes (peak |p_c| within
#: −0.5 … +1 ms of each closure, median over the closures of the second half; dt 20 µs):
#: thesis 11.0 kPa, accurate 10.3 kPa (10–13 kPa at dt 5, 10, 20 µs). The accurate scheme's
#: L-stable tract step keeps them, so they are the model's, not the thesis step's undamped
#: modes: the flow (0.75 L/s) stops within ~0.1 ms into the 8.2 mm² inlet and rings the tract
#: at its 4.6 kHz resonance (resistive mouth: bandwidth 12 Hz; 63 % of p_c's power lies in
#: 4.3–4.9 kHz with the accurate scheme, 39 % with the thesis'), which the mouth hardly
#: radiates (p_mouth stays within −0.4 … 0.6 kPa).
PC_CLOSURE_NOTE = (
    "p_c at closure, measured on the Quick-start run (feedback/oe, 1 s, dt 20 µs): peak |p_c| "
    "11.0 kPa thesis, 10.3 kPa accurate scheme.\nThe L-stable accurate scheme keeps the "
    "spikes: they are the model's (the flow stops within ~0.1 ms into the 8.2 mm² inlet and "
    "rings its 4.6 kHz resonance), not the thesis step's undamped tract modes."
)


def closure_peaks(sim, skip: float | None = None, before: float = 5e-4, after: float = 1e-3):
    """Peak |p_c| (Pa) around each glottal closure after ``skip`` s (default half the run):
    the largest within ``before`` s before to ``after`` s after the closure, one per closure
    (an empty array without closures)."""
    skip = 0.5 * sim.duration if skip is None else skip
    closes = np.asarray(sim.switch_times)[~np.asarray(sim.switch_to_open, bool)]
    closes = closes[closes >= sim.t[0] + skip]
    return np.array([np.max(np.abs(sim.p_c[(sim.t >= tc - before) & (sim.t <= tc + after)]))
                     for tc in closes])


def coupled_summary(sim, span: float | None = 0.03, skip: float | None = None):
    """Fig. 4.1: glottal and mouth volume flow, mouth pressure, the supraglottal pressure p_c
    on its own axis (its spikes at closure, ten times p_sub, would hide the mouth's: see
    :data:`PC_CLOSURE_NOTE`), spectra of mouth pressure and glottal flow in dB re their
    maximum (with the tract's resistive resonances)."""
    w = _window(sim, span)
    t = sim.t[w] * 1e3
    skip = 0.5 * sim.duration if skip is None else skip
    fig = plt.figure(figsize=(11, 8.5), constrained_layout=True)
    ax = fig.subplot_mosaic([["flow", "pspec"], ["flow", "pspec"], ["pm", "pspec"],
                             ["pm", "uspec"], ["pc", "uspec"], ["pc", "uspec"]])
    ax["flow"].plot(t, sim.flow[w] * 1e3, label="glottal flow")
    ax["flow"].plot(t, sim.mouth_flow[w] * 1e3, label="mouth flow", alpha=0.8)
    ax["flow"].set_ylabel("volume flow (L/s)")
    ax["flow"].set_xlabel("time (ms)")
    ax["flow"].legend(fontsize=8, loc="best")
    ax["pm"].plot(t, sim.p_mouth[w], color="C2", label="mouth pressure $p_m$")
    ax["pm"].set_ylabel("mouth pressure $p_m$ (Pa)")
    ax["pm"].set_xlabel("time (ms)")
    ax["pc"].plot(t, sim.p_c[w] * 1e-3, color="C3", lw=0.8, label="supraglottal $p_c$")
    ax["pc"].set_ylabel("supraglottal $p_c$ (kPa)")
    ax["pc"].set_xlabel("time (ms)")
    peaks = closure_peaks(sim, skip)
    p_sub = sim.model.parameters.p_sub
    ax["pc"].set_title(
        (f"peak $|p_c|$ at the closures {1e-3 * np.median(peaks):.1f} kPa (median of "
         f"{len(peaks)}), against p_sub {p_sub:.0f} Pa" if len(peaks) else
         f"no closure after {skip:g} s; p_sub {p_sub:.0f} Pa"), fontsize=8)
    res = resistive(sim.system, count=4)
    for a, sig, label in (
        (ax["pspec"], sim.p_mouth, "mouth pressure"),
        (ax["uspec"], sim.flow, "glottal flow"),
    ):
        f, level = spectrum(sim.t, sig, sim.dt, skip=skip)
        a.plot(f, level, lw=0.7)
        for F in res.frequencies_hz:
            a.axvline(F, color="k", ls=":", lw=0.8)
        a.set_xlim(0, 5000)
        a.set_ylim(-90, 5)
        a.set_ylabel(f"{label} (dB re its max)")
    ax["pspec"].set_xlabel("frequency (Hz)")
    ax["uspec"].set_xlabel("frequency (Hz); dotted: resistive tract resonances")
    m = pulse_metrics(sim)
    geometry = sim.model.geometry.name
    head = (f"glottis with feedback from the {geometry} tract" if sim.model.feedback
            else f"glottis feeding the {geometry} tract forward (no feedback)")
    if sim.model.name not in ("feedback", "feedforward"):  # the preset's name says no more
        head = f"{sim.model.name}: {head}"
    fig.suptitle(
        f"{head}, {sim.scheme} scheme: F0 = {m.f0_hz:.1f} Hz, OQ = {m.open_quotient:.2f}, "
        f"skew = {m.pulse_skew:.2f}"
    )
    fig.supxlabel(PC_CLOSURE_NOTE, fontsize=7)
    return fig


def feedback_comparison(sim_ff, sim_fb, span: float | None = 0.05):
    """Fig. 4.3: phase portraits (w11, ẇ11), (w12, ẇ12) with and without feedback, pulse skew."""
    fig, ax = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for sim, label in ((sim_ff, "feed-forward"), (sim_fb, "feedback")):
        w = _window(sim, span)
        m = pulse_metrics(sim)
        lab = f"{label} (skew {m.pulse_skew:.3f}, F0 {m.f0_hz:.1f} Hz)"
        ax[0].plot(sim.state("w11")[w] * 1e3, sim.state("dw11")[w], lw=0.8, label=lab)
        ax[1].plot(sim.state("w12")[w] * 1e3, sim.state("dw12")[w], lw=0.8, label=lab)
    ax[0].set_xlabel("$w_{11}$ (mm)")
    ax[0].set_ylabel("$\\dot w_{11}$ (m/s)")
    ax[1].set_xlabel("$w_{12}$ (mm)")
    ax[1].set_ylabel("$\\dot w_{12}$ (m/s)")
    ax[0].legend(fontsize=8)
    return fig


def _sweep_rows(result):
    """The successful rows of a straight-tube sweep, sorted by F1: a SweepResult or dicts."""
    rows = [p.result for p in result.points if p.ok] if hasattr(result, "points") else list(result)
    return sorted(rows, key=lambda r: r["F1"])


#: Markers of the regimes other than periodic (:func:`f0_vs_f1`), drawn around the points.
_REGIME_MARKERS = {"period-2": "s", "period-k": "D", "quasi-periodic": "h", "irregular": "X",
                   "steady": "v"}


def f0_vs_f1(result, title: str | None = None, carried: dict | None = None):
    """Figs. 4.5 and 4.7: F0 against the tube's F1, with the lines F0 = F1, 2F0 = F1, 3F0 = F1.

    Filled circles: the glottis closes in every period (F0 from the openings); open circles:
    it oscillates without closing every period (F0 from ΔW1), ringed by a marker of its regime
    where it is not periodic (named in the legend); crosses: the same runs without feedback,
    where the tube acts only through the lumped constants of the flow.

    ``result``: a :class:`casvoice.sweeps.SweepResult` of
    :func:`casvoice.experiments.straight_tube_sweep`, or its result dicts (may be empty
    when ``carried`` is given). ``carried``: name → the result dicts of a carried sweep
    (``mode="carry"``), drawn as a line in their order: two directions over the independent
    points show hysteresis directly.
    """
    rows = _sweep_rows(result) if result else []
    # a chain keeps the order it was run in (its direction)
    chains = {k: [p.result for p in v.points if p.ok] if hasattr(v, "points") else list(v)
              for k, v in (carried or {}).items()}
    every = rows + [r for c in chains.values() for r in c]
    f1_all = np.array([r["F1"] for r in every])
    f1 = np.array([r["F1"] for r in rows])
    f0 = np.array([np.nan if r["f0_hz"] is None else r["f0_hz"] for r in rows], float)
    closes = np.array([r.get("closes", True) for r in rows], bool)
    fig, ax = plt.subplots(figsize=(9, 4.8), constrained_layout=True)
    for i, (name, chain) in enumerate(chains.items()):
        cf1 = np.array([r["F1"] for r in chain])
        cf0 = np.array([np.nan if r["f0_hz"] is None else r["f0_hz"] for r in chain], float)
        towards = "rising F1" if len(cf1) > 1 and cf1[-1] > cf1[0] else "falling F1"
        ax.plot(cf1, cf0, "-", marker=">" if towards == "rising F1" else "<", ms=3, lw=1,
                color=f"C{2 + i}", label=f"carried ({name}), towards {towards}")
    # points only: independent runs, and F0 jumps where the oscillation locks onto F1
    ax.plot(f1[closes], f0[closes], "o", color="C0", ms=4, label="F0, closing (one run a tube)")
    if (~closes).any():
        ax.plot(f1[~closes], f0[~closes], "o", mfc="none", color="C0", ms=5,
                label="F0, not closing every period")
    # the other regimes by marker, named in the legend: text beside neighbouring points
    # overlapped where the regime holds over a range of tubes
    regimes = [r.get("regime") for r in rows]
    other = sorted({g for g in regimes if g not in (None, "periodic", "periodic-no-closure")})
    for g in other:
        sel = np.array([r == g for r in regimes]) & np.isfinite(f0)
        if sel.any():
            ax.plot(f1[sel], f0[sel], _REGIME_MARKERS.get(g, "P"), color="C3", mfc="none",
                    ms=8, mew=1, label=f"regime {g}")
    ff = [r.get("f0_feedforward_hz") for r in rows]
    if any(v is not None for v in ff):
        ffa = np.array([np.nan if v is None else v for v in ff], float)
        ax.plot(f1, ffa, "x", color="C1", ms=4, label="F0 without feedback")
        f0 = np.concatenate([f0, ffa])
    f0 = np.concatenate([f0] + [np.array([np.nan if r["f0_hz"] is None else r["f0_hz"]
                                          for r in c], float) for c in chains.values()])
    grid = np.linspace(0.9 * f1_all.min(), 1.1 * f1_all.max(), 200)
    for k, style in ((1, "-"), (2, "--"), (3, ":")):
        ax.plot(grid, grid / k, "k", ls=style, lw=0.8, label=f"{k if k > 1 else ''}F0 = F1")
    lo, hi = np.nanmin(f0), np.nanmax(f0)
    pad = max(0.15 * (hi - lo), 5.0)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlim(grid[0], grid[-1])
    ax.set_xlabel("F1 of the tube (Hz)")
    ax.set_ylabel("F0 (Hz)")
    ax.set_title(title or "F0 against the tube resonance F1")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the data
    return fig


def arclength_branch(rows, events, parameter: str, title: str | None = None):
    """A branch of periodic orbits: F0 and the largest multiplier's modulus against the
    parameter, stable stretches solid, unstable dashed, the events marked.

    ``rows``: dicts with ``value``, ``f0_hz``, ``stable``, ``multipliers_abs`` (as
    ``casvoice continue --json`` prints them); ``events``: dicts with ``type`` and ``value``.
    """
    v = np.array([r["value"] for r in rows])
    f0 = np.array([r["f0_hz"] for r in rows])
    lam = np.array([r["multipliers_abs"][0] for r in rows])
    stable = np.array([r["stable"] for r in rows])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.5, 5.5), sharex=True, constrained_layout=True)
    for k in range(len(v) - 1):
        style = "-" if stable[k] and stable[k + 1] else "--"
        a1.plot(v[k : k + 2], f0[k : k + 2], "C0", ls=style)
        a2.plot(v[k : k + 2], lam[k : k + 2], "C1", ls=style)
    a1.plot(v, f0, "C0o", ms=3)
    a2.plot(v, lam, "C1o", ms=3)
    a2.axhline(1.0, color="k", lw=0.8)
    for e in events:
        for ax in (a1, a2):
            ax.axvline(e["value"], color="C3", lw=0.8, ls=":")
        a1.annotate(e["type"], (e["value"], np.nanmax(f0)), fontsize=7, color="C3",
                    xytext=(3, -10), textcoords="offset points")
    a1.set_ylabel("F0 (Hz)")
    a2.set_ylabel("largest Floquet multiplier |λ1|")
    a2.set_xlabel(parameter_label(parameter))
    a1.set_title(title or "periodic orbits")
    return fig


def branch_f0_f1(rows, events, independent=(), carried: dict | None = None,
                 title: str | None = None):
    """The continued branch of periodic orbits in F0 against the tube's F1 (stable solid,
    unstable dashed; folds, period doublings, tori and grazings marked) over the simulated
    sweep points (``independent``: a SweepResult or the result dicts of one run a tube;
    ``carried``: name → a chain's SweepResult or result dicts, as :func:`f0_vs_f1` draws them), with F0 = F1, 2F0 = F1, 3F0 = F1.

    ``rows``: dicts with ``F1``, ``f0_hz``, ``stable`` and optionally ``branch`` (as
    ``casvoice continue --set --json`` prints them; a doubled branch is drawn in its own
    colour); ``events``: dicts with ``type`` and ``F1``.
    """
    if independent or carried:
        fig = f0_vs_f1(independent or [], title, carried=carried)
        ax = fig.axes[0]
    else:
        fig, ax = plt.subplots(figsize=(9, 4.8), constrained_layout=True)
        f1 = np.array([r["F1"] for r in rows])
        grid = np.linspace(0.9 * f1.min(), 1.1 * f1.max(), 200)
        for k, style in ((1, "-"), (2, "--"), (3, ":")):
            ax.plot(grid, grid / k, "k", ls=style, lw=0.8, label=f"{k if k > 1 else ''}F0 = F1")
        ax.set_xlim(grid[0], grid[-1])
        ax.set_xlabel("F1 of the tube (Hz)")
        ax.set_ylabel("F0 (Hz)")
        ax.set_title(title or "Periodic orbits against the tube resonance F1")
    f1 = np.array([r["F1"] for r in rows])
    f0 = np.array([r["f0_hz"] for r in rows])
    groups: dict = {}
    for r in rows:  # the period-1 branch and any doubled branches, each in its order
        groups.setdefault(r.get("branch", "period-1"), []).append(r)
    labelled = set()
    for g, (name, grp) in enumerate(groups.items()):
        gf1 = [r["F1"] for r in grp]
        gf0 = [r["f0_hz"] for r in grp]
        kind = "period 1" if name == "period-1" else "period 2"
        for k in range(len(grp) - 1):
            st = bool(grp[k]["stable"] and grp[k + 1]["stable"])
            lab = f"orbits ({kind}), {'stable' if st else 'unstable'}"
            ax.plot(gf1[k : k + 2], gf0[k : k + 2], color="k" if g == 0 else "C4", lw=1.6,
                    ls="-" if st else "--", label=None if lab in labelled else lab)
            labelled.add(lab)
    markers = {"fold": "s", "period-doubling": "D", "torus": "*", "grazing": "v"}
    for kind, mk in markers.items():
        ev = [e for e in events if e["type"] == kind]
        if ev:
            ef1 = [e["F1"] for e in ev]
            ef0 = [np.interp(e["F1"], f1[np.argsort(f1)], f0[np.argsort(f1)]) if e.get("f0_hz")
                   is None else e["f0_hz"] for e in ev]
            ax.plot(ef1, ef0, mk, color="C3", ms=7, mfc="none", label=kind)
    lo, hi = np.nanmin(f0), np.nanmax(f0)
    y0, y1 = ax.get_ylim()
    pad = max(0.15 * (hi - lo), 5.0)
    ax.set_ylim(min(y0, lo - pad), max(y1, hi + pad))
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def spectrum_vs_f1(result, step_hz: float = 10.0, title: str | None = None):
    """Fig. 4.6: the mouth-pressure spectrum (dB re its maximum) of each run against F1,
    with the tube's F1 and the harmonics of F0 drawn over it."""
    rows = _sweep_rows(result)
    f1 = np.array([r["F1"] for r in rows])
    spec = np.array([r["spectrum_db"] for r in rows]).T
    freq = np.arange(spec.shape[0]) * step_hz
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    im = ax.pcolormesh(f1, freq, np.clip(spec, -60, 0), shading="nearest", cmap="magma")
    fig.colorbar(im, ax=ax, label="mouth pressure (dB re max)")
    ax.plot(f1, f1, "c-", lw=1, label="F1")
    f0 = np.array([np.nan if r["f0_hz"] is None else r["f0_hz"] for r in rows], float)
    for k in range(1, 4):
        ax.plot(f1, k * f0, "w:", lw=0.8, label="harmonics of F0" if k == 1 else None)
    ax.set_ylim(0, min(freq[-1], 1500))
    ax.set_xlabel("F1 of the tube (Hz)")
    ax.set_ylabel("frequency (Hz)")
    ax.set_title(title or "Mouth-pressure spectrum against F1")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def fant_fit(sim, period: int = -1):
    """Fig. 2.7: one simulated glottal pulse and the Fant (1979) pulse fitted to it by its
    opening, peak and closing instants and its peak flow."""
    pulse, d = fit_fant(sim, period)
    fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
    t0 = pulse.T1
    ax.plot((d["t"] - t0) * 1e3, d["flow"] * 1e3, label="simulated")
    ax.plot((d["t"] - t0) * 1e3, d["model"] * 1e3, "--", label=f"Fant (rms {100 * d['rms_rel']:.1f} % of peak)")
    ax.set_xlabel("time from opening (ms)")
    ax.set_ylabel("glottal flow (L/s)")
    ax.legend(fontsize=8, loc="best")  # where it hides least of the pulse
    return fig


def iaif_flow(sim, fs: float = 10000.0, source: str = "mouth", span: float = 0.03):
    """Fig. 4.2: the glottal flow recovered by IAIF from the mouth signal against the model's
    flow: both high-passed at 30 Hz, scaled to unit standard deviation, the recovered flow
    advanced by the glottis-to-mouth delay found by correlation; the title compares the IAIF
    formants with the Webster resonances (resistive mouth)."""
    res, t, ug = simulation_iaif(sim, fs, source)
    agree = flow_agreement(res.flow, ug, fs)
    a, b = agree["high_passed"]
    lag = int(round(agree["lag_s"] * fs))
    a, b = a[lag:], b[: len(b) - lag]
    tt = np.arange(len(b)) / fs * 1e3
    w = tt >= tt[-1] - span * 1e3
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    ax.plot(tt[w], b[w] / np.std(b), label="model flow")
    ax.plot(tt[w], a[w] / np.std(a), "--",
            label=f"IAIF ({source}), {1e3 * agree['lag_s']:.1f} ms earlier; "
                  f"correlation {agree['correlation']:.3f}")
    ref = resistive(sim.system, count=4).frequencies_hz
    ax.set_title(f"IAIF formants (one analysis of the last {len(res.flow) / fs:.2f} s) "
                 + ", ".join(f"{f:.0f}" for f in res.formants_hz[:4])
                 + " Hz; Webster (resistive mouth) " + ", ".join(f"{f:.0f}" for f in ref)
                 + " Hz", fontsize=8)
    ax.set_xlabel(f"time (ms; the last {1e3 * span:.0f} ms)")
    ax.set_ylabel("glottal flow, high-passed (unit standard deviation)")
    ax.legend(fontsize=8, loc="best")
    return fig


def pulse_fit(fit):
    """Fig. 5.1: the target pulse, the sine-driven pulse of (2.12) at the fitted constants
    and at the starting ones (:func:`casvoice.inverse.fit_pulse`)."""
    fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
    t = (fit.t - fit.t[0]) * 1e3
    ax.plot(t, fit.target * 1e3, "k", lw=2, label="target")
    ax.plot(t, fit.flow * 1e3, "--", label=f"fitted (rms {100 * fit.rms_rel:.1f} %)")
    ax.plot(t, fit.flow_start * 1e3, ":", label=f"start (rms {100 * fit.rms_rel_start:.1f} %)")
    text = ", ".join(f"{k} = {v:.3g}" for k, v in fit.parameters.items())
    sv = ", ".join(f"{v:.1e}" for v in fit.singular_values)
    ax.set_title(f"{text}\nrelative singular values {sv}"
                 + ("" if fit.unique else " (not unique)"), fontsize=8)
    ax.set_xlabel("time from opening (ms)")
    ax.set_ylabel("glottal flow (L/s)")
    ax.legend(fontsize=8, loc="best")  # where it hides least of the pulses
    return fig


def orbit_branch(branch):
    """F0 and the largest Floquet multiplier |λ_1| along a continued branch of periodic
    orbits (:func:`casvoice.continuation.continue_orbit`), with where it stopped."""
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    ax[0].plot(branch.mu, branch.f0_hz, "o-", ms=4)
    ax[1].plot(branch.mu, branch.max_multiplier, "o-", ms=4)
    ax[1].axhline(1.0, color="k", lw=0.8, ls="--")
    for a, label in zip(ax, ("F0 (Hz)", "largest |Floquet multiplier|")):
        a.set_xlabel(parameter_label(branch.parameter))
        a.set_ylabel(label)
    if branch.stopped != "range":
        fig.suptitle(f"branch stopped {branch.message[:90]}", fontsize=8)
    return fig


def _cell_edges(values) -> np.ndarray:
    """Edges of the cells centred on the grid ``values`` (midpoints; a lone value ±5 %)."""
    v = np.asarray(values, float)
    if len(v) == 1:
        half = 0.05 * abs(v[0]) or 0.5
        return np.array([v[0] - half, v[0] + half])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


#: How each curve type is drawn over a map.
CURVE_STYLES = {"grazing": dict(color="k", ls="--", lw=1.8),
                "fold": dict(color="k", ls="-", lw=2.2),
                "period-doubling": dict(color="m", ls="-.", lw=1.8),
                "torus": dict(color="gold", ls=":", lw=2.4)}  # not a regime's colour


def draw_curves(ax, curves: list[dict]) -> None:
    """The ``curves`` (``casvoice map --curves --json``'s ``curves``: dicts with ``type``,
    ``points`` [[x, y], ...] in the map's axes' units, ``start`` [x, y] and ``period``, the
    orbits' k) over a :func:`regime_map`'s axes ``ax``, their types named in the regimes'
    legend (one legend: a second one re-added as an artist is left out of the constrained
    layout and cut off at the figure's edge), the start of each marked with a dot."""
    first = ax.get_legend()
    seen = {}
    for c in curves:
        pts = c["points"]
        if not pts:
            continue
        style = dict(CURVE_STYLES.get(c["type"], dict(color="k", lw=1.5)))
        k = int(c.get("period", 1))
        if k > 1:  # a period-k orbit's curve: thinner, its k in the legend
            style["lw"] = 0.6 * style["lw"]
        (line,) = ax.plot([p[0] for p in pts], [p[1] for p in pts], **style)
        ax.plot(*c["start"], "o", color=style["color"], ms=4)
        seen.setdefault(c["type"] + (f" (period-{k})" if k > 1 else ""), line)
    if seen:
        handles = [] if first is None else list(first.legend_handles)
        labels = [] if first is None else [t.get_text() for t in first.get_texts()]
        ax.legend(handles + list(seen.values()), labels + [f"{k} curve" for k in seen],
                  fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  title="regime, curves")


def regime_map(rmap, title: str | None = None):
    """A regime map (:func:`casvoice.experiments.regime_map.regime_map`): every point's cell
    coloured by its regime (the legend names them), F0 contours labelled in Hz, the failed
    points marked with a black cross; the axes named with their units."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch

    regimes = rmap.REGIMES
    colours = [f"C{i}" for i in range(len(regimes))]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(len(regimes) + 1) - 0.5, len(regimes))
    xs, ys = rmap.x.values(), rmap.y.values()
    reg = np.ma.masked_invalid(rmap.grid("regime"))
    fig, ax = plt.subplots(figsize=(8.5, 5.5), constrained_layout=True)
    ax.pcolormesh(_cell_edges(xs), _cell_edges(ys), reg, cmap=cmap, norm=norm)
    f0 = rmap.grid("f0_hz")
    if len(xs) > 1 and len(ys) > 1 and np.isfinite(f0).sum() >= 4 \
            and np.nanmax(f0) > np.nanmin(f0):
        cs = ax.contour(xs, ys, np.ma.masked_invalid(f0), colors="k", linewidths=0.8)
        ax.clabel(cs, fmt=lambda v: f"{v:.0f} Hz", fontsize=7)
    handles = [Patch(color=colours[i], label=name) for i, name in enumerate(regimes)
               if np.any(reg == i)]
    failed = rmap.failed
    if failed:
        ax.plot([p.point["x"] for p in failed], [p.point["y"] for p in failed], "kx", ms=7)
        handles.append(plt.Line2D([], [], color="k", marker="x", ls="", label="failed"))
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
              title="regime")
    for axis, set_label in ((rmap.x, ax.set_xlabel), (rmap.y, ax.set_ylabel)):
        set_label(f"{axis.name} ({axis.unit})")
    ax.set_title(title or "regime map (F0 contours in Hz)")
    return fig

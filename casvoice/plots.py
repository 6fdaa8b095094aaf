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
        a.legend(loc="upper right", fontsize=8)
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


def coupled_summary(sim, span: float | None = 0.03, skip: float | None = None):
    """Fig. 4.1: glottal and mouth volume flow, mouth pressure, spectra of mouth pressure
    and glottal flow (with the harmonics of F0 and the tract's resistive resonances)."""
    w = _window(sim, span)
    t = sim.t[w] * 1e3
    skip = 0.5 * sim.duration if skip is None else skip
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    ax[0, 0].plot(t, sim.flow[w] * 1e3, label="glottal flow")
    ax[0, 0].plot(t, sim.mouth_flow[w] * 1e3, label="mouth flow", alpha=0.8)
    ax[0, 0].set_ylabel("volume flow (L/s)")
    ax[0, 0].legend(fontsize=8)
    ax[1, 0].plot(t, sim.p_mouth[w], color="C2", label="mouth")
    ax[1, 0].plot(t, sim.p_c[w], color="C3", alpha=0.7, label="supraglottal $p_c$")
    ax[1, 0].set_ylabel("pressure (Pa)")
    ax[1, 0].set_xlabel("time (ms)")
    ax[1, 0].legend(fontsize=8)
    res = resistive(sim.system, count=4)
    for a, sig, label in (
        (ax[0, 1], sim.p_mouth, "mouth pressure"),
        (ax[1, 1], sim.flow, "glottal flow"),
    ):
        f, level = spectrum(sim.t, sig, sim.dt, skip=skip)
        a.plot(f, level, lw=0.7)
        for F in res.frequencies_hz:
            a.axvline(F, color="k", ls=":", lw=0.8)
        a.set_xlim(0, 5000)
        a.set_ylim(-90, 5)
        a.set_ylabel(f"{label} (dB)")
    ax[1, 1].set_xlabel("frequency (Hz); dotted: resistive tract resonances")
    m = pulse_metrics(sim)
    fig.suptitle(
        f"{sim.model.name}: {'feedback' if sim.model.feedback else 'feed-forward'}, "
        f"{sim.model.geometry.name} tract, F0 = {m.f0_hz:.1f} Hz, OQ = {m.open_quotient:.2f}, "
        f"skew = {m.pulse_skew:.2f}"
    )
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


def f0_vs_f1(result, title: str | None = None, carried: dict | None = None):
    """Figs. 4.5 and 4.7: F0 against the tube's F1, with the lines F0 = F1, 2F0 = F1, 3F0 = F1.

    Filled circles: the glottis closes in every period (F0 from the openings); open circles:
    it oscillates without closing every period (F0 from ΔW1), labelled with the regime where it
    is not periodic; crosses: the same runs without feedback, where the tube acts only
    through the lumped constants of the flow.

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
    for r, x, y in zip(rows, f1, f0):
        if r.get("regime") not in (None, "periodic", "periodic-no-closure") and np.isfinite(y):
            ax.annotate(r["regime"], (x, y), fontsize=6, xytext=(3, 3),
                        textcoords="offset points", color="C3")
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
    a2.set_ylabel("|λ1|")
    a2.set_xlabel(parameter)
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
    ax.legend(fontsize=8)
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
    ax.set_title("IAIF formants " + ", ".join(f"{f:.0f}" for f in res.formants_hz[:4])
                 + " Hz; Webster " + ", ".join(f"{f:.0f}" for f in ref) + " Hz", fontsize=9)
    ax.set_xlabel("time (ms, last span)")
    ax.set_ylabel("flow (unit standard deviation)")
    ax.legend(fontsize=8)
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
    ax.legend(fontsize=8)
    return fig


def orbit_branch(branch):
    """F0 and the largest Floquet multiplier |λ_1| along a continued branch of periodic
    orbits (:func:`casvoice.continuation.continue_orbit`), with where it stopped."""
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    ax[0].plot(branch.mu, branch.f0_hz, "o-", ms=4)
    ax[1].plot(branch.mu, branch.max_multiplier, "o-", ms=4)
    ax[1].axhline(1.0, color="k", lw=0.8, ls="--")
    for a, label in zip(ax, ("F0 (Hz)", "largest |Floquet multiplier|")):
        a.set_xlabel(branch.parameter)
        a.set_ylabel(label)
    if branch.stopped != "range":
        fig.suptitle(f"branch stopped {branch.message[:90]}", fontsize=8)
    return fig

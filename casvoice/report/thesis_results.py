"""The report's sections, one per result of the thesis, in the thesis' order. Each
``build(section, quick)`` computes its figure and fills its rows now; nothing here is a typed
result. Tolerances: F0 ±1 %, formants ±3 %, quotients ±0.03, ratios ±1 percentage point,
stiffnesses ±1 N/m (the thesis prints them to the unit).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy import signal
from scipy.io import wavfile

from .. import plots
from ..analysis.egg import compare_with_egg, egg_analysis, egg_delay
from ..analysis.iaif import flow_agreement, simulation_iaif
from ..analysis.metrics import pulse_metrics
from ..analysis.mode_plots import plot_fold_modes
from ..analysis.oscillation import analyse_oscillation
from ..analysis.pulses import fant_fit
from ..analysis.speech import speech_iaif
from ..analysis.voice_quality import voice_quality
from ..engines import simulate
from ..errors import StepSizeError
from ..experiments.regime_map import Axis, MapModel, RegimeMap, regime_map
from ..experiments.straight_tube import LOCK_RTOL, tube_model, tube_set
from ..inverse.pulsefit import fit_pulse, reference_lf_target
from ..inverse.stiffness import invert_stiffness
from ..parameters import GlottisParameters
from ..presets import get_preset
from ..thesis_values import PRINTED, thesis_code_cases, thesis_code_straight_tube
from ..tract.geometry import SPEC_TUBE_MOUTH_AREA, load
from ..tract.resonances import formants, resistive
from ..tract.tract_plots import plot_formant_table, plot_geometry, plot_pressure_modes
from .core import ACCURATE_ONLY, NOT_STEPPED, RECORDING, Figure, Row, Section, figure_png


def _say_why(rows, why: str) -> None:
    """Mark the rows whose scheme columns are empty with the reason (shown in the cell)."""
    for r in rows:
        if r.thesis_scheme is None:
            r.schemes = why

F0_TOL, FORMANT_TOL, QUOTIENT_TOL, RATIO_TOL = 0.01, 0.03, 0.03, 0.01

#: A real voice with its EGG: Praat's aaaa02 (GPL-3; tests/data/README.md), in a checkout.
EGG_VOICE = Path(__file__).resolve().parents[2] / "tests" / "data" / "aaaa02_excerpt.wav"
#: The voices with an EGG beside it, in EGG_VOICE's folder: (file, microphone channel, EGG
#: channel, label).
EGG_VOICES = (("aaaa02_excerpt.wav", 0, 1, "aaaa02"),
              ("s_egg_test_excerpt.wav", 1, 0, "s_egg_test"))


def _code(case: str, column: str) -> float | None:
    v = float(thesis_code_cases()[case][column])
    return v if math.isfinite(v) else None


def _glottis_rows(s: Section, p: GlottisParameters, case: str, quick: bool) -> None:
    """F0, OQ and mean flow of ``p`` under both schemes against the thesis code's ``case``:
    the thesis scheme with the code's flow convention (no flow only where ΔW1 ≤ 0), 0.5 s
    as the code ran (0.3 s in quick), the second half."""
    dur = 0.3 if quick else 0.5
    th = pulse_metrics(simulate(p, duration=dur, scheme="thesis", flow_cutoff="zero"))
    sim = simulate(p, duration=dur, scheme="accurate")
    ac = pulse_metrics(sim)
    s.rows += [
        Row("F0", "Hz", None, _code(case, "F0_Hz"), th.f0_hz, ac.f0_hz, F0_TOL),
        Row("open quotient", "", None, _code(case, "OQ"), th.open_quotient,
            ac.open_quotient, QUOTIENT_TOL, relative=False),
        Row("mean flow", "l/s", None, _code(case, "flow_lps"), th.mean_flow_lps,
            ac.mean_flow_lps, 0.01),
    ]
    s.figures.append(Figure(figure_png(plots.glottis_summary(sim)),
                            "Fold positions, the opening ΔW1 and one pulse of flow and area "
                            "(accurate scheme)."))


def reference_glottis(s: Section, quick: bool) -> None:
    s.summary = ("The reference glottis alone (the parameter values of the model "
                 "specification, docs/model-spec.md §8): F0, open quotient and mean flow "
                 "(Figs. 2.3–2.5).")
    _glottis_rows(s, GlottisParameters(), "glottis", quick)


def asymmetric_glottis(s: Section, quick: bool) -> None:
    s.summary = "The same glottis with m21 = 1.2 m11 (Fig. 2.6)."
    p = GlottisParameters()
    _glottis_rows(s, p.with_(m21=1.2 * p.m11), "glottis_asym", quick)


def fant_pulse(s: Section, quick: bool) -> None:
    s.summary = ("Fig. 2.7: the Fant (1979) pulse fitted to one simulated pulse of the "
                 "reference glottis by its opening, peak and closing instants and its peak "
                 "flow (docs/model-spec.md §7). Neither the specification nor the thesis code's tables give these "
                 "numbers: casvoice's values, with the fit's error, are shown uncompared.")
    dur = 0.3 if quick else 0.5
    p = GlottisParameters()
    sims = {"thesis": simulate(p, duration=dur, scheme="thesis", flow_cutoff="zero"),
            "accurate": simulate(p, duration=dur, scheme="accurate")}
    fits = {k: fant_fit(v) for k, v in sims.items()}
    for quantity, unit, of in (
            ("opening phase T_max − T1", "ms", lambda f, d: 1e3 * (f.T_max - f.T1)),
            ("closing phase T2 − T_max", "ms", lambda f, d: 1e3 * (f.T2 - f.T_max)),
            ("peak flow U0", "l/s", lambda f, d: 1e3 * f.U0),
            ("rms error of the fit", "% of U0", lambda f, d: 100 * d["rms_rel"])):
        s.rows.append(Row(quantity, unit, None, None, of(*fits["thesis"]),
                          of(*fits["accurate"]), 0.0, relative=False))
    s.figures.append(Figure(figure_png(plots.fant_fit(sims["accurate"])),
                            "The last whole pulse of the reference glottis and its Fant pulse "
                            "(accurate scheme)."))


def stiffness_inversion(s: Section, quick: bool) -> None:
    s.summary = ("The inverse stiffness problem (2.23): the springs that give the in-vacuo "
                 "natural frequencies f = (100, 105) Hz at l = 0.35 L, and the frequencies "
                 "recomputed from them.")
    r = invert_stiffness(100.0, 105.0, 0.35)
    k1, k2 = PRINTED["eq2.23_k_n_per_m"]
    s.rows += [Row("k1", "N/m", k1, None, None, r.k1, 1.0, relative=False),
               Row("k2", "N/m", k2, None, None, r.k2, 1.0, relative=False),
               Row("f1 recomputed", "Hz", 100.0, None, None, r.f1_hz, 1e-9),
               Row("f2 recomputed", "Hz", 105.0, None, None, r.f2_hz, 1e-9)]
    _say_why(s.rows, NOT_STEPPED)
    p = GlottisParameters().with_(k11=r.k1, k21=r.k1, k12=r.k2, k22=r.k2)
    s.figures.append(Figure(figure_png(plot_fold_modes(p)),
                            "The two in-vacuo modes of a fold with these springs."))


def tract_resonances(s: Section, quick: bool) -> None:
    s.summary = ("Table 3.1: the tract's resonances F1–F4 with the Dirichlet mouth (π = 0), "
                 "uncurved and curved, of `oe-thesis` (N = 100). `oe-thesis` is `oe` with its "
                 "area function fitted to the uncurved column (casvoice/data/oe-thesis.md), so "
                 "the uncurved rows check that fit; the curved rows are the bend's effect.")
    geometry = load("oe-thesis")
    res = {}
    for curved, key in ((False, "table3.1_uncurved_hz"), (True, "table3.1_curved_hz")):
        res[curved] = formants(geometry, 100, count=4, mouth="dirichlet", curved=curved)
        for n in range(4):
            s.rows.append(Row(f"F{n + 1}, {'curved' if curved else 'uncurved'}", "Hz",
                              PRINTED[key][n], None, None, float(res[curved][n]),
                              FORMANT_TOL, schemes=NOT_STEPPED))
    s.explanation = ("the thesis' MRI tract is not public: `oe-thesis` has the thesis' "
                     "uncurved formants by construction and keeps `oe`'s bend, which lowers "
                     "them by 0.01–0.5 %, while the thesis' curved values lie 1.3–3 % below its "
                     "uncurved ones")
    s.figures.append(Figure(figure_png(plot_geometry(geometry)),
                            "The `oe-thesis` tract: area, hydraulic radius, curvature ratio "
                            "and centerline (Figs. 3.1–3.4)."))
    s.figures.append(Figure(figure_png(plot_pressure_modes(geometry, count=4)),
                            "Its first four pressure modes, curved, Dirichlet mouth "
                            "(Fig. 3.5)."))


#: Table 4.1's IAIF: the thesis' 11 formants below fs/2 = 19 kHz. F1–F4 at 10 kHz (the
#: default LPC order), both schemes; F5–F9 at 25 kHz (a divisor of the simulation's 50 kHz)
#: with LPC order 24 (12 pole pairs; at order 22 the lowest two merge on this tract),
#: the accurate scheme only: the thesis scheme's mouth pressure carries its Crank–Nicolson
#: tract's undamped high modes, in which IAIF at 25 kHz finds spurious formants (measured:
#: F2 at 4.3 kHz).
TABLE41_FS, TABLE41_WIDE_FS, TABLE41_WIDE_ORDER = 10000.0, 25000.0, 24


def formants_table(s: Section, quick: bool) -> None:
    s.summary = ("Table 4.1: the tract's resonances with the resistive mouth (3.11) by Webster, "
                 "and the formants IAIF estimates from the simulated mouth pressure "
                 "(feed-forward, the oe tract refitted to the thesis' Table 3.1, `oe-thesis`): "
                 f"F1–F4 at {TABLE41_FS / 1e3:g} kHz by both schemes, F5–F9 at "
                 f"{TABLE41_WIDE_FS / 1e3:g} kHz (LPC order {TABLE41_WIDE_ORDER}) by the accurate "
                 "scheme, whose tract damps the step's unresolved modes. The thesis: "
                 "\"Three lowest formants are estimated rather well, whereas the rest are "
                 "systematically smaller\": the last row counts how many of IAIF's F4–F9 "
                 "(25 kHz) lie below Webster's.")
    model = get_preset("feedforward").with_(geometry=load("oe-thesis"))
    dur = 0.3 if quick else 1.0
    count = len(PRINTED["table4.1_webster_khz"])
    sims = {k: simulate(model, duration=dur, scheme=k) for k in ("thesis", "accurate")}
    web = resistive(sims["accurate"].system, count=count).frequencies_hz
    est = {k: simulation_iaif(v, TABLE41_FS, "mouth")[0].formants_hz[:4]
           for k, v in sims.items()}
    wide = np.array(simulation_iaif(sims["accurate"], TABLE41_WIDE_FS, "mouth",
                                    vt_order=TABLE41_WIDE_ORDER)[0].formants_hz[:count], float)
    wide = np.pad(wide, (0, count - len(wide)), constant_values=np.nan)
    for n in range(count):
        s.rows.append(Row(f"F{n + 1}, Webster", "Hz", 1e3 * PRINTED["table4.1_webster_khz"][n],
                          None, None, float(web[n]), FORMANT_TOL, schemes=NOT_STEPPED))
    for n in range(count):
        printed = 1e3 * PRINTED["table4.1_iaif_khz"][n]
        if n < 4:
            s.rows.append(Row(f"F{n + 1}, IAIF ({TABLE41_FS / 1e3:g} kHz)", "Hz", printed,
                              None, float(est["thesis"][n]), float(est["accurate"][n]),
                              FORMANT_TOL))
        else:
            s.rows.append(Row(f"F{n + 1}, IAIF ({TABLE41_WIDE_FS / 1e3:g} kHz)", "Hz", printed,
                              None, None, float(wide[n]) if np.isfinite(wide[n]) else None,
                              FORMANT_TOL, schemes=ACCURATE_ONLY))
    below = [bool(wide[n] < web[n]) for n in range(3, count)]
    s.rows.append(Row("share of IAIF's F4–F9 below Webster's", "1", 1.0, None, None,
                      sum(below) / len(below), 0.0, relative=False, schemes=ACCURATE_ONLY))
    s.explanation = ("the thesis' tract is its MRI geometry, which is not public; `oe-thesis` "
                     "matches its Table 3.1 formants F1–F4 with the Dirichlet mouth, not its "
                     "area function: its F5–F9 (and the resistive-mouth values) are another "
                     "tract's, so they differ from the printed ones by the geometry")
    fig = plot_formant_table({"thesis, Webster": [1e3 * f for f in
                                                   PRINTED["table4.1_webster_khz"]],
                              "casvoice, Webster": web,
                              "thesis, IAIF": [1e3 * f for f in PRINTED["table4.1_iaif_khz"]],
                              "casvoice, IAIF": [*est["accurate"], *wide[4:]]})
    s.figures.append(Figure(figure_png(fig), "F1–F9: the thesis' Table 4.1 beside casvoice's "
                                             "(accurate scheme)."))


def iaif_flow(s: Section, quick: bool) -> None:
    s.summary = ("Fig. 4.2: the glottal flow IAIF recovers from the simulated mouth pressure "
                 "against the model's own flow (feed-forward, `oe-thesis`, as Table 4.1): "
                 "both high-passed at 30 Hz, compared at the delay (0–2 ms) that correlates "
                 "them best, the sound's travel from the glottis to the mouth. The spec "
                 "prints no value: casvoice's, uncompared.")
    model = get_preset("feedforward").with_(geometry=load("oe-thesis"))
    dur = 0.3 if quick else 1.0
    sims = {k: simulate(model, duration=dur, scheme=k) for k in ("thesis", "accurate")}
    agree = {}
    for k, sim in sims.items():
        res, _, ug = simulation_iaif(sim, 10000.0, "mouth")
        agree[k] = flow_agreement(res.flow, ug, 10000.0)
    s.rows += [Row("correlation of the recovered and the model flow", "",
                   None, None, agree["thesis"]["correlation"],
                   agree["accurate"]["correlation"], 0.0, relative=False),
               Row("the same at zero delay", "", None, None,
                   agree["thesis"]["correlation_at_zero_lag"],
                   agree["accurate"]["correlation_at_zero_lag"], 0.0, relative=False),
               Row("delay of the recovered flow", "ms", None, None,
                   1e3 * agree["thesis"]["lag_s"], 1e3 * agree["accurate"]["lag_s"], 0.0,
                   relative=False)]
    s.figures.append(Figure(figure_png(plots.iaif_flow(sims["accurate"])),
                            "The recovered flow (IAIF of the mouth pressure) against the "
                            "model's, the last 30 ms (accurate scheme)."))


def feedback_skew(s: Section, quick: bool) -> None:
    s.summary = ("Fig. 4.3: the pulse's acceleration ratio (T_max − T1)/(T2 − T1) without "
                 "and with acoustic feedback, on the thesis' tract as far as it is known: "
                 "`oe-thesis`, the oe tract refitted to its Table 3.1 formants.")
    dur = 0.3 if quick else 0.6
    sims = {}
    for name in ("feedforward", "feedback"):
        model = get_preset(name).with_(geometry=load("oe-thesis"))
        for scheme in ("thesis", "accurate"):
            sims[name, scheme] = simulate(model, duration=dur, scheme=scheme)
    plain = [pulse_metrics(simulate(get_preset(n), duration=dur, scheme="accurate")).pulse_skew
             for n in ("feedforward", "feedback")]
    s.summary += (f" On the plain `oe` tract (F1 near 400 Hz) the ratios are {plain[0]:.3f} "
                  f"and {plain[1]:.3f} (accurate scheme): the tract's formants set them.")
    for name, key in (("feedforward", "fig4.3_skew_feedforward"),
                      ("feedback", "fig4.3_skew_feedback")):
        s.rows.append(Row(f"acceleration ratio, {name}", "", PRINTED[key], None,
                          pulse_metrics(sims[name, "thesis"]).pulse_skew,
                          pulse_metrics(sims[name, "accurate"]).pulse_skew, RATIO_TOL,
                          relative=False))
    s.figures.append(Figure(figure_png(plots.feedback_comparison(
        sims["feedforward", "accurate"], sims["feedback", "accurate"])),
        "One pulse without and with feedback (accurate scheme)."))


def subharmonics(s: Section, quick: bool) -> None:
    s.summary = ("Fig. 4.1: \"between every multiple of F0 there are five subharmonics with "
                 "intervals of 16.8 Hz\". A rectangular window over 7 periods has side lobes "
                 "F0/7 apart; a long Hann window shows what the signal holds between the "
                 "harmonics. Feed-forward on `oe-thesis`, the oe tract refitted to the "
                 "thesis' Table 3.1 formants; \"F1 = 640 Hz is between the peaks at 5F0 and "
                 "6F0\" is the row F1/F0 = 5.5 ± 0.5.")
    dur = 1.0 if quick else 2.5
    model = get_preset("feedforward").with_(geometry=load("oe-thesis"))
    sim = simulate(model, duration=dur, scheme="thesis")
    accurate = simulate(model, duration=min(dur, 1.0), scheme="accurate")
    s.figures.append(Figure(
        figure_png(plots.coupled_summary(accurate)),
        "Fig. 4.1's signals (accurate scheme): glottal and mouth flow, mouth pressure, the "
        "supraglottal pressure p_c and the spectra. The spikes of p_c at the closures are "
        "the model's: the L-stable accurate scheme keeps them too (the row \"peak |p_c|\" "
        "gives both schemes' sizes; the thesis scheme's excess is its Crank–Nicolson "
        "tract's, which does not damp the step's unresolved modes). The "
        "flow stops within ~0.1 ms and rings the tract's high resonances, which the mouth "
        "hardly radiates."))
    m = pulse_metrics(sim)
    f0 = m.f0_hz
    f1 = float(resistive(sim.system, count=1).frequencies_hz[0])
    s.rows += [Row("F0", "Hz", PRINTED["fig4.1_f0_hz"], None, f0, None, F0_TOL),
               Row("F1 (resistive mouth) over F0", "", 5.5, None, f1 / f0, None, 0.5,
                   relative=False),
               Row("side-lobe spacing of a 7-period rectangular window, F0/7", "Hz",
                   PRINTED["fig4.1_subharmonic_spacing_hz"], None, f0 / 7, None, 0.02)]
    t0 = sim.t[-1] - 7 / f0
    keep = sim.t >= t0
    x = sim.p_mouth[keep] - np.mean(sim.p_mouth[keep])
    half = sim.t >= sim.t[-1] / 2
    y = sim.p_mouth[half] - np.mean(sim.p_mouth[half])
    fs = 1 / sim.dt
    fig = plt.figure(figsize=(8, 4.5))
    ax = fig.subplots()
    for sig, win, label in ((x, np.ones(len(x)), "7 periods, rectangular"),
                            (y, np.hanning(len(y)), f"{len(y) * sim.dt:.2f} s, Hann")):
        n = 1 << int(math.ceil(math.log2(len(sig) * 8)))
        spec = np.abs(np.fft.rfft(sig * win, n))
        f = np.fft.rfftfreq(n, 1 / fs)
        sel = f <= 6.5 * f0
        db = 20 * np.log10(spec[sel] / spec[sel].max() + 1e-12)
        ax.plot(f[sel], db, label=label, lw=0.9)
    ax.set(xlabel="frequency (Hz)", ylabel="mouth pressure (dB re its max)", ylim=(-80, 3))
    ax.legend(loc="lower left")
    between = _between_harmonics_db(y, fs, f0)
    s.rows.append(Row("strongest level between harmonics, long Hann window", "dB re H1",
                      None, None, between, None, 0.0, relative=False))
    peaks = {k: plots.closure_peaks(v) for k, v in (("thesis", sim), ("accurate", accurate))}
    s.rows.append(Row("peak |p_c| at the closures, median (second half)", "kPa", None, None,
                      *(1e-3 * float(np.median(p)) if len(p) else None
                        for p in peaks.values()), 0.0, relative=False))
    s.figures.append(Figure(figure_png(fig),
                            "The mouth pressure's spectrum (feed-forward, thesis scheme): the "
                            "\"subharmonics\" are the short rectangular window's side lobes."))


def _between_harmonics_db(y, fs, f0) -> float:
    """The strongest spectral level (dB re the first harmonic) midway between harmonics
    1…5 (±F0/4), of ``y`` under a Hann window."""
    n = 1 << int(math.ceil(math.log2(len(y) * 4)))
    spec = np.abs(np.fft.rfft(y * np.hanning(len(y)), n))
    f = np.fft.rfftfreq(n, 1 / fs)
    h1 = spec[np.argmin(np.abs(f - f0))]
    worst = -np.inf
    for k in range(1, 6):
        band = np.abs(f - (k + 0.5) * f0) < 0.25 * f0
        worst = max(worst, 20 * math.log10(spec[band].max() / h1))
    return float(worst)


#: Tube lengths (m) of the straight-tube section, all where the thesis code gives an F0; quick:
#: 6 a set, full: 12. Set 1's include 0.28 and 0.33 m (either side of the step into its
#: period-2 stretch, the "bump"), 0.23 m (F1 ≈ 3F0: the top of its rise on F1/3) and 0.50
#: and 0.71 m (on its lock onto F1, F1 ≈ F0), set 2's
#: 0.19 m (the code's highest F0), 0.16 and 0.17 m (after the drop, on F1 ≈ 2F0) and 0.39 m
#: (the last closing tube before the climb).
TUBE_LENGTHS = {
    ("set1", True): (0.23, 0.28, 0.33, 0.36, 0.50, 0.71),
    ("set1", False): (0.20, 0.23, 0.26, 0.28, 0.33, 0.34, 0.36, 0.38, 0.40, 0.45, 0.55, 0.71),
    ("set2", True): (0.16, 0.17, 0.19, 0.24, 0.39, 0.48),
    ("set2", False): (0.16, 0.17, 0.19, 0.20, 0.22, 0.24, 0.26, 0.28, 0.39, 0.42, 0.46, 0.50),
}
#: The thesis code's straight-tube runs last 0.6 s (its README); F0 over the second half.
TUBE_DURATION = 0.6


def code_tube_f0(set_name: str) -> dict[float, float]:
    """The thesis code's F0 by openings (Hz; 1/the mean opening interval) by tube length (m,
    to the mm) on the spec's tube (mouth area 3.5e-5 m²), for ``set_name`` (set1, set2);
    lengths where the code gives none (no closure, or its ``neglog`` stop) left out."""
    number = int(set_name.removeprefix("set"))
    return {round(r["length_m"], 3): r["f0_openings_hz"] for r in thesis_code_straight_tube()
            if r["set"] == number and math.isclose(r["mouth_area_m2"], SPEC_TUBE_MOUTH_AREA)
            and math.isfinite(r["f0_openings_hz"])}


def _tube_run(length: float, set_name: str) -> dict:
    """One straight tube as the thesis code ran it (feedback, Δt = 2e-5 s, 0.6 s from the
    default state), F0 (Hz) over the second half: ``thesis``, the thesis scheme's by openings
    with the code's flow convention (None where its step condition fails: the glottis
    closes by more than ε in one step), with the code's conventions on the uncurved tract;
    ``openings`` and ``cycles``, the accurate scheme's (the specification's conventions)
    by openings (the code's definition) and by cycles of ΔW1 (each pulse, whether or not the
    glottis opens in it); its ``regime``; ``F1``, the tube's (Hz, Dirichlet mouth)."""
    model = tube_model(length, set_name)
    skip = TUBE_DURATION / 2
    # the thesis scheme as the code runs it: its conventions (the p_c coupling, the flow
    # stopped only at ΔW1 ≤ 0, C_iner and C_VT by the trapezoid over the nodes) on the
    # uncurved tract, so that the two differ by nothing but rounding
    as_code = replace(model, conventions="reference", curved=False)
    try:
        th = simulate(as_code, duration=TUBE_DURATION, dt=2e-5, scheme="thesis")
        thesis = pulse_metrics(th, skip=skip).f0_hz
    except StepSizeError:
        thesis = math.nan
    sim = simulate(model, duration=TUBE_DURATION, dt=2e-5, scheme="accurate")
    by_openings = pulse_metrics(sim, skip=skip).f0_hz
    osc = analyse_oscillation(sim, skip=skip)
    air = {"rho": model.glottis.rho, "c": model.glottis.c}

    def known(v):
        return v if math.isfinite(v) else None

    return {"thesis": known(thesis), "openings": known(by_openings), "cycles": known(osc.f0_hz),
            "regime": osc.regime if osc.k < 2 else f"period-{osc.k}",
            "F1": float(formants(model.geometry, model.n_elements, count=1, **air)[0])}


def straight_tubes(s: Section, quick: bool) -> None:
    n = len(TUBE_LENGTHS["set1", quick])
    s.summary = (
        f"Figs. 4.5–4.7: the straight tubes (docs/model-spec.md §6, mouth area 3.5e-5 m², feedback), {n} "
        "lengths a set, against the thesis code's runs of the same tubes "
        "(casvoice/data/thesis_code). The code's F0 is 1/the mean interval between "
        "openings; casvoice's F0 by openings is the same definition, compared at ±1 % (the "
        "thesis scheme with the code's conventions, the uncurved tract, its p_c coupling, "
        "the flow stopped only at ΔW1 ≤ 0 and the lumped constants by the trapezoid rule, "
        "where it can step the tube at Δt = 2e-5 s; where its step condition fails, the "
        "accurate scheme, with the specification's conventions). "
        "Where the glottis opens only every other cycle (set 1, 0.33–0.38 m: a period-2 "
        "orbit locked near F1 = 2F0) that reads half the cycle rate; casvoice's F0 by cycles "
        "of ΔW1 (accurate scheme) is shown beside it there. The thesis' \"13 Hz bump at "
        "2F0 ≈ F1\" is that stretch read by openings. Set 2's highest F0 is printed as about "
        "400 Hz; the code reaches 449 Hz at 0.19 m. Its \"about 20 Hz higher\" level after "
        "the drop is read here as F0 at 0.17 m against the last closing tube before the "
        "climb (0.39 m: at 0.29–0.38 m the code's glottis does not close, so it gives no F0); "
        "set 2's \"8.5 Hz\" bump at 2F0 ≈ F1: on this set's range F1 reaches 2F0 only "
        "after the drop (0.16–0.17 m, F1/F0 = 2.0), where F0 follows F1/2; the bump is read "
        "as F0's rise along it, 0.17 → 0.16 m. Set 1's \"weaker phenomenon\" at 3F0 ≈ F1 is "
        "read as F0's rise from 0.28 m onto F1/3 (0.23 m, F1/F0 = 3.0). The locks onto F1 "
        "(set 1's \"when F1 ≈ F0\", set 2's \"much longer\"): the F1 range of the tubes run "
        "whose F0 by openings lies within 5 % of the tube's F1 (casvoice's F1 of the same "
        "tube for the code's F0 too), and set 2's range over set 1's.")
    runs = {}
    for set_name in ("set1", "set2"):
        code = code_tube_f0(set_name)
        for length in TUBE_LENGTHS[set_name, quick]:
            r = runs[set_name, length] = _tube_run(length, set_name)
            label = f"{set_name}, {length:.2f} m"
            s.rows.append(Row(f"{label}: F0 by openings", "Hz", None, code[length],
                              r["thesis"], r["openings"], F0_TOL))
            o, c = r["openings"], r["cycles"]
            if c is not None and (o is None or abs(c / o - 1) > F0_TOL):
                s.rows.append(Row(f"{label}: F0 by cycles of ΔW1 ({r['regime']})", "Hz",
                                  None, None, None, c, 0.0, relative=False,
                                  schemes=ACCURATE_ONLY))

    def rise(label, printed, set_name, low, high):
        """A row: F0 by openings at ``high`` − at ``low`` (m) in the thesis code's runs and
        casvoice's, within the sum of the two F0s' ±1 %."""
        code = code_tube_f0(set_name)
        r = {L: runs[set_name, L] for L in (low, high)}
        ours = [None if r[low][sch] is None or r[high][sch] is None
                else r[high][sch] - r[low][sch] for sch in ("thesis", "openings")]
        s.rows.append(Row(label, "Hz", printed, code[high] - code[low], *ours,
                          F0_TOL * (code[high] + code[low]), relative=False))

    rise("set 1: rise of F0 by openings from 0.28 m into the period-2 stretch (0.33 m)",
         PRINTED["fig4.6_set1_bump_hz"], "set1", 0.28, 0.33)
    for set_name, low, high, harmonic, printed, label in (
            ("set1", 0.28, 0.23, 3, None, "set 1: rise of F0 by openings from 0.28 m onto "
             "F1 ≈ 3F0 (0.23 m)"),
            ("set2", 0.17, 0.16, 2, PRINTED["fig4.7_set2_bump_hz"], "set 2: rise of F0 by "
             "openings along F1 ≈ 2F0 (0.17 → 0.16 m)")):
        rise(label, printed, set_name, low, high)
        # the claim that F0 sits on F1/harmonic there, computed: F1/F0 at the top, against
        # the line F1 = harmonic·F0 within the sweeps' lock tolerance (the thesis prints no
        # number; the code's ratio beside it)
        top = runs[set_name, high]
        s.rows.append(Row(f"{set_name}, {high:.2f} m: F1 / F0 by openings (on F1 ≈ "
                          f"{harmonic}F0)", "1", None,
                          top["F1"] / code_tube_f0(set_name)[high],
                          None if top["thesis"] is None else top["F1"] / top["thesis"],
                          None if top["openings"] is None else top["F1"] / top["openings"],
                          LOCK_RTOL, other=(f"the line F1 = {harmonic}F0", float(harmonic))))

    code2 = code_tube_f0("set2")
    ran = TUBE_LENGTHS["set2", quick]

    def highest(scheme):  # None where this scheme could not run 0.19 m, the code's highest
        f0s = [runs["set2", L][scheme] for L in ran]
        return None if runs["set2", 0.19][scheme] is None else max(
            f for f in f0s if f is not None)

    s.rows.append(Row("set 2: highest F0 by openings (of the lengths run, 0.19 m among them)",
                      "Hz", PRINTED["fig4.7_set2_max_f0_hz"], max(code2[L] for L in ran),
                      highest("thesis"), highest("openings"), F0_TOL))

    rise("set 2: F0 by openings after the drop (0.17 m) − before the climb (0.39 m, the last "
         "closing tube)", PRINTED["fig4.7_set2_after_drop_hz"], "set2", 0.39, 0.17)

    # "set 1 locks onto F1 when F1 ≈ F0"; set 2 "remains locked in to F1 much longer":
    # the F1 range of the tubes run whose F0 by openings lies within the sweeps' lock
    # tolerance of F1, each set, and set 2's range over set 1's
    def lock_range(set_name, scheme):  # (lowest, highest) F1 (Hz) of the locked tubes
        f1 = {L: runs[set_name, L]["F1"] for L in TUBE_LENGTHS[set_name, quick]}
        code = code_tube_f0(set_name)
        f0 = {L: code[L] if scheme == "code" else runs[set_name, L][scheme] for L in f1}
        locked = [f1[L] for L in f1 if f0[L] is not None and abs(f0[L] / f1[L] - 1) <= LOCK_RTOL]
        return (min(locked), max(locked)) if locked else None

    spans = {}
    for set_name in ("set1", "set2"):
        got = {sch: lock_range(set_name, sch) for sch in ("code", "thesis", "openings")}
        spans[set_name] = {sch: None if r is None else r[1] - r[0] for sch, r in got.items()}
        for end, which in ((0, "lowest"), (1, "highest")):
            s.rows.append(Row(f"{set_name}: {which} F1 with F0 by openings within "
                              f"{LOCK_RTOL:.0%} of it (locked; of the lengths run)", "Hz", None,
                              *(None if got[sch] is None else got[sch][end]
                                for sch in ("code", "thesis", "openings")), 0.0))

    def ratio(sch):
        a, b = spans["set2"][sch], spans["set1"][sch]
        return None if a is None or b is None or b <= 0 else a / b

    s.rows.append(Row("the lock's F1 range, set 2 over set 1 (the thesis: set 2 \"remains "
                      "locked in to F1 much longer\")", "1", None, ratio("code"),
                      ratio("thesis"), ratio("openings"), F0_TOL * 2))
    fig = plt.figure(figsize=(10, 4.2))
    for ax, set_name in zip(fig.subplots(1, 2), ("set1", "set2")):
        code = code_tube_f0(set_name)
        lengths = TUBE_LENGTHS[set_name, quick]
        got = [runs[set_name, L] for L in lengths]
        ax.plot(list(code), list(code.values()), "k.-", lw=0.8, label="thesis code, openings")
        ax.plot(lengths, [r["openings"] or np.nan for r in got], "o", mfc="none", ms=8,
                label="casvoice (accurate), openings")
        ax.plot(lengths, [r["cycles"] or np.nan for r in got], "x", ms=7,
                label="casvoice (accurate), cycles of ΔW1")
        f1 = np.array([r["F1"] for r in got])
        ax.plot(lengths, f1, "--", color="0.6", lw=0.8, label="F1 of the tube")
        ax.plot(lengths, f1 / 2, ":", color="0.6", lw=0.8, label="F1/2")
        ax.set(xlabel="tube length (m)", ylabel="F0 (Hz)",
               title=f"{set_name}: {tube_set(set_name).description}")
        ax.title.set_fontsize(7)
        ax.legend(fontsize=7)
    fig.tight_layout()
    s.figures.append(Figure(figure_png(fig), "F0 against the tube's length: the thesis code "
                                             "(openings) and casvoice by both conventions."))
    s.figures.append(Figure(figure_png(orbit_diagram(quick)), ORBIT_DIAGRAM_CAPTION))


#: The orbit diagram's tube lengths (m) a set: every 5 mm (every 20 mm in quick).
ORBIT_LENGTHS = {("set1", q): np.round(np.arange(0.20, 0.7101, 0.02 if q else 0.005), 3)
                 for q in (False, True)} | {
                ("set2", q): np.round(np.arange(0.16, 0.5001, 0.02 if q else 0.005), 3)
                for q in (False, True)}
ORBIT_DIAGRAM_CAPTION = (
    "The bifurcation (orbit) diagram over the sweeps: at each tube length, every local "
    "maximum (blue) and minimum (orange) of the opening ΔW1 over the second half of a 0.6 s "
    "run (accurate scheme, feedback, from the default state). A periodic orbit gives one dot "
    "per distinct extremum of its cycle, a period-k orbit k times as many, a torus or chaos "
    "a smear; the glottis closes where the minima "
    "fall below ε (dotted).")


def orbit_extrema(set_name: str, length: float) -> tuple[np.ndarray, np.ndarray]:
    """The local maxima and minima of ΔW1 (mm) over the second half of a 0.6 s run of the
    straight tube ``length`` (m) of ``set_name`` (accurate scheme, feedback, from the
    default state): one orbit diagram column."""
    sim = simulate(tube_model(float(length), set_name), duration=TUBE_DURATION, dt=2e-5,
                   scheme="accurate")
    d = 1e3 * np.asarray(sim.dW1)[sim.t >= TUBE_DURATION / 2]
    return d[signal.find_peaks(d)[0]], d[signal.find_peaks(-d)[0]]


def orbit_diagram(quick: bool):
    """Every local extremum of ΔW1 (mm) over a run's second half against the tube length,
    set 1 and set 2 (the sweeps' bifurcation diagram, brute force: :data:`ORBIT_LENGTHS`,
    :func:`orbit_extrema`)."""
    fig = plt.figure(figsize=(10, 4.2))
    for ax, set_name in zip(fig.subplots(1, 2), ("set1", "set2")):
        for length in ORBIT_LENGTHS[set_name, quick]:
            highs, lows = orbit_extrema(set_name, length)
            ax.plot(np.full(len(highs), length), highs, ".", color="C0", ms=2)
            ax.plot(np.full(len(lows), length), lows, ".", color="C1", ms=2)
        eps = 1e3 * tube_model(0.3, set_name).parameters.eps
        ax.axhline(eps, color="0.5", ls=":", lw=0.8)
        ax.set(xlabel="tube length (m)", ylabel="ΔW1 extrema (mm): maxima (blue), minima "
               "(orange)", title=f"{set_name}: {tube_set(set_name).description}")
        ax.title.set_fontsize(7)
        ax.yaxis.label.set_fontsize(8)
    fig.tight_layout()
    return fig


#: The regime map of set 2 (p_sub × tube length): points a side in the full run, in quick
#: (the issue's 50 × 50 and 12 × 12). Neighbour-seeded on the pool, 50 × 50 took 55–68 s on
#: a 2-core AMD EPYC (docs/speed.md), within the full report's 5 min.
MAP_SIDE = {False: 50, True: 12}


def regime_counts(rmap: RegimeMap) -> dict[str, int]:
    """How many of a map's points are in each regime (``RegimeMap.REGIMES``' order, those
    with none left out) and ``"failed"``, how many could not be run (if any)."""
    counts = {k: 0 for k in rmap.REGIMES}
    for p in rmap.points:
        counts[p["regime"]] += 1
    out = {k: v for k, v in counts.items() if v}
    if rmap.failed:
        out["failed"] = len(rmap.failed)
    return out


def set2_regime_map(s: Section, quick: bool, store=None) -> None:
    """``store``: a map store (.jsonl) to read the map from, computing only what it lacks
    (``casvoice report --map-store``)."""
    n = MAP_SIDE[quick]
    s.summary = (f"Set 2's glottis on the straight tube over p_sub × tube length, {n} × {n} "
                 "points (`casvoice map --case set2 --x p_sub=1000:2600:N --y "
                 "length=0.18:0.45:N --start-from neighbour`; each point from its grid "
                 "neighbour's end state, its regime from ΔW1 and the largest Lyapunov exponent "
                 "of its Poincaré map). The thesis maps no such plane: casvoice's counts, "
                 "uncompared.")
    rmap = regime_map(MapModel(case="set2"), Axis("p_sub", 1000.0, 2600.0, n),
                      Axis("length", 0.18, 0.45, n), store, start_from="neighbour")
    if store is not None:
        s.summary += f" Read from {store} ({rmap.computed} points computed now)."
    for regime, count in regime_counts(rmap).items():
        s.rows.append(Row(f"points {regime}", f"of {n * n}", None, None, None, float(count),
                          0.0, relative=False, schemes=ACCURATE_ONLY))
    s.figures.append(Figure(figure_png(plots.regime_map(
        rmap, title=f"set 2: regimes over p_sub × tube length ({n} × {n})")),
        "Each point's regime, with F0 contours (Hz); failed points crossed."))


def egg_voice(s: Section, quick: bool) -> None:
    s.summary = ("Real voices against their electroglottograph (Praat's test sounds: aaaa02, "
                 "a sustained /a/ at about 200 Hz, and s_egg_test, a male voice at about "
                 "130 Hz; microphone and EGG each): the closing and opening instants and the "
                 "open quotient of the inverse-filtered flow (QCP) against the EGG's, the "
                 "contact truth (the sound delayed by its measured lag behind the EGG). "
                 "Asked: the acoustic OQ within 0.1 of the EGG's, the instants within 0.5 "
                 "ms.")
    fig = plt.figure(figsize=(9, 4))
    ax = fig.subplots()
    for k, (name, mic, channel, label) in enumerate(EGG_VOICES):
        path = EGG_VOICE.parent / name
        if not path.exists():
            raise FileNotFoundError(f"{path} (the GPL-3 excerpts ship with the repository's "
                                    "tests, not the package): run the report from a checkout")
        rate, data = wavfile.read(path)
        x, e = data[:, mic].astype(float), data[:, channel].astype(float)
        egg = egg_analysis(e, rate)
        res = speech_iaif(x, rate, method="qcp", lip=1.0)
        g = voice_quality(res.flow, res.fs, res.voicing).instants
        delay = egg_delay(egg.all_gci_s, g.all_gci_s)
        cmp = compare_with_egg(egg, g.gci_s, g.goi_s, (g.gci_s - g.goi_s) / g.period_s,
                               delay_s=delay)
        egg_oq = float(np.median(egg.oq))
        acoustic = egg_oq + cmp["oq_error"]["median"]
        share = f"{cmp['matched_cycles']} of {cmp['egg_cycles']} EGG cycles matched"
        s.rows += [
            Row(f"{label}: closing instant (GCI) − the EGG's, median ({share})", "ms", None,
                None, None, cmp["gci_error_ms"]["median"], 0.5, relative=False,
                other=("EGG", 0.0)),
            Row(f"{label}: opening instant (GOI) − the EGG's, median", "ms", None, None, None,
                cmp["goi_error_ms"]["median"], 0.5, relative=False, other=("EGG", 0.0)),
            Row(f"{label}: open quotient, acoustic (QCP) against the EGG", "", None, None,
                None, acoustic, 0.1, relative=False, other=("EGG", egg_oq)),
        ]
        ax.plot(egg.oq, "o-", ms=3, color=f"C{k}", label=f"{label}: EGG (DECOM)")
        ax.axhline(acoustic, color=f"C{k}", ls="--", label=f"{label}: acoustic (QCP), median")
    _say_why(s.rows, RECORDING)
    s.explanation = ("the closing instants agree; the recovered flow keeps rising through the "
                     "EGG's contact phase (docs/egg-scores.md, docs/leaky-glottis.md), so the "
                     "acoustic opening comes before the folds part and the OQ reads high")
    ax.set(xlabel="EGG cycle", ylabel="open quotient", ylim=(0, 1.05))
    ax.legend(loc="lower right", fontsize=7)
    s.figures.append(Figure(figure_png(fig), "Per-cycle EGG open quotient of each voice and "
                                             "its acoustic median (dashed)."))


def pulse_fit(s: Section, quick: bool) -> None:
    s.summary = ("Fig. 5.1: the flow constants of (2.12) fitted to an LF pulse (tp, te, ta = "
                 "0.7, 0.9, 0.02 of the open time T), the flow driven by the opening ΔW1 = "
                 "A sin(πt/T) of the reference glottis (its largest opening A and open time "
                 "T). The thesis found the mouth term and C_VT negligible at the optimum, "
                 "which leaves two terms of (2.12) for three parameters: with p_sub free "
                 "too, the optimum is not unique. Both are computed here: the two terms' "
                 "shares of p_sub at the fitted pulse's peak, and the smallest singular "
                 "value of the residual's Jacobian (log-parameters, relative to the largest; "
                 "below 1e-4 the optimum is a curve). The thesis prints the fit's figure, not "
                 "its constants: C_iner, C_g and the misfit are shown uncompared.")
    n = 1000 if quick else 2000
    target, A, T, _ = reference_lf_target(0.7, 0.9, 0.02)
    fit = fit_pulse(target, A, T, free=("C_iner", "C_g", "C_VT"), n=n)
    loose = fit_pulse(target, A, T, free=("C_iner", "C_g", "C_VT", "p_sub"), n=n)
    p = GlottisParameters()
    v_peak = float(np.max(fit.flow)) / p.A_o  # the particle velocity at the peak (m/s)
    mouth = 0.5 * p.rho * (p.A_o / p.A_m) ** 2 * v_peak ** 2 / p.p_sub
    s.rows += [
        Row("C_VT v_o / p_sub at the peak", "1", 0.0, None, None,
            fit.parameters["C_VT"] * v_peak / p.p_sub, 0.01, relative=False),
        Row("mouth term ½ρ(A_o/A_m)² v_o² / p_sub at the peak", "1", 0.0, None, None,
            mouth, 0.01, relative=False),
        Row("smallest singular value, p_sub free too", "1", 0.0, None, None,
            float(loose.singular_values[-1]), 1e-4, relative=False),
        Row("C_iner fitted", "kg/m⁴", None, None, None, fit.parameters["C_iner"], 0.0),
        Row("C_g fitted", "N s", None, None, None, fit.parameters["C_g"], 0.0),
        Row("rms misfit", "% of the peak", None, None, None, 100 * fit.rms_rel, 0.0,
            relative=False),
    ]
    _say_why(s.rows, NOT_STEPPED)  # (2.12) driven by a sine, integrated by the fit itself
    s.figures.append(Figure(figure_png(plots.pulse_fit(fit)),
                            "The LF target, the fitted sine-driven pulse and the start "
                            "(C_iner, C_g, C_VT free)."))


#: The sections in the thesis' order: (key, title, build).
SECTIONS = (
    ("glottis", "The reference glottis (Figs. 2.3–2.5)", reference_glottis),
    ("asymmetry", "An asymmetric glottis (Fig. 2.6)", asymmetric_glottis),
    ("fant", "The Fant pulse fitted to a simulated pulse (Fig. 2.7)", fant_pulse),
    ("stiffness", "The inverse stiffness problem (2.23)", stiffness_inversion),
    ("table3.1", "The tract's resonances, uncurved and curved (Table 3.1)", tract_resonances),
    ("table4.1", "Formants by Webster and by IAIF (Table 4.1)", formants_table),
    ("fig4.2", "IAIF's recovered flow against the model's (Fig. 4.2)", iaif_flow),
    ("fig4.3", "Feedback and the pulse's skew (Fig. 4.3)", feedback_skew),
    ("fig4.1", "Fig. 4.1: flows, mouth pressure, spectra and the \"subharmonics\"",
     subharmonics),
    ("tubes", "The straight tubes (Figs. 4.5–4.7)", straight_tubes),
    ("map", "Set 2's regimes over p_sub and tube length", set2_regime_map),
    ("fig5.1", "The flow constants fitted to an LF pulse (Fig. 5.1)", pulse_fit),
    ("egg", "Real voices against their EGG", egg_voice),
)

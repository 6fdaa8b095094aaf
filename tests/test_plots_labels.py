"""Figures a voice scientist can read (issue 20 item 7): legends that name the method used,
titles that say what a median is over, every axis with its quantity and unit, spectra with
their dB reference, regime labels that cannot overlap, legends off the data, p_c on its own
axis in the Quick-start figure, and the ``continue`` table's header. Read from the
matplotlib Axes (labels, legend texts, extents), not from pixels."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.io import wavfile
from test_iaif_files import vowel

import casvoice as cv
from casvoice import plots
from casvoice.analysis.audio import read_audio
from casvoice.analysis.speech import speech_iaif
from casvoice.analysis.voice_quality import voice_quality
from casvoice.cli.continue_ import _text
from casvoice.cli.pulses import _recording_figure


def _labels(fig):
    return [(a.get_xlabel(), a.get_ylabel()) for a in fig.axes]


def _legend_texts(ax):
    leg = ax.get_legend()
    return [t.get_text() for t in leg.get_texts()] if leg else []


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    p = tmp_path_factory.mktemp("rec") / "v.wav"
    wavfile.write(p, 16000, vowel(120.0, 16000.0, dur=0.4).astype(np.float32))
    return read_audio(p, rate=10000.0)


@pytest.mark.parametrize("method,name,other", [("qcp", "QCP", "IAIF"), ("iaif", "IAIF", "QCP")])
def test_recording_figure_names_its_method_and_units(recording, method, name, other):
    res = speech_iaif(recording.samples, recording.rate, lip=1.0, method=method)
    vq = voice_quality(res.flow, res.fs, res.voicing)
    fig = _recording_figure(recording, res, vq.instants)
    spec = fig.axes[3]
    envelope = [t for t in _legend_texts(spec) if "envelope" in t]
    assert len(envelope) == 1 and name in envelope[0] and other not in envelope[0]
    # the title's formants are medians, over this many voiced frames; the envelope one frame's
    n = int(res.voicing.voiced.sum())
    assert f"medians over {n} voiced frames" in fig.axes[0].get_title()
    assert "frame" in envelope[0] and "one 40 ms frame" in spec.get_title()
    for xlabel, ylabel in _labels(fig):
        assert "(" in xlabel and "(" in ylabel, (xlabel, ylabel)  # a unit on every axis
    assert "dB re" in spec.get_ylabel()
    assert "GCI" in _legend_texts(fig.axes[1])
    plots.plt.close(fig)


def test_recording_figure_title_fits_inside_the_figure(recording):
    """The `casvoice iaif --plot` title (path, F0, formants, method) ran past both edges of
    the figure on one line; also with a long path and the polarity flag."""
    res = speech_iaif(recording.samples, recording.rate, lip=1.0, method="qcp")
    vq = voice_quality(res.flow, res.fs, res.voicing)
    long_path = dataclasses.replace(recording, path="/a/long/folder/name" * 8 + "/take_07.wav")
    for audio, r in ((recording, res), (long_path, dataclasses.replace(res, flipped=True))):
        fig = _recording_figure(audio, r, vq.instants)
        fig.canvas.draw()
        title, box = fig.axes[0].title.get_window_extent(), fig.bbox
        assert box.x0 <= title.x0 and title.x1 <= box.x1 and title.y1 <= box.y1, (title, box)
        text = fig.axes[0].get_title()
        assert audio.path.endswith(text.splitlines()[0].split(" (")[0].lstrip("…"))
        assert "take_07.wav" in text or audio is recording
        plots.plt.close(fig)


@pytest.fixture(scope="module")
def feedback_runs():
    return {s: cv.simulate("feedback", duration=0.3, scheme=s) for s in ("thesis", "accurate")}


def test_quick_start_figure_puts_p_c_on_its_own_axis(feedback_runs):
    sim = feedback_runs["thesis"]
    fig = plots.coupled_summary(sim)
    lines = {ln.get_label(): (ax, ln) for ax in fig.axes for ln in ax.get_lines()}
    ax_pm, _ = lines["mouth pressure $p_m$"]
    ax_pc, _ = lines["supraglottal $p_c$"]
    assert ax_pm is not ax_pc
    half = sim.t >= sim.t[-1] - 0.03
    pm_range = np.ptp(sim.p_mouth[half])
    # the mouth pressure fills its axis: p_c's spikes (ten times larger) do not scale it
    assert np.ptp(ax_pm.get_ylim()) < 1.5 * pm_range
    assert np.ptp(sim.p_c[half]) > 5 * pm_range
    assert "(Pa)" in ax_pm.get_ylabel() and "(kPa)" in ax_pc.get_ylabel()
    assert "kPa" in ax_pc.get_title() and "closure" in ax_pc.get_title()
    for xlabel, ylabel in _labels(fig):
        assert "(" in xlabel and "(" in ylabel, (xlabel, ylabel)
    spectra = [a for a in fig.axes if "dB" in a.get_ylabel()]
    assert len(spectra) == 2 and all("dB re" in a.get_ylabel() for a in spectra)
    title = fig._suptitle.get_text()
    assert "feedback: feedback" not in title and "oe tract" in title and "thesis" in title
    assert "accurate" in fig._supxlabel.get_text()
    plots.plt.close(fig)


def test_p_c_spikes_at_closure_are_there_with_both_schemes(feedback_runs):
    """The caption's claim: the L-stable accurate scheme keeps the spikes (peak |p_c| near
    each closure more than ten times p_sub with both), so they are not the thesis step's."""
    p_sub = feedback_runs["thesis"].model.parameters.p_sub
    for sim in feedback_runs.values():
        peaks = plots.closure_peaks(sim)
        assert len(peaks) >= 15
        assert np.median(peaks) > 10 * p_sub
        # the spike is at the closure: away from it p_c stays below the closure's peak
        assert np.median(peaks) >= np.max(np.abs(sim.p_c[sim.t > sim.t[-1] / 2])) * 0.9
    a, b = (np.median(plots.closure_peaks(feedback_runs[s])) for s in ("thesis", "accurate"))
    assert 0.7 < b / a < 1.3


def test_iaif_flow_says_what_its_formants_are_of(feedback_runs):
    fig = plots.iaif_flow(feedback_runs["thesis"])
    ax = fig.axes[0]
    assert "one analysis of the last" in ax.get_title()
    assert "(" in ax.get_xlabel() and "(" in ax.get_ylabel()
    plots.plt.close(fig)


def test_regime_labels_are_a_legend_not_overlapping_text():
    rows = [{"F1": 300.0 + 5 * k, "f0_hz": 120.0 + 0.5 * k, "closes": False,
             "regime": "period-k" if k % 2 else "quasi-periodic"} for k in range(12)]
    rows += [{"F1": 400.0, "f0_hz": 130.0, "closes": True, "regime": "periodic"}]
    fig = plots.f0_vs_f1(rows)
    ax = fig.axes[0]
    assert len(ax.texts) == 0  # no text beside the points, where neighbours' labels overlapped
    labels = _legend_texts(ax)
    assert "regime period-k" in labels and "regime quasi-periodic" in labels
    assert not any("regime periodic" == t for t in labels)
    plots.plt.close(fig)


def test_branch_axis_has_the_parameter_unit():
    rows = [{"value": v, "f0_hz": 100 + v / 100, "stable": True, "multipliers_abs": [0.3]}
            for v in (300.0, 310.0, 320.0)]
    fig = plots.arclength_branch(rows, [], "p_sub")
    assert fig.axes[1].get_xlabel() == "p_sub (Pa)"
    plots.plt.close(fig)
    assert plots.parameter_label("C_VT") == "C_VT (kg/(m^2 s))"  # nested parentheses
    assert plots.parameter_label("A_o") == "A_o (m^2)"  # "A(0)" in its doc is no unit
    assert plots.parameter_label("length") == "tube length (m)"
    assert plots.parameter_label("p_sub (Pa)") == "p_sub (Pa)"  # a label already


def test_fant_legend_does_not_hide_the_pulse_peak():
    sim = cv.simulate("glottis", duration=0.2)
    fig = plots.fant_fit(sim)
    fig.canvas.draw()
    ax = fig.axes[0]
    box = ax.get_legend().get_window_extent()
    for line in ax.get_lines():
        x, y = line.get_xdata(), line.get_ydata()
        k = int(np.argmax(y))
        px, py = ax.transData.transform((x[k], y[k]))
        assert not box.contains(px, py), line.get_label()
    plots.plt.close(fig)


def test_continue_table_has_a_header_with_units():
    rows = [{"value": 320.0, "f0_hz": 101.948, "multipliers_abs": [0.1559], "stable": True,
             "regime": "periodic", "label": None, "F1": 412.3}]
    run = SimpleNamespace(rows=rows, level=2.35e-4, stopped="range", resumed=0)
    args = SimpleNamespace(start=320.0, stop=300.0, out=None)
    text = _text("glottis", "p_sub", args, run, [{"type": "grazing", "value": 283.4}])
    head = text.splitlines()[1]
    assert "p_sub (Pa)" in head and "F0 (Hz)" in head and "|λ1|" in head
    assert "F1" not in head
    assert text.splitlines()[-1] == "event: grazing at p_sub = 283.4 Pa"
    tube = _text("set1", "length", args, run, [], tube=True).splitlines()[1]
    assert "tube length (m)" in tube and "F1 (Hz)" in tube


def test_map_legend_with_curves_fits_inside_the_figure():
    """A regime map with --curves drawn over it: one legend names the regimes and the curve
    types, and it lies inside the figure (a second legend re-added as an artist was left out
    of the constrained layout and cut off at the right edge)."""
    from casvoice.experiments import regime_map as rm
    from casvoice.plots import draw_curves
    from casvoice.sweeps import PointResult, SweepResult

    x, y = rm.Axis("p_sub", 1700.0, 1900.0, 3), rm.Axis("length", 0.19, 0.174, 3)
    regimes = iter(["periodic", "periodic-no-closure", "quasi-periodic"] * 3)
    sweep = SweepResult([PointResult({"x": vx, "y": vy}, "ok", {
        "x": vx, "y": vy, "regime": next(regimes), "f0_hz": 100.0 + vx / 10 + 1e3 * vy})
        for vy in y.values() for vx in x.values()])
    fig = plots.regime_map(rm.RegimeMap(x, y, rm.MapModel(case="set2"), "independent", sweep))
    ax = fig.axes[0]
    draw_curves(ax, [{"type": t, "points": [[1700.0, 0.185 - k / 1e3], [1900.0, 0.177]],
                      "start": [1800.0, 0.18]} for k, t in enumerate(("grazing", "torus"))])
    fig.canvas.draw()
    labels = _legend_texts(ax)
    assert {"periodic-no-closure", "quasi-periodic", "grazing curve", "torus curve"} <= set(
        labels)
    legends = [a for a in [*ax.get_children(), *fig.legends]
               if isinstance(a, plots.plt.matplotlib.legend.Legend)]
    assert len(legends) == 1
    box, page = legends[0].get_window_extent(), fig.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1
    plots.plt.close(fig)

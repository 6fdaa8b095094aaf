"""The glottis fitted to a recording (issue 10 §3): inverse filtering, the target pulse, the
fit, and the check that simulating the answer gives back what was measured.

1. Frame-wise inverse filtering (:func:`casvoice.analysis.speech.speech_iaif`) recovers the
   flow: by default quasi-closed-phase analysis with exact integration (``method="qcp"``,
   ``lip=1``), which on the model's own radiated pressure gives the detector's OQ of the
   true flow within 0.01, where IAIF with the leaky integrator overestimated it by 0.13–0.3.
2. Polarity. A recovered flow's sign is decided by the flow derivative's peaks in IAIF; an
   inverse filter's ripple at the closures can fool that vote (measured on the model's own
   radiated pressure at 10 kHz, before the vote read a running median: 60–64 % of the
   frames voted wrongly). Here the model decides as well: the target
   pulse (:func:`casvoice.analysis.pulse_target.pulse_target`) is built from the flow and
   from its negative, and the one the start's orbit matches better (best affine map and
   alignment) is kept: a glottal pulse rises slowly and falls fast, and the model's does.
   The note says which, and by how much.
3. The fit (:func:`~.glottis_fit.fit_glottis`).
4. The check: the fitted parameters are simulated (accurate scheme, ``check_duration``
   seconds, the second half analysed) and their flow measured with the same detector
   (:func:`casvoice.analysis.voice_quality.simulation_voice_quality`): F0 and OQ against the
   recording's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..analysis.audio import Audio
from ..analysis.pulse_target import PulseTarget, pulse_target
from ..analysis.speech import speech_iaif
from ..analysis.voice_quality import simulation_voice_quality, voice_quality
from ..continuation.level_section import start_on_level
from ..continuation.orbit_sensitivity import orbit_sensitivity
from ..engines import simulate
from ..errors import DataFileError
from ..parameters import GlottisParameters
from .glottis_fit import (
    DEFAULT_FREE,
    FitWeights,
    GlottisFit,
    best_alignment,
    fit_glottis,
    mapped_pulse,
)

#: Acceptance of the check: F0 within 1 % and OQ within 0.05 of the recording's.
CHECK_F0_REL = 0.01
CHECK_OQ_ABS = 0.05


@dataclass
class RecordingFit:
    """audio : the :class:`~casvoice.analysis.audio.Audio`; iaif : the
    :class:`~casvoice.analysis.speech.SpeechIAIF`; target : the PulseTarget (times from the
    audio's start); fit : the :class:`~.glottis_fit.GlottisFit`; flipped : the target is the
    negative of IAIF's flow; check : {f0_hz, oq, f0_error_rel, oq_error, passed} of the
    fitted parameters' simulation (None if not run); notes : what was decided."""

    audio: Audio
    iaif: object
    target: PulseTarget
    fit: GlottisFit
    flipped: bool
    check: dict | None
    notes: list = field(default_factory=list)


def _targets(res, cycles, points):
    out, errors = {}, []
    for sign in (1.0, -1.0):
        flow = sign * res.flow
        try:
            vq = voice_quality(flow, res.fs, res.voicing)
            out[sign] = pulse_target(flow, res.fs, vq.instants, cycles, points)
        except DataFileError as exc:
            errors.append(str(exc))
    if not out:
        raise DataFileError(errors[0])
    return out


def choose_polarity(targets: dict, orbit) -> tuple[float, list]:
    """The sign (±1) whose target the ``orbit`` matches better, and a note."""
    rms = {}
    for sign, tg in targets.items():
        s = best_alignment(orbit, tg)
        rms[sign] = float(np.sqrt(np.mean((mapped_pulse(orbit, tg, s) - tg.shape) ** 2)))
    sign = min(rms, key=rms.get)
    if len(rms) == 1:
        return sign, [f"polarity: the {'negated' if sign < 0 else 'recovered'} flow (only it "
                      f"has {targets[sign].cycles} regular cycles)"]
    note = (f"polarity: the start's pulse matches the {'negated' if sign < 0 else 'recovered'} "
            f"flow (rms {rms[sign]:.3f} of the span, against {rms[-sign]:.3f})")
    return sign, [note]


def check_by_simulation(params: GlottisParameters, target: PulseTarget, dt: float = 2e-5,
                        duration: float = 0.5) -> dict:
    """F0 and the detector's OQ of ``params`` simulated (accurate scheme, ``duration`` s,
    the second half), against ``target``'s; ``passed`` when within :data:`CHECK_F0_REL`
    and :data:`CHECK_OQ_ABS`."""
    sim = simulate(params, duration=duration, dt=dt, scheme="accurate")
    vq = simulation_voice_quality(sim)
    if len(vq.instants) == 0:
        return {"f0_hz": None, "oq": None, "f0_error_rel": None, "oq_error": None,
                "passed": False}
    f0 = float(1.0 / np.median(vq.instants.period_s))
    oq = vq.median()["OQ"]
    f0_err = f0 / target.f0_hz - 1
    oq_err = None if (oq is None or target.oq is None) else oq - target.oq
    passed = abs(f0_err) <= CHECK_F0_REL and (oq_err is None or abs(oq_err) <= CHECK_OQ_ABS)
    return {"f0_hz": f0, "oq": oq, "f0_error_rel": f0_err, "oq_error": oq_err,
            "passed": bool(passed)}


def fit_recording(audio: Audio, params: GlottisParameters | None = None, free=DEFAULT_FREE,
                  *, cycles: int = 8, points: int = 100, weights: FitWeights | None = None,
                  dt: float = 2e-5, mean_flow: float | None = None, check: bool = True,
                  check_duration: float = 0.5, iaif_options: dict | None = None,
                  progress=None) -> RecordingFit:
    """Fit the glottis ``params`` (default the reference set) to the recording ``audio``
    (module text). iaif_options : passed to :func:`~casvoice.analysis.speech.speech_iaif`
    (vt_order, glottis_order, lip, method, fmin, fmax; default method "qcp", lip 1).
    Raises :class:`DataFileError` when no voiced frame or no ``cycles`` regular cycles are
    found. progress : optional ``progress(stage, detail)`` called at each stage ("inverse
    filtering", "start orbit", "fit", "check") and after each orbit evaluation of the fit
    (detail: the evaluation count and ½‖r‖²)."""
    def say(stage, detail=""):
        if progress is not None:
            progress(stage, detail)

    params = (params or GlottisParameters()).validated()
    say("inverse filtering", (iaif_options or {}).get("method", "qcp").upper())
    res = speech_iaif(audio.samples, audio.rate, **{"method": "qcp", "lip": 1.0,
                                                     **(iaif_options or {})})
    targets = _targets(res, cycles, points)
    say("start orbit", "the start's periodic orbit on the level section")
    x, level = start_on_level(params, dt)
    orbit = orbit_sensitivity(params, x, (), dt, level=level)
    sign, notes = choose_polarity(targets, orbit)
    tg = targets[sign]
    say("fit", "IPOPT on the orbit's pulse shape, F0 and OQ")
    fit = fit_glottis(tg, params, free, weights=weights, dt=dt, fs=res.fs, x_guess=orbit.x0,
                      level=level, mean_flow=mean_flow,
                      on_evaluation=None if progress is None else
                      (lambda n, cost: progress("fit", f"evaluation {n}, ½‖r‖² {cost:.4g}")))
    if check:
        say("check", f"simulating the fitted parameters for {check_duration:g} s")
    chk = check_by_simulation(fit.params, tg, dt, check_duration) if check else None
    flipped = (sign < 0) != res.flipped  # relative to the file's own polarity
    notes = list(audio.notes) + res.notes + notes + fit.notes
    return RecordingFit(audio, res, tg, fit, flipped, chk, notes)

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if (
    str(ROOT) not in sys.path
):  # derivations/ is not installed; the tests import it from the checkout
    sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session", autouse=True)
def _cache_dir(tmp_path_factory):
    """Compile into a per-session cache unless the caller chose one."""
    if "CASVOICE_CACHE" not in os.environ:
        os.environ["CASVOICE_CACHE"] = str(tmp_path_factory.mktemp("casvoice-cache"))
    yield


@pytest.fixture(scope="session")
def model_vowel():
    """0.5 s of feedforward/oe's radiated pressure (the exact derivative of the mouth flow)
    at 16 kHz, and the truth: F0 (Hz) and the detector's OQ of the glottal flow that made
    it. Feed-forward: that flow is the glottis alone with oe's lumped constants. Returns
    ``{"x", "fs", "f0", "oq", "mean_flow"}`` (mean_flow: the glottal flow's mean over the
    analysed half, m³/s)."""
    import numpy as np
    from scipy import signal

    from casvoice.analysis.voice_quality import simulation_voice_quality
    from casvoice.engines import simulate
    from casvoice.presets import get_preset

    model = get_preset("feedforward")
    sim = simulate(model, duration=0.6, scheme="accurate", progress=False)
    x = np.gradient(sim.mouth_flow, sim.dt)[int(round(0.1 / sim.dt)) :]
    y = signal.resample_poly(x, 8, 25)  # 50 kHz → 16 kHz
    glottis = simulate(model.parameters, duration=0.6, scheme="accurate", progress=False)
    vq = simulation_voice_quality(glottis)
    return {"x": 0.8 * y / np.max(np.abs(y)), "fs": 16000.0,
            "f0": 1 / float(np.median(vq.instants.period_s)), "oq": vq.median()["OQ"],
            "mean_flow": float(np.mean(glottis.flow[glottis.t > 0.3]))}

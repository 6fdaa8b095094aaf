"""The acoustic glottal instants and open quotient against the electroglottograph, per
recording and per analysis (IAIF or QCP, lip radiation 0.99 or 1): ``python
benchmarks/egg_scores.py [--json]``. The recordings are the EGG excerpts of tests/data (their
README gives the provenance); the EGG is the truth of contact (DECOM: closures and openings
from the dEGG peaks), the acoustic instants come from the inverse-filtered flow. Errors are
acoustic minus EGG, after the sound's delay to the microphone (estimated from the closures)."""

import json
import subprocess
import sys
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
RECORDINGS = {
    "aaaa02 (female /a/, ~200 Hz; mic ch 0, EGG ch 1)": DATA / "aaaa02_excerpt.wav",
    "s_egg_test (male, ~130 Hz glide; EGG ch 0, speech ch 1)": DATA / "s_egg_test_excerpt.wav",
}
ANALYSES = [("iaif", 0.99), ("iaif", 1.0), ("qcp", 0.99), ("qcp", 1.0)]


def score(path: Path, method: str, lip: float) -> dict:
    """``casvoice iaif`` on the recording (its EGG channel found by itself): the EGG's OQ
    and the acoustic errors against it."""
    out = subprocess.run([sys.executable, "-m", "casvoice", "iaif", str(path), "--method",
                          method, "--lip", str(lip), "--json"], capture_output=True, text=True,
                         check=True)
    egg = json.loads(out.stdout)["egg"]
    a = egg["acoustic_vs_egg"]
    return {"egg_oq": egg["oq"]["median"], "oq_error": a["oq_error"]["median"],
            "gci_error_ms": a["gci_error_ms"]["median_abs"],
            "goi_error_ms": a["goi_error_ms"]["median"], "matched_share": a["matched_share"]}


def main() -> None:
    rows = [{"recording": name, "method": m, "lip": lip, **score(path, m, lip)}
            for name, path in RECORDINGS.items() for m, lip in ANALYSES]
    if "--json" in sys.argv:
        print(json.dumps(rows, indent=1))
        return
    print(f"{'recording':58s} {'method':6s} {'lip':>4s} {'EGG OQ':>7s} {'OQ err':>7s} "
          f"{'|GCI| ms':>8s} {'GOI ms':>7s} {'matched':>7s}")
    for r in rows:
        print(f"{r['recording']:58s} {r['method']:6s} {r['lip']:4.2f} {r['egg_oq']:7.3f} "
              f"{r['oq_error']:+7.3f} {r['gci_error_ms']:8.3f} {r['goi_error_ms']:+7.2f} "
              f"{r['matched_share']:7.0%}")


if __name__ == "__main__":
    main()

"""A property of ``casvoice iaif FILE.wav`` over random bytes, random WAV headers and random
option values, called in-process (``casvoice.cli.main``): the exit status is 0, 2 or 3 and
nothing else (no exception escapes), and no file but the named outputs changes; with exit 2
nothing at all is written.

The files are tiny (at most 0.5 s of samples) and the options keep a valid file fast (no
figure, rates up to 20 kHz)."""

import contextlib
import hashlib
import io
import struct
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_iaif_files import vowel

from casvoice.cli import main

#: 0.3 s of the synthetic vowel at 8 kHz as 16-bit samples, the data of the valid files.
VOICE = np.round(vowel(130.0, 8000.0, dur=0.3) * 32767).astype("<i2").tobytes()


def wav_bytes(fmt_tag, channels, rate, block_align, bits, data, riff_size=None, data_size=None):
    """A RIFF WAV file of these fields (sizes: the true ones unless given)."""
    fmt = struct.pack(
        "<HHIIHH", fmt_tag, channels, rate, rate * block_align & 0xFFFFFFFF, block_align, bits
    )
    body = b"WAVE" + b"fmt " + struct.pack("<I", 16) + fmt
    body += b"data" + struct.pack("<I", len(data) if data_size is None else data_size) + data
    size = len(body) if riff_size is None else riff_size
    return b"RIFF" + struct.pack("<I", size) + body


valid = st.just(wav_bytes(1, 1, 8000, 2, 16, VOICE))

headers = st.builds(
    wav_bytes,
    fmt_tag=st.sampled_from([1, 3, 0xFFFE, 0x55, 0]),
    channels=st.sampled_from([0, 1, 2, 3, 65535]),
    rate=st.sampled_from([0, 1, 100, 2000, 8000, 44100, 0xFFFFFFFF]),
    block_align=st.sampled_from([0, 1, 2, 3, 4, 6, 8]),
    bits=st.sampled_from([0, 8, 16, 24, 32, 64, 65535]),
    data=st.one_of(st.just(VOICE), st.binary(max_size=2000)),
    riff_size=st.one_of(st.none(), st.sampled_from([0, 8, 36, 0xFFFFFFFF])),
    data_size=st.one_of(st.none(), st.sampled_from([0, 1, 0xFFFFFFD4, 0xFFFFFFFF])),
)


@st.composite
def mutated(draw):
    """The valid file with some bytes overwritten, or cut short."""
    b = bytearray(draw(valid))
    for _ in range(draw(st.integers(0, 4))):
        b[draw(st.integers(0, 63))] = draw(st.integers(0, 255))
    return bytes(b[: draw(st.integers(0, len(b)))]) if draw(st.booleans()) else bytes(b)


files = st.one_of(st.binary(max_size=300), headers, mutated(), valid)

numbers = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e9", "1e-9"]),
    st.floats(-1.0, 25000.0).map(repr),
)
#: Any value of each option, bad ones mostly.
any_options = st.fixed_dictionaries(
    {},
    optional={
        "--channel": st.integers(-2, 4).map(str),
        "--start": numbers,
        "--end": numbers,
        "--fs": st.one_of(st.sampled_from(["4000", "8000", "10000", "16000", "20000"]), numbers),
        "--order": st.integers(-1, 70).map(str),
        "--glottis-order": st.integers(-1, 70).map(str),
        "--lip": numbers,
        "--method": st.sampled_from(["iaif", "qcp"]),
        "--fmin": numbers,
        "--fmax": numbers,
    },
)
#: Values a valid file is analysed with, so that the file layer is what is exercised.
good_options = st.fixed_dictionaries(
    {},
    optional={
        "--channel": st.sampled_from(["0", "1"]),
        "--start": st.sampled_from(["0", "0.05"]),
        "--end": st.sampled_from(["0.2", "0.3", "0.5"]),
        "--fs": st.sampled_from(["8000", "10000", "16000"]),
        "--order": st.integers(4, 24).map(str),
        "--lip": st.sampled_from(["0.95", "0.99", "1"]),
        "--method": st.sampled_from(["iaif", "qcp"]),
        "--fmin": st.sampled_from(["60", "90"]),
        "--fmax": st.sampled_from(["300", "500"]),
    },
)
options = st.one_of(st.just({}), good_options, any_options)
outputs = st.one_of(
    st.just({}),
    st.fixed_dictionaries(
        {},
        optional={
            "--out": st.sampled_from(["flow.npz", "sub/flow.npz", "flow.txt"]),
            "--flow-wav": st.sampled_from(["flow.wav", "rec.wav", "other.wav", "sub"]),
        },
    ),
)


def snapshot(folder: Path) -> dict:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        if p.is_file()
        else "folder"
        for p in folder.rglob("*")
    }


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=files, opts=options, outs=outputs, as_json=st.booleans())
def test_iaif_on_anything_exits_0_2_or_3_and_touches_only_its_outputs(data, opts, outs, as_json):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "rec.wav").write_bytes(data)
        (folder / "other.wav").write_bytes(b"someone else's file")
        (folder / "sub").mkdir()
        argv = ["iaif", str(folder / "rec.wav"), *(f"{k}={v}" for k, v in opts.items())]
        argv += [a for k, v in outs.items() for a in (k, str(folder / v))]
        argv += ["--json"] if as_json else []
        before = snapshot(folder)
        with (
            contextlib.redirect_stdout(io.StringIO()),
            contextlib.redirect_stderr(io.StringIO()) as err,
        ):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse's usage error: the CLI's exit 2
                code = exc.code
        assert code in (0, 2, 3), (argv, err.getvalue())
        after = snapshot(folder)
        named = {v for v in outs.values()}
        if code == 2:
            assert after == before, argv  # nothing written
        else:
            for name in set(before) | set(after):
                if name not in named:
                    assert after.get(name) == before.get(name), (name, argv)
            assert named <= set(after)

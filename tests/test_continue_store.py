"""``casvoice continue --out``: the branch file is a store that never loses or takes over a
file, and a rerun resumes it to the branch an unbroken run gives (issue 16 §1).

The branch is the glottis' orbit in p_sub from 320 to 260 Pa through its grazing (7 points);
"unbroken" is a run into a new file, "broken" one stopped after a few steps (--max-steps, or
its last line cut as a kill leaves it) and rerun."""

import json

import pytest

from casvoice.cli import main

RUN = ["continue", "--from", "320", "--to", "260"]


def run(capsys, *extra):
    code = main([*RUN, *extra, "--json"])
    captured = capsys.readouterr()
    return code, (json.loads(captured.out) if captured.out.strip() else None), captured.err


def stored_points(path):
    rows = [json.loads(line) for line in path.read_text().splitlines()[1:]]
    return [r for r in rows if r["record"] == "point"]


@pytest.fixture(scope="module")
def unbroken(tmp_path_factory):
    path = tmp_path_factory.mktemp("unbroken") / "b.jsonl"
    assert main([*RUN, "--out", str(path)]) == 0
    return path, stored_points(path)


def assert_same_branch(rows, reference, rtol=1e-8):
    assert [r["label"] for r in rows] == [r["label"] for r in reference]
    for a, b in zip(rows, reference):
        assert a["value"] == pytest.approx(b["value"], rel=rtol, abs=0)
        assert a["f0_hz"] == pytest.approx(b["f0_hz"], rel=rtol, abs=0)
        assert a["x"] == pytest.approx(b["x"], rel=rtol, abs=1e-12 * max(map(abs, b["x"])))


def test_a_stopped_branch_resumes_to_the_unbroken_one(capsys, tmp_path, unbroken):
    _, reference = unbroken
    out = tmp_path / "b.jsonl"
    code, res, err = run(capsys, "--out", str(out), "--max-steps", "2")
    assert code == 3 and "max_steps" in err and "kept" in err and res["resumed"] == 0
    assert len(stored_points(out)) == 3
    code, res, _ = run(capsys, "--out", str(out))
    assert code == 0 and res["stopped"] == "range" and res["resumed"] == 3
    assert_same_branch(stored_points(out), reference)
    assert [p["value"] for p in res["points"]] == [r["value"] for r in stored_points(out)]
    # the points read back print as the fresh ones do: the same fields, in the same order
    assert len({tuple(p) for p in res["points"]}) == 1
    assert [e["type"] for e in res["events"]] == ["grazing"]
    # a third run finds the branch complete: nothing computed, nothing written
    before = out.read_bytes()
    code, res, _ = run(capsys, "--out", str(out))
    assert code == 0 and res["resumed"] == len(reference) and out.read_bytes() == before


def test_a_killed_write_is_repaired_and_resumed(capsys, tmp_path, unbroken):
    """A kill mid-write leaves half a line: the rerun cuts it off (a warning), resumes from the
    last whole point and gives the unbroken branch."""
    path, reference = unbroken
    out = tmp_path / "b.jsonl"
    lines = path.read_bytes().split(b"\n")
    out.write_bytes(b"\n".join(lines[:4]) + b"\n" + lines[4][: len(lines[4]) // 2])
    with pytest.warns(RuntimeWarning, match="cut-off last line"):
        code, res, _ = run(capsys, "--out", str(out))
    assert code == 0 and res["resumed"] == 3
    assert_same_branch(stored_points(out), reference)


def test_another_end_shortens_or_extends_the_stored_branch(capsys, tmp_path, unbroken):
    path, reference = unbroken
    out = tmp_path / "b.jsonl"
    out.write_bytes(path.read_bytes())
    code, res, _ = run(capsys, "--out", str(out), "--to", "290")
    assert code == 0 and res["stopped"] == "range"
    assert [p["value"] for p in res["points"]] == [r["value"] for r in reference
                                                   if r["value"] >= 290]
    assert out.read_bytes() == path.read_bytes()  # the file keeps the whole branch
    code, res, _ = run(capsys, "--out", str(out), "--to", "250")
    assert code == 0 and res["points"][-1]["value"] == pytest.approx(250)
    values = [r["value"] for r in stored_points(out)]
    assert values[: len(reference)] == [r["value"] for r in reference]
    assert values[-1] == pytest.approx(250) and len(values) > len(reference)


@pytest.mark.parametrize("extra,msg", [
    (["--plot", "b.txt"], "--plot must name"),
    (["--set", "bogus=1"], "bogus"),
    (["--from", "330"], "different branch"),
    (["--ds", "nan"], "finite"),
    (["--max-steps", "0"], "--max-steps"),
])
def test_refused_arguments_leave_the_branch_file_as_it_was(capsys, tmp_path, monkeypatch,
                                                           unbroken, extra, msg):
    path, _ = unbroken
    out = tmp_path / "b.jsonl"
    out.write_bytes(path.read_bytes())
    monkeypatch.chdir(tmp_path)  # a relative --plot lands here, if anywhere
    argv = [*RUN, "--out", str(out)]
    if extra[0] == "--from":  # another start: another problem
        argv[argv.index("--from") + 1] = extra[1]
        extra = []
    code = main([*argv, *extra])
    assert code == 2 and msg in capsys.readouterr().err
    assert out.read_bytes() == path.read_bytes()


#: The header the release before ``continue --set PARAM=VALUE`` wrote for ``--assign k_H=700
#: --assign g=3.9e-4`` (copied from such a file): its key stays "assign".
OLD_ASSIGN_HEADER = {"model": "glottis", "preset": "glottis", "parameter": "p_sub",
                     "from": 320.0, "direction": -1, "assign": {"g": 0.00039, "k_H": 700.0},
                     "level": None, "ds": 0.05, "ds_max": 0.2}


def test_set_is_the_old_assign_and_resumes_its_files(capsys, tmp_path, unbroken):
    """``--set PARAM=VALUE`` fixes a parameter as ``--assign`` did (which is still taken, with
    a note): the same branch file, byte for byte, and a file written with ``--assign``
    resumes whole with ``--set``."""
    old, new = tmp_path / "old.jsonl", tmp_path / "new.jsonl"
    short = ["--to", "300"]
    code, res_old, err = run(capsys, *short, "--assign", "k_H=700", "--assign", "g=3.9e-4",
                             "--out", str(old))
    assert code == 0 and "note: --assign is now --set" in err
    assert json.loads(old.read_text().splitlines()[0])["meta"] == OLD_ASSIGN_HEADER
    code, res_new, err = run(capsys, *short, "--set", "k_H=700", "--set", "g=3.9e-4",
                             "--out", str(new))
    assert code == 0 and "note" not in err
    assert new.read_bytes() == old.read_bytes()
    assert res_new["points"] == res_old["points"] and len(res_new["points"]) >= 3
    # the parameters were applied: F0 at 320 Pa is not the default glottis' (by 0.7 Hz)
    _, reference = unbroken
    assert abs(res_new["points"][0]["f0_hz"] - reference[0]["f0_hz"]) > 0.5
    before = old.read_bytes()  # the old file, resumed with the new spelling (in another order)
    code, res, err = run(capsys, *short, "--set", "g=3.9e-4", "--set", "k_H=700", "--out",
                         str(old))
    assert code == 0 and "note" not in err and old.read_bytes() == before
    assert res["resumed"] == len(res_old["points"])
    for key in ("value", "f0_hz", "min_dW1", "label"):
        assert [p[key] for p in res["points"]] == [p[key] for p in res_old["points"]]


def test_files_that_are_not_this_branch_are_refused_untouched(capsys, tmp_path):
    sweep = tmp_path / "s.jsonl"
    sweep.write_text('{"format": "casvoice-sweep/1", "meta": {"task": "x"}}\n')
    old = tmp_path / "old.jsonl"  # a branch file of an older casvoice: rows, no header
    old.write_text('{"value": 320.0, "f0_hz": 101.9}\n')
    victim = tmp_path / "victim.jsonl"
    victim.write_text("precious\n")
    link = tmp_path / "link.jsonl"
    link.symlink_to(victim)
    for path, msg in ((sweep, "not a casvoice branch file"), (old, "not a casvoice branch file"),
                      (link, "symbolic link")):
        before = path.read_bytes()
        code, _, err = run(capsys, "--out", str(path))
        assert code == 2 and msg in err, err
        assert path.read_bytes() == before
    assert victim.read_text() == "precious\n"
    code, _, err = run(capsys, "--out", str(sweep), "--restart")  # not even with --restart
    assert code == 2 and "not a casvoice branch file" in err


def test_a_second_writer_is_refused_and_restart_starts_afresh(capsys, tmp_path, unbroken):
    from casvoice.continuation.branch_store import BranchStore

    path, reference = unbroken
    out = tmp_path / "b.jsonl"
    out.write_bytes(path.read_bytes())
    header = json.loads(path.read_text().splitlines()[0])
    with BranchStore(out, header["meta"]):
        code, _, err = run(capsys, "--out", str(out))
        assert code == 2 and "locked" in err
    # --restart on another problem's file of this kind: replaced by this one
    code, res, _ = run(capsys, "--out", str(out), "--restart", "--to", "300")
    assert code == 0 and res["resumed"] == 0
    assert [r["value"] for r in stored_points(out)] == [p["value"] for p in res["points"]]
    assert res["points"][-1]["value"] == pytest.approx(300)


@pytest.mark.slow
def test_a_tube_branch_resumes_to_the_unbroken_one(capsys, tmp_path):
    """The coupled model's branch (210 unknowns, the tract's scaled blocks, the section level
    and its re-arm threshold all from the store): stopped after one step and rerun, it gives
    the unbroken branch to 1e-8."""
    tube = ["continue", "--case", "set2", "--from", "0.24", "--to", "0.235"]
    whole, part = tmp_path / "whole.jsonl", tmp_path / "part.jsonl"
    assert main([*tube, "--out", str(whole)]) == 0
    assert main([*tube, "--out", str(part), "--max-steps", "1"]) == 3
    capsys.readouterr()
    assert main([*tube, "--out", str(part), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["resumed"] == 2 and res["stopped"] == "range"
    reference = stored_points(whole)
    assert len(reference) >= 3
    assert_same_branch(stored_points(part), reference)


def test_the_sweep_drawn_under_a_tube_branch_is_not_its_out(capsys, tmp_path):
    sweep = tmp_path / "s.jsonl"
    sweep.write_text('{"format": "casvoice-sweep/1", "meta": {"task": "x"}}\n')
    before = sweep.read_bytes()
    code = main(["continue", "--case", "set2", "--from", "0.24", "--to", "0.235", "--sweep",
                 str(sweep), "--out", str(sweep)])
    assert code == 2 and "is the input --sweep" in capsys.readouterr().err
    assert sweep.read_bytes() == before


def test_ctrl_c_keeps_the_points_exits_130_and_resumes(capsys, tmp_path, monkeypatch,
                                                      unbroken):
    """KeyboardInterrupt inside the corrector (as Ctrl-C lands there) after a few maps: the
    points found are kept, the exit status is 130, and a rerun gives the unbroken branch."""
    from casvoice.continuation import level_section

    _, reference = unbroken
    real, calls = level_section.level_map, []

    def interrupted(*args, **kwargs):
        calls.append(1)
        if len(calls) == 40:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    out = tmp_path / "b.jsonl"
    monkeypatch.setattr(level_section, "level_map", interrupted)
    code, res, err = run(capsys, "--out", str(out))
    assert code == 130 and "interrupted" in err and "rerun to resume" in err
    kept = stored_points(out)
    assert res["stopped"] == "interrupted" and 1 <= len(kept) < len(reference)
    monkeypatch.setattr(level_section, "level_map", real)
    code, res, _ = run(capsys, "--out", str(out))
    assert code == 0 and res["resumed"] == len(kept)
    assert_same_branch(stored_points(out), reference)


@pytest.mark.slow
def test_a_tube_branch_resumed_where_its_section_moved_is_the_unbroken_one(capsys,
                                                                            tmp_path):
    """Set 2 from 0.186 m moves its section past its torus (issue 19 item 4). Stopped by
    --max-steps at the point where it moved and rerun, it gives the unbroken branch: the
    same points (lengths to 1e-12 m, F0 to 1e-9) and end."""
    tube = ["continue", "--case", "set2", "--from", "0.186", "--to", "0.16", "--json"]

    def go(path, *extra):
        code = main([*tube, "--out", str(path), *extra])
        return code, json.loads(capsys.readouterr().out)

    code, whole = go(tmp_path / "whole.jsonl")
    assert code == 0 and "re-levelled" in whole["message"]
    rows = [r["restart"] for r in stored_points(tmp_path / "whole.jsonl") if r["restart"]]
    steps = [(r["steps"] + r["steps_before"], r["level"]) for r in rows]
    moved = next(s for (s, a), (_, b) in zip(steps, steps[1:]) if a != b)
    cut = tmp_path / "cut.jsonl"
    assert go(cut, "--max-steps", str(moved))[0] == 3
    code, resumed = go(cut)
    assert code == 0 and resumed["stopped"] == whole["stopped"] and resumed["resumed"] > 0
    assert len(resumed["points"]) == len(whole["points"])
    for a, b in zip(resumed["points"], whole["points"]):
        assert a["value"] == pytest.approx(b["value"], abs=1e-12)
        assert a["f0_hz"] == pytest.approx(b["f0_hz"], rel=1e-9)

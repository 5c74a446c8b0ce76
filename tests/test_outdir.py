"""Output folders: fosmc writes only into new folders or folders it made; nothing of the user's is touched."""

import json
import os
import stat

import pytest
from typer.testing import CliRunner

from fosmc import outdir
from fosmc.cli import app
from fosmc.experiments.executors import SerialExecutor
from fosmc.experiments.study import Study, run_study
from fosmc.config import parse_scenario

runner = CliRunner()
SCENARIO = '[time]\nfinal = 0.02\n'


def _tree(root):
    """{relative path: bytes or None for a folder}: everything under ``root``, to compare before and after."""
    out = {}
    for folder, dirs, files in os.walk(root):
        for d in dirs:
            out[os.path.relpath(os.path.join(folder, d), root)] = None
        for f in files:
            path = os.path.join(folder, f)
            with open(path, "rb") as fh:
                out[os.path.relpath(path, root)] = fh.read()
    return out


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO)
    return path


def _user_things(tmp_path):
    """A file and a folder holding someone's work."""
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "chapter1.tex").write_text("years of work")
    afile = tmp_path / "notes.txt"
    afile.write_text("mine")
    return thesis, afile


# ---------------------------------------------------------------------------- the module
def test_classification(tmp_path):
    thesis, afile = _user_things(tmp_path)
    assert outdir.check(tmp_path / "new" / "deeper", "simulate") == "new"
    (tmp_path / "empty").mkdir()
    assert outdir.check(tmp_path / "empty", "simulate") == "new"  # nothing in it can be lost
    for force in (False, True):
        with pytest.raises(outdir.OutputFolderError, match=r"thesis is a folder fosmc did not make.*even with --force"):
            outdir.check(thesis, "reproduce", force)
        with pytest.raises(outdir.OutputFolderError, match=r"notes.txt is an existing file"):
            outdir.check(afile, "simulate", force)
        with pytest.raises(outdir.OutputFolderError, match=r"notes.txt/x: .*notes.txt is a file, not a folder"):
            outdir.check(afile / "x", "simulate", force)
    made = outdir.claim(tmp_path / "mine", "study")
    assert outdir.read_marker(made)["kind"] == "study" and outdir.check(made, "study") == "ours"
    with pytest.raises(outdir.OutputFolderError, match="holds fosmc study output, not simulate output.*--force"):
        outdir.check(made, "simulate")
    assert outdir.check(made, "simulate", force=True) == "ours"
    assert _tree(thesis) == {"chapter1.tex": b"years of work"} and afile.read_text() == "mine"


def test_staging_and_publish_keep_the_umask_and_replace_only_fosmc_output(tmp_path):
    old_mask = os.umask(0o022)
    try:
        tmp = outdir.staging(tmp_path / "out", "reproduce")
        assert tmp.parent == tmp_path and tmp.name.startswith(".out.tmp-")
        (tmp / "table.md").write_text("new")
        final = outdir.publish(tmp, tmp_path / "out", "reproduce")
        assert stat.S_IMODE(final.stat().st_mode) == 0o755  # not mkdtemp's 0700
        assert json.loads((final / outdir.MARKER).read_text())["kind"] == "reproduce"
        # A second publish replaces fosmc's own folder as a whole, leaving no hidden folder behind.
        tmp = outdir.staging(tmp_path / "out", "reproduce")
        (tmp / "other.md").write_text("newer")
        outdir.publish(tmp, tmp_path / "out", "reproduce")
        assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [outdir.MARKER, "other.md"]
        assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    finally:
        os.umask(old_mask)
    # If the target became a user's folder while the command ran, publish refuses and keeps both.
    tmp = outdir.staging(tmp_path / "late", "simulate")
    (tmp_path / "late").mkdir()
    (tmp_path / "late" / "keep.txt").write_text("mine")
    with pytest.raises(outdir.OutputFolderError):
        outdir.publish(tmp, tmp_path / "late", "simulate")
    assert (tmp_path / "late" / "keep.txt").read_text() == "mine" and tmp.is_dir()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; the monkeypatched test covers it")
def test_read_only_parent_is_refused(tmp_path):  # pragma: no cover - CI runs as root here
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    with pytest.raises(outdir.OutputFolderError, match="not writable"):
        outdir.check(ro / "x", "simulate")


def test_read_only_parent_is_refused_as_any_user(tmp_path, monkeypatch, scenario):
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if os.fspath(p) == os.fspath(ro) else real(p, mode))
    with pytest.raises(outdir.OutputFolderError, match=r"`--out` .*ro/x: the folder .*ro is not writable"):
        outdir.check(ro / "x", "simulate")
    res = runner.invoke(app, ["simulate", str(scenario), "--out", str(ro / "x"), "--no-plot"])
    assert res.exit_code == 2 and "is not writable (permission denied)" in res.output and "Traceback" not in res.output


# ---------------------------------------------------------------------------- every command
def _commands(scenario, out, *extra):
    s = str(scenario)
    return {
        "simulate": ["simulate", s, "-c", "ntsmc", "--no-plot", "--out", str(out), *extra],
        "montecarlo": ["montecarlo", s, "-c", "ntsmc", "--runs", "2", "--executor", "serial", "--no-plot",
                       "--out", str(out), *extra],
        "sweep": ["sweep", s, "-c", "ntsmc", "--grid", "controller.alpha=0.3,0.6", "--executor", "serial",
                  "--no-plot", "--out", str(out), *extra],
        "reproduce": ["reproduce", "--scenario", s, "--workers", "1", "--out", str(out), *extra],
    }


@pytest.mark.parametrize("command", ["simulate", "montecarlo", "sweep", "reproduce"])
def test_no_command_touches_a_user_file_or_folder(tmp_path, scenario, command):
    thesis, afile = _user_things(tmp_path)
    before = _tree(tmp_path)
    for target in (thesis, afile, afile / "below"):
        for extra in ((), ("--force",)):
            res = runner.invoke(app, _commands(scenario, target, *extra)[command])
            assert res.exit_code == 2, res.output
            assert str(target) in res.output and "Traceback" not in res.output and "error:" in res.output
    assert _tree(tmp_path) == before  # not a byte changed, nothing added


def test_commands_replace_their_own_output_and_force_crosses_kinds(tmp_path, scenario):
    out = tmp_path / "out"
    assert runner.invoke(app, _commands(scenario, out)["simulate"]).exit_code == 0
    assert outdir.read_marker(out)["kind"] == "simulate"
    assert runner.invoke(app, _commands(scenario, out)["simulate"]).exit_code == 0  # its own kind: replaced
    res = runner.invoke(app, _commands(scenario, out)["montecarlo"])
    assert res.exit_code == 2 and "holds fosmc simulate output, not study output" in res.output
    res = runner.invoke(app, _commands(scenario, out, "--force")["montecarlo"])
    assert res.exit_code == 0, res.output
    names = {p.name for p in out.iterdir()}
    assert outdir.read_marker(out)["kind"] == "study" and "runs.csv" in names and "ntsmc.npz" not in names
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~_umask()


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_study_api_refuses_a_user_folder(tmp_path):
    thesis, _ = _user_things(tmp_path)
    study = Study(kind="montecarlo", scenario=parse_scenario({"time": {"final": 0.02}}), controllers=("ntsmc",), runs=1)
    with pytest.raises(outdir.OutputFolderError):
        run_study(study, thesis, SerialExecutor(), plot=False, force=True)
    assert _tree(thesis) == {"chapter1.tex": b"years of work"}


def test_animate_never_overwrites_a_user_file(tmp_path, scenario):
    out = tmp_path / "sim"
    assert runner.invoke(app, _commands(scenario, out)["simulate"]).exit_code == 0
    thesis = tmp_path / "thesis.gif"
    thesis.write_bytes(b"precious")
    res = runner.invoke(app, ["animate", str(out / "ntsmc"), "--out", str(thesis)])
    assert res.exit_code == 2 and "already exists outside a folder fosmc made" in res.output
    assert thesis.read_bytes() == b"precious"
    for _ in range(2):  # inside fosmc's own folder an earlier animation is replaced
        res = runner.invoke(app, ["animate", str(out / "ntsmc"), "--fps", "2"])
        assert res.exit_code == 0, res.output
    assert (out / "ntsmc.gif").read_bytes()[:6] == b"GIF89a"

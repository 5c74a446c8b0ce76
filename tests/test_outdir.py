"""Output folders: fosmc writes only into new folders or folders it made; nothing of the user's is touched."""

import json
import os
import stat

import pytest
from typer.testing import CliRunner

from fosmc import outdir
from fosmc.cli import app
from fosmc.experiments.engine.executors import SerialExecutor
from fosmc.experiments.engine.study import Study, run_study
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


# ---------------------------------------------------------------------------- issue 16 §3: checksums decide
# fosmc deletes or replaces only files its manifest (the marker) lists with their checksums. Each case
# plants a user's files, runs the command as a user would, and compares their sha256 before and after.
import hashlib  # noqa: E402
import shutil  # noqa: E402

STAGED = ("simulate", "reproduce", "regimes")  # the folder is replaced as a whole: refused if anything is foreign
STUDIES = ("montecarlo", "sweep")  # written in place: a foreign file is kept where it is


def _all_commands(scenario, out, *extra):
    commands = _commands(scenario, out, *extra)
    commands["reproduce"] = commands["reproduce"][:-len(extra) or None] + ["--no-animation", *extra] if extra \
        else commands["reproduce"] + ["--no-animation"]
    commands["regimes"] = ["regimes", "--out", str(out), "-s", str(scenario), "--grid", "2", "--draws", "0", "-j", "1",
                           *extra]
    return commands


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _plant(folder, names=("analysis.txt", "mine/a.txt")):
    """Write the user's files into ``folder``; return {path: sha256}."""
    planted = {}
    for name in names:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(f"the user's {name}: ".encode() + os.urandom(64))
        planted[path] = _sha(path)
    return planted


def _intact(planted):
    return all(path.is_file() and _sha(path) == sha for path, sha in planted.items())


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One folder of each command's output, made once (copied by each test)."""
    root = tmp_path_factory.mktemp("made")
    scenario = root / "s.toml"
    scenario.write_text(SCENARIO)
    out = {}
    for command in STAGED + STUDIES:
        res = runner.invoke(app, _all_commands(scenario, root / command)[command])
        assert res.exit_code == 0, res.output
        out[command] = root / command
    return scenario, out


def _copy(made, command, tmp_path, name="R"):
    target = tmp_path / name
    shutil.copytree(made[1][command], target)
    return target


@pytest.mark.parametrize("command", STAGED + STUDIES)
def test_a_rerun_keeps_the_files_a_user_added_to_an_output_folder(made, tmp_path, command):
    """Case 1: `simulate … --out R`, add R/analysis.txt and R/mine/a.txt, rerun (with and without --force)."""
    scenario = made[0]
    out = _copy(made, command, tmp_path)
    planted = _plant(out)
    for extra in ((), ("--force",)):
        res = runner.invoke(app, _all_commands(scenario, out, *extra)[command])
        assert "Traceback" not in res.output
        if command in STAGED:  # refused, naming both paths
            assert res.exit_code == 2, res.output
            assert "analysis.txt" in res.output and "mine/" in res.output and "did not write" in res.output
        else:  # the study resumes beside them, and says it kept them
            assert res.exit_code == 0, res.output
            assert "kept 2 path(s)" in res.output and "analysis.txt" in res.output
        assert _intact(planted)


@pytest.mark.parametrize("command", STAGED + STUDIES)
def test_an_edited_output_file_is_no_longer_fosmc_s(made, tmp_path, command):
    """A file fosmc wrote and the user then changed is the user's: its checksum no longer matches."""
    out = _copy(made, command, tmp_path)
    edited = out / ("metrics.json" if command == "simulate" else "report.md" if command == "reproduce"
                    else "regimes.md" if command == "regimes" else "summary.md")
    edited.write_text(edited.read_text() + "\nmy remark\n")
    planted = {edited: _sha(edited)}
    res = runner.invoke(app, _all_commands(made[0], out, "--force")[command])
    assert res.exit_code == 2 and edited.name in res.output and "Traceback" not in res.output, res.output
    assert _intact(planted)


def _forged_marker(folder, kind):
    (folder / outdir.MARKER).write_text(json.dumps({"format": "fosmc-output/1", "kind": kind}))


@pytest.mark.parametrize("how", ["copied", "forged", "forged with a wrong checksum"])
@pytest.mark.parametrize("command", STAGED + STUDIES)
def test_a_marker_in_a_users_folder_makes_nothing_of_theirs_fosmc_s(made, tmp_path, command, how):
    """Case 2 and 3: a user folder with thesis.txt and a copied or forged marker, with and without --force."""
    user = tmp_path / "U"
    user.mkdir()
    planted = _plant(user, ("thesis.txt",))
    kind = "study" if command in STUDIES else command
    if how == "copied":  # from fosmc's own output of another command (so --force is needed to cross kinds)
        source = made[1]["simulate" if command != "simulate" else "montecarlo"]
        shutil.copy(source / outdir.MARKER, user / outdir.MARKER)
    else:
        _forged_marker(user, kind)
        if how == "forged with a wrong checksum":
            marker = json.loads((user / outdir.MARKER).read_text())
            marker["files"] = {"thesis.txt": "0" * 64}
            (user / outdir.MARKER).write_text(json.dumps(marker))
    for extra in ((), ("--force",)):
        res = runner.invoke(app, _all_commands(made[0], user, *extra)[command])
        assert "Traceback" not in res.output
        crossing = how == "copied" and not extra
        if command in STAGED or crossing:
            assert res.exit_code == 2, res.output
            assert ("thesis.txt" in res.output) or crossing, res.output
        else:  # a study writes beside it and keeps it
            assert res.exit_code == 0, res.output
        assert _intact(planted)


def test_simulate_force_over_a_study_folder_keeps_the_users_file_and_the_study(made, tmp_path):
    """Case 3: `simulate --out U --force` over a folder marked as a study that also holds thesis.txt."""
    study = _copy(made, "montecarlo", tmp_path, "U")
    planted = _plant(study, ("thesis.txt",))
    before = _tree(study)
    res = runner.invoke(app, _all_commands(made[0], study, "--force")["simulate"])
    assert res.exit_code == 2 and "thesis.txt" in res.output and "Traceback" not in res.output, res.output
    assert _intact(planted) and _tree(study) == before  # refused before anything was touched
    (study / "thesis.txt").unlink()  # without the user's file, --force replaces fosmc's study as a whole
    res = runner.invoke(app, _all_commands(made[0], study, "--force")["simulate"])
    assert res.exit_code == 0 and outdir.read_marker(study)["kind"] == "simulate", res.output


def test_force_across_kinds_deletes_only_what_the_manifest_proves(made, tmp_path):
    """`montecarlo --force` over fosmc's simulate output that also holds a user's file: only fosmc's go."""
    out = _copy(made, "simulate", tmp_path)
    planted = _plant(out)
    res = runner.invoke(app, _all_commands(made[0], out, "--force")["montecarlo"])
    assert res.exit_code == 0, res.output
    names = {p.name for p in out.iterdir()}
    assert "ntsmc.npz" not in names and "runs.csv" in names and _intact(planted)


def test_the_manifest_lists_every_file_with_its_checksum(made):
    for command, folder in made[1].items():
        marker = outdir.read_marker(folder)
        files = {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()} - {outdir.MARKER}
        assert set(marker["files"]) == files, command
        assert all(_sha(folder / rel) == sha for rel, sha in marker["files"].items())
        assert outdir.foreign(folder) == []


def test_animate_replaces_only_an_animation_fosmc_wrote(made, tmp_path):
    out = _copy(made, "simulate", tmp_path)
    args = ["animate", str(out / "ntsmc"), "--fps", "2"]
    assert runner.invoke(app, args).exit_code == 0
    assert outdir.Ledger(out).owns("ntsmc.gif")  # recorded: a later animate or simulate may replace it
    assert runner.invoke(app, args).exit_code == 0
    gif = out / "ntsmc.gif"
    gif.write_bytes(gif.read_bytes() + b"edited")  # now the user's
    planted = {gif: _sha(gif)}
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "not a file fosmc wrote" in res.output
    planted.update(_plant(out, ("mine.gif",)))
    res = runner.invoke(app, args + ["--out", str(out / "mine.gif")])
    assert res.exit_code == 2 and _intact(planted)
    user = tmp_path / "U"  # a copied marker in a user's folder
    user.mkdir()
    shutil.copy(out / outdir.MARKER, user / outdir.MARKER)
    planted.update(_plant(user, ("thesis.gif",)))
    res = runner.invoke(app, args + ["--out", str(user / "thesis.gif")])
    assert res.exit_code == 2 and _intact(planted) and not list(user.glob(".*fosmc-tmp"))


def test_a_file_that_appears_while_publishing_is_kept(tmp_path):
    """publish empties the old folder file by file: a file that arrived after the check stays, and is said."""
    out = tmp_path / "out"
    outdir.publish(outdir.staging(out, "simulate"), out, "simulate")
    tmp = outdir.staging(out, "simulate")
    real = outdir.check

    def late_arrival(*args, **kwargs):
        state = real(*args, **kwargs)
        (out / "late.txt").write_text("mine")
        return state

    outdir.check = late_arrival
    try:
        with pytest.warns(UserWarning, match="late.txt"):
            outdir.publish(tmp, out, "simulate")
    finally:
        outdir.check = real
    kept = [p for p in tmp_path.iterdir() if p.name.startswith(".out.old-")]
    assert len(kept) == 1 and (kept[0] / "late.txt").read_text() == "mine"


def test_plot_replaces_only_a_figure_fosmc_wrote(made, tmp_path):
    out = _copy(made, "simulate", tmp_path)
    args = ["plot", str(out / "ntsmc"), "--out", str(out / "again.png")]
    for _ in range(2):  # its own figure, recorded in the folder's manifest, is replaced
        res = runner.invoke(app, args)
        assert res.exit_code == 0, res.output
    assert outdir.Ledger(out).owns("again.png") and outdir.foreign(out) == []
    planted = _plant(out, ("mine.png",))
    res = runner.invoke(app, ["plot", str(out / "ntsmc"), "--out", str(out / "mine.png")])
    assert res.exit_code == 2 and "not a file fosmc wrote" in res.output and _intact(planted)
    (out / "again.png").write_bytes(b"edited")
    planted[out / "again.png"] = _sha(out / "again.png")
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and _intact(planted) and not list(out.glob(".*fosmc-tmp"))

"""Hand fuzz of command-line options: --out paths (files, user folders, links, /, ...), --grid specs, study
options. Usage: python tests/fuzz_by_hand/options.py [WORKDIR]. Checks no traceback and that the user's file
and folder are untouched (printed at the end)."""
import os, itertools, collections, traceback, random, sys, tempfile
from typer.testing import CliRunner
from fosmc.cli import app
def main():
    r = CliRunner(); c = collections.Counter(); bad = []
    work = sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp(prefix="fosmc-options-"); os.makedirs(work, exist_ok=True); os.chdir(work)
    open("afile", "w").write("x"); os.makedirs("userdir", exist_ok=True); open("userdir/t", "w").write("t")
    if not os.path.lexists("link"): os.symlink("userdir", "link")
    if not os.path.lexists("dangling"): os.symlink("nowhere", "dangling")
    open("s.toml", "w").write("[time]\nfinal=0.02\n")
    outs = ["afile", "afile/x", "userdir", "link", "dangling", "", ".", "/", "/proc/x", "/dev/null", "new/deep/er", "[/x]", "a:b:3",
            "ünï", " ", "-", "..", "userdir/../new2"]
    grids = ["controller.alpha=0.2,0.5", "x", "=", "controller.alpha=", "controller.alpha=1:2", "controller.alpha=0:1:1000000000",
             "controller.alpha=nan:1:3", "controller=1", "controllers=1", "controller.A=1", "time.final=1e308", "seed=1,2",
             "controller.A.5=1", "controller.alpha=0.2,0.2", "uncertainty.mass=1", "reference.kind=paper,sinusoid",
             "controller.network.nodes=1:5000:2", "[/x]=1", "time.step=1e-300,0.001"]
    cmds = []
    for o in outs:
        cmds.append(["simulate", "s.toml", "-c", "ntsmc", "--no-plot", "--out", o])
        cmds.append(["montecarlo", "s.toml", "-c", "ntsmc", "--runs", "1", "--executor", "serial", "--no-plot", "--out", o])
        cmds.append(["reproduce", "--scenario", "s.toml", "--workers", "1", "--out", o])
    for g in grids:
        cmds.append(["sweep", "s.toml", "-c", "ntsmc", "--grid", g, "--executor", "serial", "--no-plot", "--out", "sw-" + str(abs(hash(g)))])
    for a in (["--runs", "0"], ["--runs", "-1"], ["--runs", "x"], ["--chunk-size", "0"], ["--chunk-size", "10000000000000000000000"],
              ["--seed", "-1"], ["--seed", str(2**70)], ["--workers", "0"], ["--executor", "bogus"], ["--dask-workers", "0"],
              ["--scheduler", "nothing"], ["-c", "pid"], ["-c", "ntsmc", "-c", "ntsmc"], ["--runs", "3", "--workers", "2", "--executor", "serial"]):
        cmds.append(["montecarlo", "s.toml", "--no-plot", "--out", "mc-a" + str(abs(hash(tuple(a)))), *a])
    for cmd in cmds:
        print("RUN", cmd, file=sys.stderr, flush=True)  # the last line names the culprit if the process is killed
        res = r.invoke(app, cmd)
        e = res.exception
        if e is not None and not isinstance(e, SystemExit):
            c["TRACEBACK"] += 1; bad.append((cmd, "".join(traceback.format_exception(e))[-500:]))
        else:
            c[res.exit_code] += 1
            if res.exit_code == 2 and res.output.count("error") < 1:
                bad.append((cmd, res.output[-300:]))
            if res.exit_code not in (0, 2):
                bad.append((cmd, res.output[-300:]))
    print(len(cmds), dict(c))
    for b in bad: print("---", b[0]); print(b[1])
    print(sorted(os.listdir(".")), os.listdir("userdir"), open("afile").read())

if __name__ == '__main__':
    main()

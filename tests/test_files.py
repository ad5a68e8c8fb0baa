"""The one writer and the folder lock (vservo.files), attacked as issue 28 did: another user
plants links in a shared output folder, claimants race for a stale lock, the lock file is a
device or a FIFO, the disk fills up or a file size limit is hit while saving.

Real processes throughout: the vservo command line, a second user (``nobody``, uid 65534) when
this runs as root, a small tmpfs when mounting is allowed, ``RLIMIT_FSIZE`` everywhere.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml
from sweep_helpers import sweep_data

from vservo import files
from vservo.experiments.config import ConfigError, load_yaml
from vservo.experiments.output import lock_folder
from vservo.files import LOCK_FILE, FileError, write_atomic
from vservo.simulation.results import RESULT_FILE, SUMMARY_FILE, Result

ROOT = os.geteuid() == 0
NOBODY = 65534


def _can_mount() -> bool:
    if not ROOT or not shutil.which("mount"):
        return False
    point = tempfile.mkdtemp(prefix="vservo-mount-probe-")
    try:
        ok = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", point], capture_output=True
        ).returncode
        if ok == 0:
            subprocess.run(["umount", point], check=True)
        return ok == 0
    finally:
        os.rmdir(point)


CAN_MOUNT = _can_mount()
needs_root = pytest.mark.skipif(not ROOT, reason="a second user needs root (setuid to nobody)")
needs_mount = pytest.mark.skipif(not CAN_MOUNT, reason="mounting a tmpfs is not allowed here")


@contextlib.contextmanager
def tmpfs(size_kib: int) -> Iterator[Path]:
    """A fresh tmpfs of ``size_kib`` KiB: a disk that really fills up."""
    point = Path(tempfile.mkdtemp(prefix="vservo-tmpfs-"))
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", point], check=True)
    try:
        yield point
    finally:
        subprocess.run(["umount", "-l", point], check=True)
        point.rmdir()


@pytest.fixture
def shared() -> Iterator[Path]:
    """A folder under /tmp that ``nobody`` can reach (pytest's tmp_path is root-only)."""
    folder = Path(tempfile.mkdtemp(prefix="vservo-shared-"))
    folder.chmod(0o755)
    try:
        yield folder
    finally:
        shutil.rmtree(folder)


def vservo(*args: str, cwd: Path, timeout: float = 300, **popen) -> subprocess.CompletedProcess:
    """``python -m vservo.cli ARGS`` in a fresh process."""
    return subprocess.run(
        [sys.executable, "-m", "vservo.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        **popen,
    )


def one_line_error(proc: subprocess.CompletedProcess) -> str:
    """The CLI contract for a problem: exit 2, one ``vservo: error:`` line, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vservo: error: "), proc.stderr
    return lines[0]


def run_config(folder: Path, duration: float = 0.5) -> Path:
    data, _ = load_yaml("paper_3r.yaml")
    data["simulation"]["duration"] = duration
    path = folder / "run.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    path.chmod(0o644)
    return path


def fsize_limit(nbytes: int):
    """A ``preexec_fn``: files this process writes cannot grow beyond ``nbytes`` (EFBIG)."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return limit


def snapshot(folder: Path) -> dict[str, tuple[bytes, int, int]]:
    """Every file under ``folder`` (links not followed): content, mode, mtime."""
    out = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not path.is_symlink():
            st = path.stat()
            out[str(path.relative_to(folder))] = (path.read_bytes(), st.st_mode, st.st_mtime_ns)
    return out


def written_through(before: dict[str, tuple[bytes, int, int]], vault: Path) -> int:
    """How many of the files in ``vault`` were changed, created or removed since ``before``."""
    after = snapshot(vault)
    return sum(before[k] != after[k] for k in set(before) & set(after)) + len(
        set(before) ^ set(after)
    )


def temporaries(folder: Path) -> list[str]:
    return [str(p) for p in folder.rglob("*") if files.is_temporary(p.name)]


# ------------------------------------------------------------------ the writer, in-process
def test_a_link_at_the_target_is_replaced_never_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim"
    victim.write_text("root's file")
    target = tmp_path / "out.txt"
    target.symlink_to(victim)
    write_atomic(target, "new")
    assert victim.read_text() == "root's file"
    assert not target.is_symlink() and target.read_text() == "new"


def test_a_name_planted_at_the_temporary_name_is_never_opened(tmp_path: Path, monkeypatch):
    victim = tmp_path / "victim"
    victim.write_text("root's file")
    tokens = iter(["0123456789abcdef", "fedcba9876543210"])
    monkeypatch.setattr(files.secrets, "token_hex", lambda n: next(tokens))
    (tmp_path / ".out.txt.0123456789abcdef.tmp").symlink_to(victim)  # guessed, planted
    write_atomic(tmp_path / "out.txt", "new")
    assert victim.read_text() == "root's file"
    assert (tmp_path / "out.txt").read_text() == "new"


def test_a_link_below_inside_is_refused_and_nothing_is_written(tmp_path: Path) -> None:
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "runs").symlink_to(elsewhere)
    with pytest.raises(FileError, match=r"runs: is a link, not a folder"):
        write_atomic(out / "runs" / "000000.json", "{}", inside=out)
    with pytest.raises(FileError, match=r"runs: is a link, not a folder"):
        Result({"t": np.zeros(3)}, {}).save(out / "runs" / "x", inside=out)
    assert list(elsewhere.iterdir()) == []


def test_temporary_names_carry_64_random_bits() -> None:
    names = {files._temporary_name("result.npz") for _ in range(1000)}
    assert len(names) == 1000
    assert all(files.is_temporary(n) and n.startswith(".result.npz.") for n in names)
    assert not files.is_temporary(".result.npz.tmp") and not files.is_temporary("a.tmp")


# ------------------------------------------------------------------ links by another user
ATTACK = """
for pair in "$@"; do
    path=${pair%%=*}
    if [ -d "$path" ] && [ ! -L "$path" ]; then
        mv "$path" "$path.moved"  # a folder of root's, renamed within the shared folder
    else
        rm -f "$path"
    fi
    ln -s "${pair#*=}" "$path"
done
"""


def plant(links: dict[Path, Path]) -> int:
    """As ``nobody`` (a shell: root's Python may be out of its reach): replace each path by a
    link to its target; how many links."""
    pairs = [f"{k}={v}" for k, v in links.items()]
    subprocess.run(
        ["/bin/sh", "-c", ATTACK, "attack", *pairs],
        user=NOBODY, group=NOBODY, extra_groups=[], check=True, timeout=60,
    )  # fmt: skip
    assert all(p.is_symlink() for p in links)
    return len(links)


def victims(root: Path, names: list[str]) -> dict[str, Path]:
    """Root-only files (and a folder) a link may point at."""
    vault = root / "vault"
    vault.mkdir(mode=0o700)
    paths = {}
    for name in names:
        paths[name] = vault / name.replace("/", "_")
        paths[name].write_text(f"root's {name}\n")
        paths[name].chmod(0o600)
    (vault / "dir").mkdir()
    (vault / "dir" / "000000.json").write_text("root's run file\n")
    return paths


@needs_root
def test_links_planted_by_another_user_are_never_written_through(shared: Path) -> None:
    """Issue 28 item 2: every output name of run, compare and sweep, plus the guessable
    temporary names of before, linked by ``nobody`` to root-only files; root reruns."""
    config = run_config(shared)
    run, comp, sweep = shared / "run", shared / "comp", shared / "sweep"
    for folder in (run, comp, sweep):
        folder.mkdir(mode=0o777)
        folder.chmod(0o777)  # a shared results folder the second user can write
    comparison = shared / "compare.yaml"
    comparison.write_text(
        yaml.safe_dump(
            {
                "base": str(config),
                "variants": {"a": {}, "b": {"kinematic_loop": {"params": {"K_k": 0.3}}}},
            }
        )
    )
    sweep_cfg = shared / "sweep.yaml"
    sweep_cfg.write_text(yaml.safe_dump(sweep_data(duration=0.2)))
    html = run / "replay.html"
    first = [
        vservo("run", str(config), "--out", str(run), "--plot", "--html", str(html), "--quiet",
               cwd=shared),
        vservo("compare", str(comparison), "--out", str(comp), "--quiet", cwd=shared),
        vservo("sweep", str(sweep_cfg), "--out", str(sweep), "--workers", "0", "--quiet",
               cwd=shared),
    ]  # fmt: skip
    assert [p.returncode for p in first] == [0, 0, 0], [p.stderr for p in first]

    run_names = [RESULT_FILE, SUMMARY_FILE, "fig1_image_plane.png", "fig2_errors.png",
                 "fig3_kinematic_estimates.png", "fig4_torques.png",
                 "fig5_jacobian_health.png", "replay.html", "replay.html.tmp"]  # fmt: skip
    comp_names = ["comparison.md", "metrics.csv", "metrics.json", "overlay.png"]
    sweep_names = ["sweep.json", "index.jsonl", "summary.md", "summary.json", "index.csv",
                   "index.csv.tmp",
                   "success_region.png", "rms_exy_box.png", "rms_exy_hist.png"]  # fmt: skip
    names = [f"run/{n}" for n in run_names] + [f"comp/{n}" for n in comp_names]
    names += [f"sweep/{n}" for n in sweep_names]
    targets = victims(shared, names)
    links = {shared / name: targets[name] for name in names}
    cases = plant(links)
    before = snapshot(shared / "vault")

    again = [
        vservo("run", str(config), "--out", str(run), "--plot", "--html", str(html),
               "--force", "--quiet", cwd=shared),
        vservo("compare", str(comparison), "--out", str(comp), "--force", "--quiet",
               cwd=shared),
        vservo("sweep", str(sweep_cfg), "--out", str(sweep), "--workers", "0", "--force",
               "--quiet", cwd=shared),
    ]  # fmt: skip
    through_outputs = written_through(before, shared / "vault")
    sys.stderr.write(f"links at outputs: {cases}, files written through: {through_outputs}\n")
    assert through_outputs == 0
    assert [p.returncode for p in again] == [0, 0, 0], [p.stderr for p in again]
    for name in names:
        path = shared / name
        if not name.endswith(".tmp"):
            assert path.is_file() and not path.is_symlink(), name  # the output, not a link
    Result.load(run)

    # a link where a sweep or a comparison keeps its folder of runs: refused in one line
    sweep_runs = {sweep / "runs": shared / "vault" / "dir", comp / "runs": shared / "vault"}
    cases += plant(sweep_runs)
    refused = [
        vservo("sweep", str(sweep_cfg), "--out", str(sweep), "--workers", "0", "--force",
               "--quiet", cwd=shared),
        vservo("sweep", str(sweep_cfg), "--out", str(sweep), "--workers", "0", "--quiet",
               cwd=shared),
        vservo("compare", str(comparison), "--out", str(comp), "--force", "--quiet",
               cwd=shared),
    ]  # fmt: skip
    through_folders = written_through(before, shared / "vault")
    sys.stderr.write(f"links at runs/: 2, files written through: {through_folders}\n")
    assert through_folders == 0
    for proc in refused:
        assert "is a link, not a folder" in one_line_error(proc)
    assert cases == len(names) + 2


# ------------------------------------------------------------------ the lock
CLAIMANTS = """
import os, random, sys, time
from pathlib import Path
from vservo.experiments.config import ConfigError
from vservo.experiments.output import lock_folder
root, dead, trials, claimants = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
unlink = os.unlink


def preempted_unlink(*args, **kwargs):  # as if the claimant lost its core just before
    time.sleep(random.uniform(0.0, 0.01))
    return unlink(*args, **kwargs)


os.unlink = preempted_unlink
double = 0
for trial in range(trials):
    out, flag = root / f"out{trial}", root / f"held{trial}"
    out.mkdir()
    (out / ".vservo.lock").write_text(dead + "\\n")
    go, start = os.pipe()
    kids = []
    for _ in range(claimants):
        pid = os.fork()
        if pid == 0:
            random.seed(os.getpid())
            os.close(start)
            os.read(go, 1)  # every claimant starts at once
            try:
                with lock_folder(out):
                    try:
                        os.mkdir(flag)  # exclusive: a second holder at the same time fails
                    except FileExistsError:
                        os._exit(3)
                    time.sleep(0.02)
                    os.rmdir(flag)
            except ConfigError:
                os._exit(1)
            os._exit(0)
        kids.append(pid)
    os.close(go)
    time.sleep(0.01)
    os.close(start)
    codes = [os.waitstatus_to_exitcode(os.waitpid(k, 0)[1]) for k in kids]
    assert set(codes) <= {0, 1, 3} and 0 in codes, codes
    double += 3 in codes
print(double)
"""


def test_a_stale_lock_is_taken_over_by_one_claimant_only(tmp_path: Path) -> None:
    """Issue 28 item 3 (library): a dead pid in the lock, six claimants released together,
    200 times; never two holders at once. Each unlink is delayed 0-10 ms (a claimant preempted
    between its look at the stale lock and its removal), so the race shows on a busy
    2-core machine too: before the fix two claimants held the folder in 199 of 200 trials."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    trials, claimants = 200, 6
    proc = subprocess.run(
        [sys.executable, "-c", CLAIMANTS, str(tmp_path), str(dead.pid), str(trials),
         str(claimants)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    double = int(proc.stdout)
    sys.stderr.write(
        f"stale-lock trials: {trials} x {claimants} claimants, trials with two holders: {double}\n"
    )
    assert double == 0


HOLDER = """
import sys, time
from pathlib import Path
from vservo.experiments.output import lock_folder
with lock_folder(Path(sys.argv[1])):
    print("held", flush=True)
    time.sleep(600)
"""


def test_four_runs_on_a_stale_lock_one_runs_and_the_others_are_told(tmp_path: Path) -> None:
    """Issue 28 item 3 (CLI): four ``vservo run --out`` started together on a dead pid's lock:
    one result, three refusals in one line; none lost silently."""
    config = run_config(tmp_path, duration=0.3)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for trial in range(2):
        out = tmp_path / f"out{trial}"
        out.mkdir()
        (out / LOCK_FILE).write_text(f"{dead.pid}\n")
        procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "vservo.cli",
                    "run",
                    str(config),
                    "--out",
                    str(out),
                    "--quiet",
                    "--set",
                    f"name=claimant{k}",
                ],
                cwd=tmp_path,
                stderr=subprocess.PIPE,
                text=True,
            )
            for k in range(4)
        ]
        results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
        assert sorted(code for code, _ in results) == [0, 2, 2, 2], results
        winner = next(k for k, (code, _) in enumerate(results) if code == 0)
        assert Result.load(out).summary["config"]["name"] == f"claimant{winner}"
        for code, err in results:
            if code == 2:
                assert "is writing into this folder" in err or "not empty" in err
        assert not (out / LOCK_FILE).exists()


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))  # the old reader: MemoryError


@pytest.mark.parametrize("kind", ["link to /dev/zero", "fifo", "link to a fifo", "folder"])
def test_a_planted_lock_file_is_refused_in_one_line(tmp_path: Path, kind: str) -> None:
    """Issue 28 item 4: the lock is never read through a link, from a FIFO or without bound."""
    out = tmp_path / "out"
    out.mkdir()
    lock = out / LOCK_FILE
    if kind == "link to /dev/zero":
        lock.symlink_to("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(lock)
    elif kind == "link to a fifo":
        os.mkfifo(tmp_path / "fifo")
        lock.symlink_to(tmp_path / "fifo")
    else:
        lock.mkdir()
    start = time.monotonic()
    proc = vservo(
        "run", str(run_config(tmp_path)), "--out", str(out), "--quiet", "--force",
        cwd=tmp_path, timeout=60, preexec_fn=_limit_memory,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )  # fmt: skip
    line = one_line_error(proc)
    assert str(lock) in line and "cannot write here" in line
    assert time.monotonic() - start < 30
    assert not (out / RESULT_FILE).exists()


def test_a_lock_file_with_other_names_is_refused(tmp_path: Path) -> None:
    """A hard link at the lock would make the claimant write its pid into another file."""
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim"
    victim.write_text("root's file\n")
    os.link(victim, out / LOCK_FILE)
    with pytest.raises(ConfigError, match="has other names"):
        with lock_folder(out):
            pass
    assert victim.read_text() == "root's file\n"


def test_the_lock_is_released_when_its_holder_is_killed(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, text=True, cwd=tmp_path
    )
    assert holder.stdout.readline() == "held\n"
    with pytest.raises(ConfigError, match=f"process {holder.pid} is writing into"):
        with lock_folder(out):
            pass
    holder.send_signal(signal.SIGKILL)
    holder.wait()
    with lock_folder(out):  # the kernel dropped the dead holder's lock
        assert (out / LOCK_FILE).read_text().split() == [str(os.getpid())]


# ------------------------------------------------------------------ full disk, size limit
SAVE = """
import sys, numpy as np
from vservo.simulation.results import Result
n, pad = int(sys.argv[2]), int(sys.argv[3])
t = np.arange(float(n))
Result({"t": t, "x": np.sin(t)}, {"run": "new", "pad": "p" * pad}).save(sys.argv[1])
"""


def save_in_child(folder: Path, n: int, pad: int, **popen) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", SAVE, str(folder), str(n), str(pad)],
        cwd=folder.parent,
        capture_output=True,
        text=True,
        timeout=120,
        **popen,
    )


def old_pair(folder: Path) -> dict[str, bytes]:
    t = np.arange(10.0)
    Result({"t": t, "x": np.cos(t)}, {"run": "old"}).save(folder)
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@pytest.mark.parametrize("which", ["result.npz", "summary.json"])
def test_a_size_limit_while_saving_keeps_the_previous_pair(tmp_path: Path, which: str) -> None:
    """EFBIG on either file (the archive, or a summary larger than the archive): the folder
    still holds the previous, consistent pair, and no temporary file. Fails if the save
    writes in place (no temporary and rename) or renames one file before the other is whole."""
    before = old_pair(tmp_path)
    n, pad = (200_000, 10) if which == RESULT_FILE else (10, 400_000)
    proc = save_in_child(tmp_path, n, pad, preexec_fn=fsize_limit(100_000))
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert f"{which}: cannot write: file too large" in last
    assert "partial file was removed, the previous result.npz, summary.json kept" in last
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert Result.load(tmp_path).summary["run"] == "old"


@needs_mount
def test_a_full_disk_while_saving_keeps_the_previous_pair(tmp_path: Path) -> None:
    """ENOSPC on a real, small disk, the archive fits and the larger summary does not."""
    with tmpfs(1024) as disk:
        folder = disk / "out"
        before = old_pair(folder)
        free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
        (disk / "filler").write_bytes(b"\0" * (free - 300_000))
        proc = save_in_child(folder, 10_000, 200_000)  # a 160 kB archive fits, then no room
        assert proc.returncode == 1
        assert "disk full" in proc.stderr.strip().splitlines()[-1]
        assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
        assert Result.load(folder).summary["run"] == "old"


@pytest.mark.parametrize("limit", ["tmpfs", "RLIMIT_FSIZE"])
def test_a_full_disk_during_a_forced_run_loses_nothing_and_says_so(
    tmp_path: Path, limit: str
) -> None:
    """Issue 28 item 9: ``vservo run --force`` over a result on a full disk: one line saying
    what was removed and kept, exit 2; the previous result still loads, whole."""
    if limit == "tmpfs" and not CAN_MOUNT:
        limit = "RLIMIT_FSIZE"  # the same check on a file size limit
    config = run_config(tmp_path, duration=0.3)
    with contextlib.ExitStack() as stack:
        disk = stack.enter_context(tmpfs(2048)) if limit == "tmpfs" else tmp_path
        out = disk / "out"
        assert (
            vservo("run", str(config), "--out", str(out), "--quiet", cwd=tmp_path).returncode == 0
        )
        before = {p.name: p.read_bytes() for p in out.iterdir()}
        popen = {}
        if limit == "tmpfs":
            free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
            (disk / "filler").write_bytes(b"\0" * (free - 8192))
        else:
            popen["preexec_fn"] = fsize_limit(4096)
        proc = vservo(
            "run", str(config), "--out", str(out), "--quiet", "--force", "--set",
            "simulation.duration=0.4", cwd=tmp_path, **popen,
        )  # fmt: skip
        line = one_line_error(proc)
        assert "result.npz: cannot write: " in line
        assert "the partial file was removed, the previous result.npz, summary.json kept" in line
        assert line.endswith("this run is not saved")
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
        assert Result.load(out).t[-1] == pytest.approx(0.3)


def test_a_sweep_stopped_by_a_size_limit_resumes_and_leaves_no_temporary(tmp_path: Path) -> None:
    """Issue 28 item 10: EFBIG mid-sweep stops it in one line without a temporary file; a
    temporary left by a killed writer is removed on resume; the resumed sweep is complete."""
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(sweep_data(duration=0.2)))
    out = tmp_path / "out"
    args = ("sweep", str(cfg), "--out", str(out), "--workers", "0", "--quiet", "--no-plot")
    stopped = vservo(*args, cwd=tmp_path, preexec_fn=fsize_limit(1024))
    assert "cannot write: file too large" in one_line_error(stopped)
    assert temporaries(out) == []
    killed = files._temporary_name("000001.json")  # as a writer killed mid-file leaves it
    (out / "runs").mkdir(exist_ok=True)
    (out / "runs" / killed).write_text('{"run_id": "0')
    (out / files._temporary_name("index.csv")).write_text("run_id,")
    resumed = vservo(*args, cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert temporaries(out) == []
    summary = json.loads((out / "summary.json").read_text())
    assert summary["finished"] == summary["runs"] == 4


def test_sweep_bookkeeping_is_never_read_from_a_fifo_a_device_or_through_a_link(
    tmp_path: Path,
) -> None:
    """A FIFO at ``index.jsonl`` stops a resume in one line instead of hanging it; a run file
    that links to ``/dev/zero`` is dropped (its run redone), not read without bound."""
    from vservo.experiments.sweep import load_sweep, run_sweep

    sw = load_sweep(sweep_data(duration=0.2), "<t>")
    out = tmp_path / "out"
    run_sweep(sw, out, workers=0, plot=False, max_runs=2)
    (out / "runs" / "000003.json").symlink_to("/dev/zero")
    os.rename(out / "index.jsonl", tmp_path / "index.jsonl")
    os.mkfifo(out / "index.jsonl")
    start = time.monotonic()
    with pytest.raises(FileError, match=r"index\.jsonl: not a regular file"):
        run_sweep(sw, out, workers=0, plot=False)
    assert time.monotonic() - start < 10
    (out / "index.jsonl").unlink()
    os.rename(tmp_path / "index.jsonl", out / "index.jsonl")
    report = run_sweep(sw, out, workers=0, plot=False)
    assert (report.skipped, report.ran) == (2, 2)
    assert not (out / "runs" / "000003.json").is_symlink()


# ------------------------------------------------------------------ --html, modes, --force
@needs_mount
def test_html_onto_a_folder_or_into_a_read_only_folder_is_one_line(tmp_path: Path) -> None:
    """Issue 28 item 9: no traceback, exit 2, nothing left behind."""
    result = tmp_path / "result"
    assert vservo("run", str(run_config(tmp_path, 0.2)), "--out", str(result), "--quiet",
                  cwd=tmp_path).returncode == 0  # fmt: skip
    (tmp_path / "a-folder.html").mkdir()
    onto_folder = vservo("replay", str(result), "--html", str(tmp_path / "a-folder.html"),
                         cwd=tmp_path)  # fmt: skip
    assert "a-folder.html: cannot replace: a folder is in the way" in one_line_error(onto_folder)
    assert list((tmp_path / "a-folder.html").iterdir()) == [] and temporaries(tmp_path) == []
    with tmpfs(64) as disk:
        subprocess.run(["mount", "-o", "remount,ro", disk], check=True)
        read_only = vservo("replay", str(result), "--html", str(disk / "r.html"), cwd=tmp_path)
        assert "r.html: cannot write: read-only file system" in one_line_error(read_only)
        assert list(disk.iterdir()) == []


def test_every_output_has_the_umask_mode_and_force_leaves_no_stale_figure(tmp_path: Path):
    """Issue 28 item 10: result.npz and summary.json were 0600, the figures and replay 0644:
    now every file gets 0666 less the umask. A ``--force`` rerun without plots removes the
    figures of the run it replaced."""
    config = run_config(tmp_path, 0.3)
    out = tmp_path / "out"
    first = vservo(
        "run", str(config), "--out", str(out), "--plot", "--html", str(out / "replay.html"),
        "--quiet", cwd=tmp_path, preexec_fn=lambda: os.umask(0o027),
    )  # fmt: skip
    assert first.returncode == 0, first.stderr
    modes = {p.name: p.stat().st_mode & 0o777 for p in out.iterdir()}
    assert {RESULT_FILE, SUMMARY_FILE, "fig1_image_plane.png", "replay.html"} <= set(modes)
    assert set(modes.values()) == {0o640}, modes
    second = vservo("run", str(config), "--out", str(out), "--force", "--quiet", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    assert sorted(p.name for p in out.glob("fig*.png")) == []
    assert (out / "replay.html").is_file()  # a file the run did not write stays


def test_a_failed_save_names_the_file_and_keeps_errno(tmp_path: Path) -> None:
    (tmp_path / "x").mkdir()
    with pytest.raises(FileError) as info:
        write_atomic(tmp_path / "x", b"data")
    assert info.value.errno == errno.EISDIR
    assert str(info.value).startswith(f"{tmp_path / 'x'}: cannot replace: a folder is in the way")
    assert temporaries(tmp_path) == []


def test_the_checksum_names_the_archive_it_belongs_to(tmp_path: Path) -> None:
    Result({"t": np.arange(3.0)}, {}).save(tmp_path)
    digest = hashlib.sha256((tmp_path / RESULT_FILE).read_bytes()).hexdigest()
    assert json.loads((tmp_path / SUMMARY_FILE).read_text())["result_sha256"] == digest

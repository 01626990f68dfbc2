"""Faults: runs killed while writing, writes that fail for lack of space, NaN/Inf maps.

A run is killed (SIGKILL, no clean-up) in a child process at the moment its output's temporary
file is about to replace the output, with that temporary file cut to half its size as a kill
mid-write leaves it: the output must be the old file (or none), never the cut one, and a rerun
must complete. A full disk is simulated twice: a writer that fails with ENOSPC part-way
(in-process), and a real ``RLIMIT_FSIZE`` on a child process, where the kernel refuses the
write itself.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiments.cli import main
from rotsim.dataset import load_map, make_map, save_map
from rotsim.io.dca1000 import write_capture

REPO = Path(__file__).resolve().parents[1]

# The child: a command-line run killed as its temporary file is about to become OUT/NAME.
KILLED_RUN = r"""
import os, signal, sys

target, argv = os.path.realpath(sys.argv[1]), sys.argv[2:]
real_replace = os.replace


def replace(src, dst, *args, **kwargs):
    if os.path.realpath(dst) == target:
        os.truncate(src, os.path.getsize(src) // 2)  # the data cut short, as mid-write
        os.kill(os.getpid(), signal.SIGKILL)
    return real_replace(src, dst, *args, **kwargs)


os.replace = replace
from experiments.cli import main

sys.exit(main(argv))
"""


def killed_run(target: Path, argv: list[str]) -> int:
    """Run ``rotsim ARGV`` in a child killed while it writes ``target``; its exit status."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "MPLBACKEND": "Agg"}
    proc = subprocess.run(
        [sys.executable, "-c", KILLED_RUN, str(target), *argv],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    return proc.returncode


def small_map(seed: int):
    rng = np.random.default_rng(seed)
    values = rng.exponential(1.0, (1, 40, 30))
    values[0, 18:22, 10:13] += 40.0  # one target, so the estimators find something
    return make_map(
        values,
        np.linspace(0.0, 180.0, 40),
        np.linspace(0.5, 15.0, 30),
        mode="reference",
        quantity="normalised magnitude",
        db=False,
    )


def hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_a_run_killed_while_writing_the_map_leaves_the_old_one(tmp_path):
    cfg = tmp_path / "radar.toml"
    cfg.write_text("[radar]\nframes = 6\nchirps = 4\nsamples = 64\n")
    rng = np.random.default_rng(1)
    caps = []
    for k in range(2):
        iq = rng.integers(-900, 900, (6, 4, 4, 64)) + 1j * rng.integers(-900, 900, (6, 4, 4, 64))
        caps.append(write_capture(tmp_path / f"cap{k}.bin", iq, layout="4lane"))
    out = tmp_path / "out"
    out.mkdir()
    target = out / "map.nc"
    opts = ["--config", str(cfg), "--quiet", "--out", str(target)]
    assert main(["process", str(caps[0]), *opts]) == 0
    old = target.read_bytes()

    status = killed_run(target, ["process", str(caps[1]), *opts])
    assert status == -signal.SIGKILL
    assert target.read_bytes() == old  # the old map, whole
    load_map(target)
    # what the kill left is hidden (a dot file) and cut short: no reader takes it for the map
    left = hidden(out)
    assert len(left) == 1 and left[0].startswith(".map.") and left[0].endswith(".nc")

    assert main(["process", str(caps[1]), *opts]) == 0  # the rerun completes
    new = load_map(target)
    assert target.read_bytes() != old
    assert np.isfinite(new.intensity.values).all()


def test_a_run_killed_while_writing_detections_leaves_none_then_the_old(tmp_path):
    maps = [save_map(small_map(k), tmp_path / f"map{k}.nc") for k in range(2)]
    out = tmp_path / "out"
    out.mkdir()
    csv = out / "detections.csv"
    # the first write ever, killed: no file at all
    assert killed_run(csv, ["estimate", str(maps[0]), "--out", str(csv)]) == -signal.SIGKILL
    assert not csv.exists()
    assert main(["estimate", str(maps[0]), "--out", str(csv)]) == 0
    old = csv.read_bytes()
    assert old.count(b"\n") >= 2  # a header and a detection
    # killed while writing the second map's table: the first one's, whole
    assert killed_run(csv, ["estimate", str(maps[1]), "--out", str(csv)]) == -signal.SIGKILL
    assert csv.read_bytes() == old
    assert main(["estimate", str(maps[1]), "--out", str(csv)]) == 0
    assert csv.stat().st_size > 0


@pytest.mark.slow  # three table3 runs of one case: about 50 s on 2 cores
def test_a_table3_run_killed_at_each_output_leaves_old_or_whole_files(tmp_path):
    out = tmp_path / "t3"
    argv = ["table3", "--cases", "e", "--frames", "40", "--workers", "1", "--out", str(out)]
    assert main([*argv, "--seed", "1"]) == 0
    old = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
    assert {"summary.json", "table3.csv", "detections.csv", "targets.csv"} <= set(old)
    # killed while it writes table3.csv: the outputs before it are new and whole, the rest old
    assert killed_run(out / "table3.csv", argv) == -signal.SIGKILL
    now = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
    assert set(now) == set(old)
    changed = {name for name in now if now[name] != old[name]}
    assert changed <= {"targets.csv", "detections.csv", "table3.csv"}
    assert "summary.json" not in changed
    json.loads(now["summary.json"])
    assert main(argv) == 0
    assert json.loads((out / "summary.json").read_text())["seed"] == 0


def test_a_full_disk_fails_with_a_clear_error_and_no_partial_file(tmp_path, monkeypatch, capsys):
    real = Path.write_bytes

    def full(self, data):
        real(self, bytes(data)[:100])  # part of it written, then the disk was full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))

    monkeypatch.setattr(Path, "write_bytes", full)
    target = tmp_path / "map.nc"
    with pytest.raises(OSError, match="could not write map.nc: No space left") as info:
        save_map(small_map(0), target)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    assert list(tmp_path.iterdir()) == []  # nothing: neither the map nor its temporary file

    # the command line: exit status 2 and one line naming the file
    cfg = tmp_path / "radar.toml"
    cfg.write_text("[radar]\nframes = 6\nchirps = 4\nsamples = 64\n")
    cap = write_capture(tmp_path / "cap.bin", np.ones((6, 4, 4, 64)), layout="4lane")
    argv = ["process", str(cap), "--config", str(cfg), "--quiet", "--out", str(target)]
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    line = f"rotsim process: error: could not write map.nc: No space left on device: {target}"
    assert err == [line]
    assert not target.exists() and hidden(tmp_path) == []


FILE_LIMIT = r"""
import resource, signal, sys

import numpy as np

from rotsim.dataset import make_map, save_map

signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a refused write returns EFBIG instead
ds = make_map(np.ones((4, 400, 300)), np.linspace(0, 180, 400), np.linspace(0, 15, 300),
              mode="reference", quantity="normalised magnitude", db=False)
resource.setrlimit(resource.RLIMIT_FSIZE, (65536, resource.RLIM_INFINITY))
try:
    save_map(ds, sys.argv[1])
except OSError as exc:
    print(type(exc).__name__, exc.errno, exc.filename, exc.strerror)
    sys.exit(3)
"""


def test_a_write_the_kernel_refuses_leaves_no_partial_file(tmp_path):
    target = tmp_path / "map.nc"
    proc = subprocess.run(
        [sys.executable, "-c", FILE_LIMIT, str(target)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 3, proc.stderr[-2000:]
    kind, code, name, *message = proc.stdout.split()
    assert (kind, int(code), name) == ("OSError", errno.EFBIG, str(target))
    assert " ".join(message) == "could not write map.nc: File too large"
    assert list(tmp_path.iterdir()) == []


def test_an_error_about_another_file_is_not_told_as_the_writes(tmp_path):
    from rotsim.atomic import atomic_path

    missing = tmp_path / "input.csv"
    with pytest.raises(FileNotFoundError) as info:
        with atomic_path(tmp_path / "out.csv") as tmp:
            tmp.write_text(missing.read_text())
    assert info.value.filename == str(missing)  # the input's error, unchanged
    assert list(tmp_path.iterdir()) == []

"""The built wheel installs into a fresh virtual environment and works there."""

from __future__ import annotations

import subprocess
import sys
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
GENERIC_NAMES = ("fap", "adapt", "render", "assets", "pipeline", "tests", "bench", "examples")


@pytest.mark.slow
def test_wheel_installs_and_runs(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "-w", str(dist), str(REPO)],
        check=True, capture_output=True,
    )
    wheels = list(dist.glob("mpeg4face-*.whl"))
    assert len(wheels) == 1
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(wheels[0])], check=True,
                   capture_output=True)
    site = Path(subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True).stdout.strip())
    for name in GENERIC_NAMES:
        assert not (site / name).exists(), f"{name} landed in site-packages"
    assert (site / "mpeg4face" / "fap" / "standard.py").is_file()
    assert (site / "mpeg4face" / "assets" / "generic_head" / "head.obj").is_file()
    exe = env_dir / "bin" / "mpeg4face"
    out = subprocess.run([str(exe), "--help"], check=True, capture_output=True, text=True,
                         cwd=tmp_path)
    assert "head" in out.stdout
    out = subprocess.run([str(exe), "head", "info", "--json"], check=True, capture_output=True,
                         text=True, cwd=tmp_path)
    assert '"ES0"' in out.stdout

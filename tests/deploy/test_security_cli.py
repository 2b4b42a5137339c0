"""`fsg security init DIR` (README "Security"): the installed `fsg` command writes a cell's
credentials, refuses to overwrite them without --force, and names a bad --cell."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

FSG = Path(sys.executable).with_name("fsg")  # the console script of this venv (pyproject's [project.scripts])


def fsg(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(FSG), *args], capture_output=True, text=True, timeout=120)


def test_fsg_security_init_writes_the_cells_files(tmp_path):
    out = tmp_path / "secrets"
    r = fsg("security", "init", str(out), "--cell", "cell7")
    assert r.returncode == 0, r.stderr
    printed = dict(line.split(": ", 1) for line in r.stdout.splitlines())
    for name in ("zenoh_credentials", "zenoh_inference", "zenoh_executor", "zenoh_cell", "router", "api_keys",
                 "api_keys_txt", "env"):
        assert Path(printed[name]).is_file(), name
        assert Path(printed[name]).stat().st_mode & 0o077 == 0, name  # the owner's only
    assert '"fsg/cell7/plans"' in (out / "router.json5").read_text()
    creds = (out / "zenoh_credentials").read_text()

    again = fsg("security", "init", str(out))
    assert again.returncode == 1 and "credentials exist already" in again.stderr and "--force" in again.stderr
    assert (out / "zenoh_credentials").read_text() == creds  # untouched

    forced = fsg("security", "init", str(out), "--force")
    assert forced.returncode == 0, forced.stderr
    assert (out / "zenoh_credentials").read_text() != creds  # new passwords


def test_a_bad_cell_name_is_named_and_writes_nothing(tmp_path):
    r = fsg("security", "init", str(tmp_path / "s"), "--cell", "cell/1")
    assert r.returncode == 2 and "--cell 'cell/1'" in r.stderr, r.stderr
    assert not (tmp_path / "s").exists()


def test_security_without_an_action_prints_its_help():
    r = fsg("security")
    assert r.returncode == 2 and "init" in r.stdout

"""The install files: one Debian package list and one install script, shared by the Makefile and
the Dockerfile (no Docker engine runs here, so the Dockerfile is checked by reading it), and the
stack check that `make test` runs first."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
INSTALL = ROOT / "install"
SCRIPT = INSTALL / "install-system-packages.sh"


def _packages() -> list[str]:
    lines = (INSTALL / "debian-packages.txt").read_text().splitlines()
    return [ln.split("#")[0].strip() for ln in lines if ln.split("#")[0].strip()]


def test_package_list_has_the_fenicsx_stack_of_debian_12():
    pkgs = _packages()
    for needed in ("python3-dolfinx-real", "python3-gmsh", "python3-mpi4py",
                   "python3-venv", "python3-h5py"):
        assert needed in pkgs
    assert len(pkgs) == len(set(pkgs))


def test_dockerfile_and_makefile_use_the_same_list_and_script():
    docker = (ROOT / "Dockerfile").read_text()
    make = (ROOT / "Makefile").read_text()
    assert re.search(r"^FROM debian:bookworm\s*$", docker, re.M)  # Debian 12: the same DOLFINx 0.5.2
    assert re.search(r"^COPY install/ install/\s*$", docker, re.M)
    assert re.search(r"^RUN bash install/install-system-packages.sh\b", docker, re.M)
    assert "bash install/install-system-packages.sh" in make
    # the script reads exactly that list by default, and neither file names packages of its own
    assert "debian-packages.txt" in SCRIPT.read_text()
    assert "apt-get install" not in docker and "apt-get install" not in make
    # the venv: Debian's interpreter with the system site packages, pip held by the constraints
    assert "SYSTEM_PYTHON ?= /usr/bin/python3" in make and "--system-site-packages" in make
    assert "-c install/constraints.txt" in make
    assert re.search(r"^numpy>=1\.24,<1\.25$", (INSTALL / "constraints.txt").read_text(), re.M)


def test_script_does_nothing_when_every_package_is_installed(tmp_path):
    installed = tmp_path / "list.txt"
    installed.write_text("# a comment\nbash\ncoreutils  # trailing comment\n")
    out = subprocess.run(["bash", str(SCRIPT), str(installed)], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout == "" and out.stderr == ""


def _fake_bin(tmp_path: Path, **scripts: str) -> dict:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, body in scripts.items():
        f = bin_dir / name
        f.write_text("#!/bin/sh\n" + textwrap.dedent(body))
        f.chmod(0o755)
    return {**os.environ, "PATH": f"{bin_dir}:{os.environ['PATH']}"}


def test_a_package_that_cannot_be_installed_is_named_in_one_line(tmp_path):
    listed = tmp_path / "list.txt"
    listed.write_text("bash\nno-such-package-xyz\n")
    env = _fake_bin(tmp_path, id='[ "$1" = -u ] && echo 1000 || exec /usr/bin/id "$@"\n',
                    sudo="exit 1\n")  # not root; sudo refuses
    out = subprocess.run(["bash", str(SCRIPT), str(listed)], capture_output=True, text=True, env=env)
    assert out.returncode == 1
    err = out.stderr.strip().splitlines()
    assert len(err) == 1
    # the installed one (bash) is not named, the missing one is
    assert err[0].startswith("morphofold: could not install Debian packages no-such-package-xyz (apt-get: ")


def test_without_root_or_sudo_the_script_says_what_to_run(tmp_path):
    listed = tmp_path / "list.txt"
    listed.write_text("no-such-package-xyz\n")
    # a PATH of just the tools the script uses (so no sudo), with an `id` that says "not root"
    tools = tmp_path / "tools"
    tools.mkdir()
    for name in ("bash", "dpkg-query", "grep", "sed", "mktemp", "tail", "dirname", "rm", "env", "cat"):
        found = shutil.which(name)
        assert found, name
        (tools / name).symlink_to(found)
    (tools / "id").write_text('#!/bin/sh\n[ "$1" = -u ] && echo 1000\n')
    (tools / "id").chmod(0o755)
    out = subprocess.run([str(tools / "bash"), str(SCRIPT), str(listed)], capture_output=True, text=True,
                         env={"PATH": str(tools)})
    assert out.returncode == 1
    assert out.stderr.strip() == ("morphofold: missing Debian packages no-such-package-xyz and not root (no sudo): "
                                  "run 'apt-get install no-such-package-xyz' as root")


def test_stack_check_passes_here_and_names_a_missing_module():
    ok = subprocess.run([sys.executable, str(INSTALL / "check_stack.py")], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    blocked = textwrap.dedent(f"""
        import sys, runpy
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name == "pyvista":
                    raise ImportError("blocked for the test")
        sys.meta_path.insert(0, Block())
        sys.argv = ["check_stack.py"]
        runpy.run_path({str(INSTALL / "check_stack.py")!r}, run_name="__main__")
    """)
    bad = subprocess.run([sys.executable, "-c", blocked], capture_output=True, text=True)
    assert bad.returncode == 1
    lines = bad.stderr.strip().splitlines()
    assert len(lines) == 1 and "pyvista" in lines[0] and "dolfinx (" not in lines[0]


def test_docker_entrypoint_runs_a_demo_by_name_into_the_output_volume(tmp_path):
    env = _fake_bin(tmp_path, morphofold='echo "morphofold $*"\n')
    env["MORPHOFOLD_OUTPUT_ROOT"] = "/outputs"
    entry = str(INSTALL / "docker-entrypoint.sh")
    run = lambda *a: subprocess.run(["bash", entry, *a], capture_output=True, text=True, env=env).stdout.strip()  # noqa: E731
    assert run("demo", "wing_disc_ecm") == "morphofold demo wing_disc_ecm --out /outputs/wing_disc_ecm"
    assert run("demo") == "morphofold demo default --out /outputs/default"
    assert run("demo", "bilayer_curl", "--small") == "morphofold demo bilayer_curl --out /outputs/bilayer_curl --small"
    assert run("morphofold", "--help") == "morphofold --help"
    docker = (ROOT / "Dockerfile").read_text()
    assert 'CMD ["demo", "default"]' in docker

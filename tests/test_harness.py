"""The test harness: ``scripts/test`` and ``tests/real_blender/run`` name every tier as
passed, failed or not run, never call a tier that ran nothing passed, and under CI fail
where a tier did not run unless ``GILAYERS_ALLOW_MISSING_TIERS`` names it.

The runs here are cheap by construction: a tier's Python is hidden through
``GILAYERS_PYTHON_PATH`` (the folders searched for python3.13 / python3.11), the chroot
folder ``GILAYERS_SID_ROOT`` names cannot be created (so nothing is provisioned), and
the bpy tier that does run selects one small test of this file.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PYTHONS = {"5.3": "3.13", "4.5": "3.11"}
HERE = {(3, 13): "5.3", (3, 11): "4.5"}[sys.version_info[:2]]  # the bpy tier running this
OTHER = next(v for v in PYTHONS if v != HERE)
# One quick test of this file, which itself starts no harness run.
INNER = ["-k", "test_pytest_outcome_reads_the_junit_report"]


@pytest.fixture
def env(tmp_path):
    """An environment outside CI with no tier opt-outs and a chroot folder that cannot be made."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    clean = {k: v for k, v in os.environ.items()
             if k not in ("CI", "BLENDER") and not k.startswith("GILAYERS_")}
    clean["GILAYERS_SID_ROOT"] = str(blocker / "sid-root")
    clean["GILAYERS_SKIP_LINT"] = "1"  # the tiers' outcomes here, whatever ruff thinks of the working tree
    return clean


def python_dir(tmp_path, versions):
    """A folder holding python3.X links for the given Blender versions' Pythons (this one's only)."""
    folder = tmp_path / ("python-" + "-".join(versions) if versions else "no-python")
    folder.mkdir()
    for version in versions:
        assert version == HERE
        (folder / f"python{PYTHONS[version]}").symlink_to(os.path.realpath(sys.executable))
    return str(folder)


def run(command, env, **extra):
    done = subprocess.run(command, cwd=ROOT, env={**env, **extra}, capture_output=True, text=True, timeout=300)
    lines = done.stdout.strip().splitlines()
    return done.returncode, lines[-1] if lines else "", done.stdout + done.stderr


def test_a_tier_whose_python_is_missing_is_not_run_never_passed(env, tmp_path):
    only_here = python_dir(tmp_path, [HERE])
    status, last, out = run(["scripts/test", "--tier", "bpy", *INNER], env, GILAYERS_PYTHON_PATH=only_here)
    assert status == 0, out
    assert last.startswith("== summary: ") and last.endswith(" | exit 0"), out
    assert f"bpy-{HERE} passed (1 passed)" in last, out
    assert f"bpy-{OTHER} not run (Python {PYTHONS[OTHER]} not found" in last, out
    assert "real_blender not run (not selected" in last, out
    assert f"bpy-{OTHER} passed" not in out

    # Under CI a tier that did not run fails the run, unless the opt-out names it.
    status, last, out = run(["scripts/test", "--tier", "bpy", *INNER], env, GILAYERS_PYTHON_PATH=only_here, CI="true")
    assert status == 1 and last.endswith(" | exit 1"), out
    assert f"bpy-{OTHER} not run (" in last and f"bpy-{HERE} passed" in last, out
    assert f'GILAYERS_ALLOW_MISSING_TIERS="bpy-{OTHER}"' in out
    status, last, out = run(["scripts/test", "--tier", "bpy", *INNER], env, GILAYERS_PYTHON_PATH=only_here, CI="true",
                            GILAYERS_ALLOW_MISSING_TIERS=f"bpy-{OTHER}")
    assert status == 0 and last.endswith(" | exit 0") and f"bpy-{OTHER} not run (" in last, out


def test_a_tier_where_no_test_runs_fails(env):
    # --blender alone picks the bpy tier of that version; a selection matching nothing
    # (pytest's exit status 5) is not a pass.
    status, last, out = run(["scripts/test", "--blender", HERE, "-k", "no_test_is_named_like_this"], env)
    assert status == 1, out
    assert f"bpy-{HERE} failed (no test ran: pytest exit 5" in last and last.endswith(" | exit 1"), out
    assert "real_blender not run (not selected" in last and "== real_blender" not in out, out


def test_ruff_runs_before_the_tiers_and_its_findings_fail_the_run(env):
    del env["GILAYERS_SKIP_LINT"]
    status, last, out = run(["scripts/test", "--blender", HERE, *INNER], env)
    assert out.index("== ruff: pyproject.toml's lint") < out.index(f"== bpy-{HERE}:"), out
    assert last.startswith("== summary: ruff ") and f"bpy-{HERE} passed (1 passed)" in last, out
    if last.startswith("== summary: ruff passed | "):
        assert status == 0 and last.endswith(" | exit 0"), out
    else:  # a working tree with findings: listed, named in one line, and the run fails
        assert last.startswith("== summary: ruff failed (") and status == 1, out
        assert len([line for line in out.splitlines() if line.startswith("scripts/test: error: ruff check failed")]) == 1


def test_no_tier_that_can_run_is_one_line_naming_what_to_install(env, tmp_path):
    status, last, out = run(["scripts/test", *INNER], env, GILAYERS_PYTHON_PATH=python_dir(tmp_path, []))
    assert status == 1, out
    (error,) = [line for line in out.splitlines() if line.startswith("scripts/test: error:")]
    assert "no selected tier could run" in error and "Python 3.13" in error and "Python 3.11" in error, out
    for tier in ("bpy-5.3", "bpy-4.5", "real_blender"):
        assert f"{tier} not run (" in last, out
    assert "passed" not in last and last.endswith(" | exit 1"), out


def test_real_tier_that_cannot_provision_fails_under_ci_unless_allowed(env):
    status, last, out = run(["tests/real_blender/run", *INNER], env, CI="true")
    assert status == 1, out
    assert last.startswith("== real Blender tier: not run ("), out
    assert "under CI it must run" in out and "SKIPPED" not in out, out
    if os.geteuid() == 0:  # as root it gets as far as the chroot folder
        assert "cannot create the chroot folder" in last, out

    for extra in ({"CI": "true", "GILAYERS_ALLOW_MISSING_TIERS": "real_blender"}, {}):
        status, last, out = run(["tests/real_blender/run", *INNER], env, **extra)
        assert status == 0 and last.startswith("== real Blender tier: not run ("), (extra, out)

    # The same through scripts/test: named in the summary, failing under CI.
    status, last, out = run(["scripts/test", "--tier", "blender", *INNER], env, CI="true")
    assert status == 1, out
    assert "real_blender not run (" in last and "bpy-5.3 not run (not selected" in last, out
    assert last.endswith(" | exit 1"), out


def test_bad_tier_options_are_refused_in_one_line(env):
    for args, extra, word in ((["--tier", "bpy", "--blender", "5.2"], {}, "5.2"),
                              (["--tier", "bpy"], {"GILAYERS_ALLOW_MISSING_TIERS": "real"}, "'real'")):
        status, last, out = run(["scripts/test", *args, *INNER], env, **extra)
        assert status == 2, out
        (line,) = out.strip().splitlines()
        assert word in line, out


def junit(tmp_path, name, source):
    """Run pytest on a one-file suite; return its exit status and its --junitxml report."""
    folder = tmp_path / name
    folder.mkdir()
    (folder / f"test_{name}.py").write_text(textwrap.dedent(source))
    report = folder / "report.xml"
    done = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", str(folder),
                           f"--junitxml={report}"], cwd=folder, capture_output=True, text=True, timeout=120)
    return done.returncode, report


def outcome(status, report, *strict):
    done = subprocess.run(["bash", "-c", 'source scripts/lib/env.sh && pytest_outcome "$@"', "-",
                           str(status), str(report), *strict],
                          cwd=ROOT, env={**os.environ, "VENV": sys.prefix}, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_pytest_outcome_reads_the_junit_report(tmp_path):
    status, mixed = junit(tmp_path, "mixed", """
        import pytest
        def test_a(): pass
        def test_b(): pass
        def test_c(): pytest.skip("no display here")
    """)
    assert status == 0
    assert outcome(status, mixed) == "passed (2 passed, 1 skipped; skipped test_c: no display here)"
    assert outcome(status, mixed, "strict").startswith("failed (2 passed, 1 skipped, and here every test must run")

    status, skipped = junit(tmp_path, "skipped", """
        import pytest
        pytest.skip("not in this runner", allow_module_level=True)
    """)
    assert status == 5
    assert outcome(status, skipped) == ("failed (no test ran: pytest exit 5, 0 passed, 1 skipped; "
                                        "skipped test_skipped: not in this runner)")

    status, failing = junit(tmp_path, "failing", """
        def test_a(): pass
        def test_b(): assert False
    """)
    assert status == 1 and outcome(status, failing) == "failed (pytest exit 1: 1 passed, 1 failed)"
    assert outcome(4, tmp_path / "absent.xml") == "failed (pytest exit 4, no test report)"

"""Build the installable GI Layers extension zip (run it through scripts/build-extension).

The zip is what Blender's "Install from Disk" takes: ``blender_manifest.toml`` at the
root, the ``gi_layers/`` package's files named by ``PACKAGE_ALLOWLIST`` beside it (its
modules and shaders: no tests, caches, build outputs or development tools, which live
in ``gilayers_dev/``), and ``wheels/`` with moderngl and glcontext for each platform
and Python version listed in ``requirements/extension-wheels.txt``. numpy is not bundled (Blender ships it), and
OpenImageIO neither: Blender's own copy is used, or ``gi_layers/core/openexr.py`` where it
is missing.

Wheels are downloaded once with pip into ``build/wheels/`` and every file is checked
against its pinned sha256 before it goes into a zip, so a build is the same bytes of
third-party code wherever it runs; later builds work offline from that cache. The zip
is assembled by Blender's own extension tool (``blender_ext.py build``, found in the
bpy install of the running Python), validated by it, and only then renamed into place.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PINS = ROOT / "requirements" / "extension-wheels.txt"
MANIFEST = ROOT / "blender_manifest.toml"
PACKAGE = ROOT / "gi_layers"
WHEEL_CACHE = ROOT / "build" / "wheels"
# What of the package goes into the zip, and all the zip may hold of it: a file (None),
# or a folder with the suffixes its files (at any depth) may have. Anything else in the
# package is left out of the build, and a zip holding anything else is refused.
PACKAGE_ALLOWLIST = {
    "__init__.py": None,  # register / unregister
    "cli.py": None,  # the gilayers command line
    "blender": (".py",),  # the Blender side: extraction, operators, panels, render hook, API
    "core": (".py",),  # the Blender-free core: camera, scene arrays, passes, ray tracing, EXR
    "shaders": (".glsl", ".vert", ".frag"),  # GLSL, loaded at run time
}
# Never in a zip, even inside an allowed folder: Python caches, dot-files, editor backups.
EXCLUDED_DIRS = {"__pycache__"}
EXCLUDED_SUFFIXES = (".pyc", ".pyo", ".orig", ".rej", "~")


class BuildError(Exception):
    """A build that cannot go on, with what to do about it."""


def blender_platform(wheel: str) -> str:
    """The Blender platform (``linux-x64``, ``macos-arm64``...) a wheel file is for.

    Wheel names end in ``-{python}-{abi}-{platform}.whl``; a platform tag may be a
    ``.``-joined set (``manylinux_2_17_x86_64.manylinux2014_x86_64``), all of one
    system and machine.
    """
    tags = wheel[: -len(".whl")].split("-")[-1].split(".")
    found = set()
    for tag in tags:
        system = ("linux" if tag.startswith(("manylinux", "musllinux", "linux")) else
                  "windows" if tag.startswith("win") else
                  "macos" if tag.startswith("macosx") else None)
        machine = ("x64" if tag.endswith(("x86_64", "amd64")) else
                   "arm64" if tag.endswith(("arm64", "aarch64")) else None)
        if system is None or machine is None:
            raise BuildError(f"wheel {wheel}: platform tag {tag!r} is not one GI Layers ships for")
        found.add(f"{system}-{machine}")
    if len(found) != 1:
        raise BuildError(f"wheel {wheel}: platform tags name several platforms ({', '.join(sorted(found))})")
    return found.pop()


def wheel_fields(wheel: str) -> dict:
    """Distribution, version, Python version (``3.13``) and platform of a wheel file."""
    parts = wheel[: -len(".whl")].split("-")
    if len(parts) not in (5, 6) or not parts[2].startswith("cp"):
        raise BuildError(f"{wheel} is not a CPython wheel file name (name-version-cpXY-abi-platform.whl)")
    python = parts[2][2:]
    return {"name": parts[0], "version": parts[1], "python": f"{python[0]}.{python[1:]}",
            "abi": parts[3], "platform_tags": parts[-1].split("."), "platform": blender_platform(wheel)}


def read_pins(path: Path = PINS) -> dict[str, str]:
    """``{wheel file name: sha256}`` from the pin file (``name  hash`` lines, ``#`` comments)."""
    pins = {}
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split()
        if len(fields) != 2 or not fields[0].endswith(".whl") or len(fields[1]) != 64:
            raise BuildError(f"{path}:{number}: expected '<wheel file name>  <sha256>', found {line!r}")
        wheel_fields(fields[0])
        pins[fields[0]] = fields[1].lower()
    if not pins:
        raise BuildError(f"{path} pins no wheels")
    return pins


def manifest_wheels(path: Path = MANIFEST) -> tuple[dict, list[str]]:
    """The parsed manifest and the wheel file names its ``wheels`` list holds."""
    manifest = tomllib.loads(path.read_text())
    wheels = []
    for entry in manifest.get("wheels", []):
        if not entry.startswith("./wheels/"):
            raise BuildError(f"{path}: wheel {entry!r} must lie under ./wheels/")
        wheels.append(entry[len("./wheels/"):])
    return manifest, wheels


def check_manifest_matches_pins(manifest: dict, listed: list[str], pins: dict[str, str]) -> None:
    """The manifest lists exactly the pinned wheels, and declares exactly their platforms."""
    unpinned = sorted(set(listed) - set(pins))
    unlisted = sorted(set(pins) - set(listed))
    if unpinned or unlisted:
        raise BuildError(
            f"{MANIFEST.name} and {PINS.relative_to(ROOT)} disagree:"
            + (f" listed but not pinned: {', '.join(unpinned)};" if unpinned else "")
            + (f" pinned but not listed: {', '.join(unlisted)};" if unlisted else "")
            + " list the same wheels in both")
    platforms = sorted({blender_platform(w) for w in pins})
    if sorted(manifest.get("platforms", [])) != platforms:
        raise BuildError(f"{MANIFEST.name} declares platforms {manifest.get('platforms')}, "
                         f"the pinned wheels cover {platforms}")


def sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _cached(wheel: str, digest: str, cache: Path) -> bool:
    path = cache / wheel
    if not path.is_file():
        return False
    if sha256(path) == digest:
        return True
    path.unlink()  # a damaged or substituted file: download it again
    return False


def fetch_wheels(pins: dict[str, str], cache: Path = WHEEL_CACHE, offline: bool = False, log=print) -> None:
    """Put every pinned wheel, hash-checked, into ``cache``, downloading what is missing.

    pip resolves each group of wheels (one Python version, one platform) for the
    pinned versions only (``--no-deps --only-binary``), into a temporary folder; a file
    that is not the pinned name, or whose hash differs, is refused.
    """
    missing = {w: d for w, d in pins.items() if not _cached(w, d, cache)}
    if not missing:
        return
    if offline:
        raise BuildError(f"--offline, and {len(missing)} pinned wheels are not in {cache}: "
                         + ", ".join(sorted(missing)))
    cache.mkdir(parents=True, exist_ok=True)
    groups = collections.defaultdict(list)
    for wheel in missing:
        f = wheel_fields(wheel)
        groups[(f["python"], f["abi"], tuple(f["platform_tags"]))].append(f"{f['name']}=={f['version']}")
    log(f"downloading {len(missing)} wheels into {cache}")
    for (python, abi, platform_tags), requirements in sorted(groups.items()):
        with tempfile.TemporaryDirectory(dir=cache, prefix=".download-") as tmp:
            command = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
                       "--no-input", "--no-deps", "--only-binary=:all:", "--implementation", "cp",
                       "--python-version", python, "--abi", abi, "--dest", tmp]
            for tag in platform_tags:
                command += ["--platform", tag]
            run = subprocess.run(command + requirements, capture_output=True, text=True)
            if run.returncode != 0:
                raise BuildError(f"pip could not download {', '.join(requirements)} for Python {python} "
                                 f"({', '.join(platform_tags)}); is PyPI reachable?\n{run.stderr.strip()}")
            for path in Path(tmp).iterdir():
                if path.name not in missing:
                    raise BuildError(f"pip downloaded {path.name}, which is not pinned in {PINS.name}")
                if sha256(path) != missing[path.name]:
                    raise BuildError(f"{path.name} does not have its pinned sha256 {missing[path.name]}: "
                                     "refusing it (a changed upload, or a corrupted download)")
                os.replace(path, cache / path.name)
    still = sorted(w for w in missing if not (cache / w).is_file())
    if still:
        raise BuildError(f"pip did not produce these pinned wheels: {', '.join(still)}")


def blender_ext_tool() -> tuple[Path, Path]:
    """Blender's extension command-line tool and its tags file, from the bpy install."""
    try:
        import bpy  # noqa: F401  (only to find its files)
    except ImportError as exc:
        raise BuildError(f"bpy is not importable ({exc}): run this through scripts/build-extension") from exc
    local = Path(bpy.utils.resource_path("LOCAL"))
    tool = next(local.glob("scripts/addons_core/bl_pkg/cli/blender_ext.py"), None)
    tags = local / "scripts" / "modules" / "_bpy_internal" / "extensions" / "tags.py"
    if tool is None or not tags.is_file():
        raise BuildError(f"Blender's extension tool (bl_pkg/cli/blender_ext.py) is not under {local}")
    return tool, tags


def allowed(name: str) -> bool:
    """Whether ``name`` (a path inside the package, ``/``-separated) is one the zip may hold."""
    parts = name.split("/")
    if any(part in EXCLUDED_DIRS or part.startswith(".") for part in parts) or name.endswith(EXCLUDED_SUFFIXES):
        return False
    if parts[0] not in PACKAGE_ALLOWLIST:
        return False
    suffixes = PACKAGE_ALLOWLIST[parts[0]]
    if suffixes is None:
        return len(parts) == 1
    return len(parts) > 1 and name.endswith(suffixes)


def package_files(package: Path = PACKAGE) -> list[str]:
    """The package's files that go into the zip (``/``-separated, relative to it)."""
    names = (path.relative_to(package).as_posix() for path in package.rglob("*") if path.is_file())
    return sorted(name for name in names if allowed(name))


def _manifest_for(text: str, wheels: list[str], platforms: list[str]) -> str:
    """The manifest with its ``platforms`` and ``wheels`` narrowed to one build's."""
    lines, out, skipping = text.splitlines(), [], False
    for line in lines:
        if skipping:
            skipping = not line.startswith("]")
            continue
        if line.startswith("platforms = "):
            out.append("platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]")
        elif line.startswith("wheels = ["):
            out.append("wheels = [")
            out += [f'  "./wheels/{w}",' for w in wheels]
            out.append("]")
            skipping = not line.rstrip().endswith("]")
        else:
            out.append(line)
    result = "\n".join(out) + "\n"
    parsed = tomllib.loads(result)
    if parsed.get("platforms") != platforms or parsed.get("wheels") != [f"./wheels/{w}" for w in wheels]:
        raise BuildError(f"could not narrow {MANIFEST.name} to {platforms}: keep 'platforms = [...]' on one "
                         "line and 'wheels = [' ... ']' each on their own lines")
    return result


def _tool(tool: Path, *args: str) -> str:
    run = subprocess.run([sys.executable, str(tool), *args], capture_output=True, text=True)
    if run.returncode != 0:
        raise BuildError(f"Blender's extension tool failed ({' '.join(args[:1])}):\n{run.stdout}{run.stderr}")
    return run.stdout


def check_zip(path: Path, wheels: list[str]) -> list[str]:
    """What the zip holds, refusing anything that is not the package's allowed files
    (``PACKAGE_ALLOWLIST``), its manifest or its wheels."""
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
    bad = [n for n in names if n != "blender_manifest.toml" and not n.startswith("wheels/")
           and not (allowed(n) or n.endswith("/") and PACKAGE_ALLOWLIST.get(n.split("/")[0]) is not None)]
    if bad:
        raise BuildError(f"{path.name} would hold files that do not belong in it: {', '.join(bad[:10])}")
    present = {n[len("wheels/"):] for n in names if n.startswith("wheels/")}
    if present != set(wheels):
        raise BuildError(f"{path.name} holds wheels {sorted(present)}, expected {sorted(wheels)}")
    for required in ("blender_manifest.toml", "__init__.py"):
        if required not in names:
            raise BuildError(f"{path.name} has no {required} at its root")
    return names


def build(out: Path, platforms: list[str] | None = None, offline: bool = False, log=print) -> dict:
    """Build (and validate) the zip at ``out``; return what went into it.

    ``platforms`` narrows the zip to some of the manifest's platforms (a smaller file
    for one machine, or a test); by default the zip holds every pinned wheel.
    """
    pins = read_pins()
    manifest, listed = manifest_wheels()
    check_manifest_matches_pins(manifest, listed, pins)
    declared = manifest["platforms"]
    platforms = sorted(platforms or declared)
    unknown = sorted(set(platforms) - set(declared))
    if unknown:
        raise BuildError(f"unknown platform(s) {', '.join(unknown)}; the manifest declares {', '.join(declared)}")
    wheels = [w for w in listed if blender_platform(w) in platforms]
    out = Path(out).resolve()
    if not out.parent.is_dir():
        raise BuildError(f"output folder {out.parent} does not exist")
    if out.suffix != ".zip":
        raise BuildError(f"output {out} must end in .zip")
    tool, tags = blender_ext_tool()
    fetch_wheels({w: pins[w] for w in wheels}, offline=offline, log=log)

    WHEEL_CACHE.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=WHEEL_CACHE.parent, prefix=".extension-stage-") as stage_dir:
        stage = Path(stage_dir) / "gi_layers"
        for name in package_files():
            (stage / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(PACKAGE / name, stage / name)
        (stage / "blender_manifest.toml").write_text(_manifest_for(MANIFEST.read_text(), wheels, platforms))
        (stage / "wheels").mkdir()
        for wheel in wheels:
            shutil.copyfile(WHEEL_CACHE / wheel, stage / "wheels" / wheel)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{out.stem}.partial-", suffix=".zip", dir=out.parent)
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            _tool(tool, "build", "--source-dir", str(stage), "--output-filepath", str(tmp), f"--valid-tags={tags}")
            validation = _tool(tool, "validate", str(tmp), f"--valid-tags={tags}").replace(str(tmp), str(out))
            names = check_zip(tmp, wheels)
            os.chmod(tmp, 0o644)
            os.replace(tmp, out)
        finally:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
    per_platform = {p: sorted(w for w in wheels if blender_platform(w) == p) for p in platforms}
    return {"path": str(out), "bytes": out.stat().st_size, "files": len(names),
            "wheels": per_platform, "validation": validation.strip()}


def main(argv=None) -> int:
    manifest = tomllib.loads(MANIFEST.read_text())
    default_out = ROOT / "build" / f"{manifest['id']}-{manifest['version']}.zip"
    parser = argparse.ArgumentParser(prog="scripts/build-extension", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=default_out, help=f"the zip to write (default: {default_out.relative_to(ROOT)})")
    parser.add_argument("--platform", action="append", dest="platforms", metavar="PLATFORM",
                        help="only this platform's wheels (repeatable; default: all of "
                             + ", ".join(manifest.get("platforms", [])) + ")")
    parser.add_argument("--offline", action="store_true", help="use only wheels already in build/wheels/")
    args = parser.parse_args(argv)
    try:
        result = build(args.out, args.platforms, args.offline)
    except BuildError as exc:
        print(f"build-extension: error: {exc}", file=sys.stderr)
        return 2
    print(result["validation"])
    print(f"{result['path']}: {result['bytes']:,} bytes, {result['files']} files")
    for platform, wheels in result["wheels"].items():
        print(f"  {platform}:")
        for wheel in wheels:
            print(f"    {wheel}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

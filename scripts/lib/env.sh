# Sourced by the scripts: project paths, a private Blender/Mesa environment,
# `ensure_venv VERSION`, which bootstraps build/venv-VERSION on first use, and the
# test tiers' shared rules (which tiers exist, when one may be left unrun, how a
# pytest run's outcome reads).
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
BUILD="$ROOT/build"
# Blender's user config and caches, and Mesa's shader cache, stay in the build folder.
export BLENDER_USER_RESOURCES="$BUILD/blender-user"
export XDG_CACHE_HOME="$BUILD/cache"
export XDG_CONFIG_HOME="$BUILD/config"
export MESA_SHADER_CACHE_DIR="$BUILD/cache/mesa"
export PYTHONDONTWRITEBYTECODE=1
mkdir -p "$BLENDER_USER_RESOURCES" "$XDG_CACHE_HOME" "$XDG_CONFIG_HOME" "$MESA_SHADER_CACHE_DIR"

SUPPORTED_BLENDERS="5.3 4.5"
DEFAULT_BLENDER=5.3
# The test tiers: the suite under each bpy wheel, then a real Blender binary.
TIERS="$(for v in $SUPPORTED_BLENDERS; do printf 'bpy-%s ' "$v"; done)real_blender"

python_for() {  # the Python each bpy wheel is built for
  case "$1" in
    5.3) echo 3.13 ;;
    4.5) echo 3.11 ;;
    *) echo "unsupported Blender version '$1' (supported: $SUPPORTED_BLENDERS)" >&2; return 1 ;;
  esac
}

# find_python 3.13 -> sets FOUND_PYTHON to a python3.13 that can make virtual
# environments, or FOUND_PYTHON="" and NO_PYTHON_WHY to why none was found. Searched:
# the folders of GILAYERS_PYTHON_PATH (colon-separated) when it is set, else PATH,
# ~/.local/bin and ~/.local/share/uv/python (uv python install), ~/.pyenv/versions,
# /usr/local/bin and /usr/bin.
find_python() {
  local want=$1 candidate dir home=${HOME:-/nonexistent} no_venv="" dirs=() candidates=()
  FOUND_PYTHON=""
  if [ -n "${GILAYERS_PYTHON_PATH+set}" ]; then
    IFS=: read -ra dirs <<< "$GILAYERS_PYTHON_PATH"
    for dir in "${dirs[@]}"; do [ -n "$dir" ] && candidates+=("$dir/python$want"); done
  else
    candidates=("$(command -v "python$want" 2>/dev/null)" "$home/.local/bin/python$want"
                "$home"/.local/share/uv/python/cpython-"$want".*/bin/"python$want"
                "$home"/.pyenv/versions/"$want".*/bin/"python$want"
                /usr/local/bin/"python$want" /usr/bin/"python$want")
  fi
  for candidate in "${candidates[@]}"; do
    [ -n "$candidate" ] && [ -x "$candidate" ] || continue
    if "$candidate" -c 'import venv, ensurepip' 2>/dev/null; then
      FOUND_PYTHON=$candidate; return 0
    fi
    "$candidate" -c 'import sys' 2>/dev/null && [ -z "$no_venv" ] && no_venv=$candidate
  done
  if [ -n "$no_venv" ]; then
    NO_PYTHON_WHY="Python $want at $no_venv cannot make virtual environments: install python$want-venv"
  elif [ -n "${GILAYERS_PYTHON_PATH+set}" ]; then
    NO_PYTHON_WHY="Python $want not found in GILAYERS_PYTHON_PATH='$GILAYERS_PYTHON_PATH'"
  else
    NO_PYTHON_WHY="Python $want not found: install your distribution's python$want and python$want-venv, or run 'uv python install $want' or 'pyenv install $want'"
  fi
  return 1
}

# Mesa's EGL + llvmpipe when no GL driver is present: installed with apt when root,
# else MISSING names the packages and it returns 1.
ensure_gl_libraries() {
  if ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1' && ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so.0\|libEGL_nvidia.so.0'; then
    return 0
  fi
  local pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri"
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "Installing Mesa EGL/llvmpipe: $pkgs" >&2
    DEBIAN_FRONTEND=noninteractive apt-get update -qq >&2 \
      && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs >&2 \
      || { echo "apt-get install $pkgs failed" >&2; return 1; }
  else
    MISSING="no EGL driver: install Mesa's EGL and llvmpipe (sudo apt-get install $pkgs)"
    echo "$MISSING" >&2
    return 1
  fi
}

# ensure_venv 5.3 -> sets VENV, creating it with requirements/bpy-5.3.txt if needed,
# and installing the lint tools of requirements/lint.txt into it (ensure_lint_tools).
# Returns 1 on failure; MISSING is then set where something must be installed first
# (that Blender's Python, an EGL driver) and empty where a step failed.
ensure_venv() {
  local version=$1 py lock stamp
  MISSING=""
  py=$(python_for "$version") || return 1
  VENV="$BUILD/venv-$version"
  lock="$ROOT/requirements/bpy-$version.txt"
  stamp="$VENV/.requirements.sha256"
  ensure_gl_libraries || return 1
  if ! find_python "$py"; then
    MISSING="$NO_PYTHON_WHY"
    echo "Blender $version needs Python $py. $MISSING" >&2
    return 1
  fi
  if [ -x "$VENV/bin/python" ] && [ -f "$stamp" ] && sha256sum --quiet -c "$stamp" 2>/dev/null; then
    ensure_lint_tools
    return
  fi
  echo "Setting up $VENV (Blender $version as a Python module, Python $py: $FOUND_PYTHON)..." >&2
  rm -rf "$VENV"
  "$FOUND_PYTHON" -m venv "$VENV" || { echo "$FOUND_PYTHON -m venv $VENV failed" >&2; return 1; }
  if ! "$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-input -r "$lock" >&2; then
    echo "pip install -r requirements/bpy-$version.txt failed in $VENV" >&2
    return 1
  fi
  (cd "$ROOT" && sha256sum "requirements/bpy-$version.txt") | sed "s#  requirements#  $ROOT/requirements#" > "$stamp"
  ensure_lint_tools
}

# ensure_lint_tools -> requirements/lint.txt (ruff) installed into $VENV, once per
# version of that file (its own stamp: a new ruff pin does not rebuild the venv).
ensure_lint_tools() {
  local stamp="$VENV/.lint-requirements.sha256"
  if [ -f "$stamp" ] && sha256sum --quiet -c "$stamp" 2>/dev/null; then
    return 0
  fi
  if ! "$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-input -r "$ROOT/requirements/lint.txt" >&2; then
    echo "pip install -r requirements/lint.txt failed in $VENV" >&2
    return 1
  fi
  sha256sum "$ROOT/requirements/lint.txt" > "$stamp"
}

# run_lint -> ruff check of the repository (pyproject.toml's rules) with $VENV's ruff;
# sets LINT to "passed", "failed (N findings, listed above)" or "failed (why)".
run_lint() {
  local output status found
  output=$(cd "$ROOT" && "$VENV/bin/python" -m ruff check --output-format concise . 2>&1)
  status=$?
  [ -z "$output" ] || printf '%s\n' "$output"
  found=$(printf '%s\n' "$output" | sed -n 's/^Found \([0-9]*\) errors\{0,1\}\..*/\1/p' | tail -1)
  case "$status" in
    0) LINT="passed" ;;
    1) LINT="failed (${found:-its} findings, listed above)" ;;
    *) LINT="failed (ruff exit $status)" ;;
  esac
}

in_ci() {  # CI=true (or any value but empty, false, 0, no)
  case "${CI:-}" in ""|false|False|FALSE|0|no) return 1 ;; *) return 0 ;; esac
}

check_allowed_missing() {  # GILAYERS_ALLOW_MISSING_TIERS names only tiers that exist
  local name
  for name in ${GILAYERS_ALLOW_MISSING_TIERS:-}; do
    case " $TIERS " in
      *" $name "*) ;;
      *) echo "GILAYERS_ALLOW_MISSING_TIERS: unknown tier '$name' (tiers: $TIERS)" >&2; return 1 ;;
    esac
  done
}

# may_go_unrun TIER: true where that tier may end without running: outside CI, or
# under CI when GILAYERS_ALLOW_MISSING_TIERS names it.
may_go_unrun() {
  in_ci || return 0
  case " ${GILAYERS_ALLOW_MISSING_TIERS:-} " in *" $1 "*) return 0 ;; esac
  return 1
}

# pytest_outcome STATUS JUNIT_XML [strict] -> "passed (N passed, M skipped)" or
# "failed (why)" from pytest's exit status and its --junitxml report, read with
# $VENV's Python. No test run (pytest's status 5, everything skipped or deselected)
# is a failure; with strict a skipped test is one too.
pytest_outcome() {
  "$VENV/bin/python" - "$@" <<'PY'
import re
import sys
import xml.etree.ElementTree as ET

status, path, strict = int(sys.argv[1]), sys.argv[2], sys.argv[3:] == ["strict"]
try:
    cases = list(ET.parse(path).getroot().iter("testcase"))
except (OSError, ET.ParseError):
    sys.exit(print(f"failed (pytest exit {status}, no test report)"))
passed = failed = 0
skips = []
for case in cases:
    if case.find("failure") is not None or case.find("error") is not None:
        failed += 1
    elif (skip := case.find("skipped")) is not None:
        why = skip.get("message", "")
        if why in ("", "collection skipped"):  # the reason is then in the text
            found = re.search(r"Skipped: (.*)'\)\s*$", skip.text or "")
            why = found.group(1) if found else (skip.text or why).strip()
        skips.append(f"{case.get('name')}: {why}")
    else:
        passed += 1
counts = ", ".join(f"{n} {word}" for n, word in ((passed, "passed"), (failed, "failed"), (len(skips), "skipped"))
                   if n or word == "passed")
skipped = f"; skipped {skips[0]}" + (f" and {len(skips) - 1} more" if len(skips) > 1 else "") if skips else ""
if passed + failed == 0:
    print(f"failed (no test ran: pytest exit {status}, {counts}{skipped})")
elif status != 0 or failed:
    print(f"failed (pytest exit {status}: {counts})")
elif strict and skips:
    print(f"failed ({counts}, and here every test must run{skipped})")
else:
    print(f"passed ({counts}{skipped})")
PY
}

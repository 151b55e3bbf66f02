#!/usr/bin/env bash
# The one set-up path of onejoc_ros (used by ./run, by the README commands and by CI).
#
# On a Debian machine with Python 3.11, cmake, make and a C/C++ compiler it makes, inside the repository:
#   .venv/                      the virtual environment, wheels from requirements.txt + constraints.txt
#   build/onejoc_interfaces/    the cmake build tree of the interfaces
#   install/                    the install prefix: onejoc_interfaces (rosidl), the ament index, the
#                               `ros2 run` wrappers lib/onejoc_ros/<executable>, and setup.bash
# and installs onejoc_ros editable into the venv. Each step is skipped when its stamp (a hash of its
# inputs) is unchanged, so a rerun with nothing to do takes well under a second.
#
# Usage: scripts/setup.sh [--quiet] [--force] [--relock]
#   --quiet   print nothing when there is nothing to do (./run uses this)
#   --force   redo every step
#   --relock  install requirements.txt without constraints.txt and rewrite constraints.txt from the result
# Environment: PYTHON (default: python3.11), JOBS (default: nproc).
set -Eeuo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PREFIX="$ROOT/install"
BUILD="$ROOT/build/onejoc_interfaces"
STAMPS="$VENV/.onejoc_stamps"
QUIET=0 FORCE=0 RELOCK=0
for arg in "$@"; do
  case "$arg" in
    --quiet) QUIET=1 ;;
    --force) FORCE=1 ;;
    --relock) RELOCK=1; FORCE=1 ;;
    -h|--help) sed -n '2,18p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "setup.sh: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
  esac
done

STEP="start"
STEP_LOG="$ROOT/build/setup-step.log"
fail() {
  local rc=$?
  if [[ $BASHPID != "$$" ]]; then exit "$rc"; fi  # in a subshell: let the main shell report it once
  echo "setup.sh: FAILED in step '$STEP' (exit $rc)" >&2
  if [[ -s "$STEP_LOG" ]]; then
    echo "---- last lines of $STEP_LOG ----" >&2
    tail -n 40 "$STEP_LOG" >&2
  fi
  exit "$rc"
}
trap fail ERR

say() { if [[ $QUIET == 0 ]]; then echo "setup.sh: $*"; fi; }
# Steps that do work always announce themselves (on stderr under --quiet, so ./run's stdout stays clean).
STEP_START=$SECONDS
step() {
  STEP="$1"
  STEP_START=$SECONDS
  if [[ $QUIET == 0 ]]; then echo "setup.sh: [$STEP] $2"; else echo "setup.sh: [$STEP] $2" >&2; fi
}
step_done() {  # step_done NAME: how long the work since the last `step` took
  if [[ $QUIET == 0 ]]; then echo "setup.sh: [$1] done in $((SECONDS - STEP_START)) s"; fi
}
# run CMD...: run it with its output in the step log (shown on failure); verbose unless --quiet.
run() {
  if [[ $QUIET == 0 ]]; then "$@" 2>&1 | tee -a "$STEP_LOG"; return "${PIPESTATUS[0]}"; fi
  "$@" >>"$STEP_LOG" 2>&1
}
hash_of() { cat "$@" | sha256sum | cut -d' ' -f1; }
stamp_ok() { [[ $FORCE == 0 && -f "$STAMPS/$1" && "$(cat "$STAMPS/$1")" == "$2" ]]; }
stamp_set() { mkdir -p "$STAMPS"; echo "$2" >"$STAMPS/$1"; }

mkdir -p "$ROOT/build"
# Several ./run may start at once (one working tree, many users): one set-up at a time.
exec 9>"$ROOT/build/.setup.lock"
flock 9

# ---------------------------------------------------------------------------------------------------
STEP="preflight"
PYTHON="${PYTHON:-python3.11}"
if ! command -v "$PYTHON" >/dev/null; then
  echo "setup.sh: step 'preflight': '$PYTHON' not found; the ROS 2 Jazzy wheels need CPython 3.11 (set PYTHON=...)" >&2
  exit 1
fi
# the build tools come from Debian's packages: installed here when missing and we may (root, apt-get)
missing=()
for tool in cmake make cc c++; do command -v "$tool" >/dev/null || missing+=("$tool"); done
if (( ${#missing[@]} )) && [[ $(id -u) == 0 ]] && command -v apt-get >/dev/null; then
  echo "setup.sh: step 'preflight': installing ${missing[*]} from Debian's packages (cmake make g++)" >&2
  if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq cmake make g++; } >&2; then
    echo "setup.sh: FAILED in step 'preflight': apt-get install cmake make g++" >&2
    exit 1
  fi
fi
for tool in cmake make cc c++ sha256sum flock; do
  if ! command -v "$tool" >/dev/null; then
    echo "setup.sh: step 'preflight': '$tool' not found (Debian: apt-get install cmake make g++ coreutils util-linux)" >&2
    exit 1
  fi
done
: >"$STEP_LOG"

# ---------------------------------------------------------------------------------------------------
# (pyvenv.cfg names the interpreter version: no interpreter start on the fast path)
if [[ ! -x "$VENV/bin/python" ]] || ! grep -Eq '^version(_info)? *= *3\.11\.' "$VENV/pyvenv.cfg" 2>/dev/null; then
  step venv "creating $VENV with $("$PYTHON" --version 2>&1)"
  rm -rf "$VENV"
  run "$PYTHON" -m venv "$VENV"
fi
PY="$VENV/bin/python"
PIP=("$PY" -m pip --disable-pip-version-check --no-input)
# The wheels go in with uv (PyPI's `uv`, pinned in constraints.txt, installed into the venv by pip): it fetches
# and unpacks the ~240 pinned wheels in parallel, 10-11 s against 61 s for pip on this machine (README, "Set-up").
# Copies, not hard links, so the venv never shares files with uv's cache. Where no uv wheel installs (a
# platform it has none for), pip does it all, as before.
INSTALL=("${PIP[@]}" install)
uv_for_wheels() {
  local pin
  pin="$(grep -E '^uv==' "$ROOT/constraints.txt" || true)"
  if [[ -n $pin ]] && "${PIP[@]}" install -q "$pin" >>"$STEP_LOG" 2>&1 && [[ -x "$VENV/bin/uv" ]]; then
    INSTALL=("$VENV/bin/uv" pip install --python "$PY" --link-mode copy)
  else
    echo "setup.sh: step 'wheels': uv did not install ($pin); installing with pip" >&2
  fi
}

# ---------------------------------------------------------------------------------------------------
STEP="wheels-stamp"
REQ_HASH="$(hash_of "$ROOT/requirements.txt" "$ROOT/constraints.txt")"
if ! stamp_ok wheels "$REQ_HASH"; then
  if [[ $RELOCK == 1 ]]; then
    step wheels "installing requirements.txt unconstrained (relock)"
    uv_for_wheels
    run "${INSTALL[@]}" -r "$ROOT/requirements.txt" uv
    step relock "rewriting constraints.txt"
    {
      echo "# Full lock of the environment made by scripts/setup.sh (generated: scripts/setup.sh --relock)."
      echo "# Every wheel the set-up installs (uv, then everything uv installs), direct or transitive, at an exact version."
      "$PY" - <<'EOF'
import importlib.metadata as md
pins = set()
for dist in md.distributions():
    if str(dist._path).endswith(".egg-info"):  # modules inside the ros-* wheels, not PyPI projects
        continue
    name = dist.metadata["Name"].lower().replace("_", "-")
    if name not in ("pip", "setuptools", "onejoc-ros"):
        pins.add(f"{name}=={dist.version}")
print("\n".join(sorted(pins)))
EOF
    } >"$ROOT/constraints.txt.new"
    mv "$ROOT/constraints.txt.new" "$ROOT/constraints.txt"
    REQ_HASH="$(hash_of "$ROOT/requirements.txt" "$ROOT/constraints.txt")"
  else
    step wheels "installing the pinned wheels of requirements.txt (constraints.txt)"
    uv_for_wheels
    run "${INSTALL[@]}" -r "$ROOT/requirements.txt" -c "$ROOT/constraints.txt"
  fi
  STEP="wheels-check"
  run "$PY" -c 'import rclpy, rosidl_adapter, catkin_pkg, numpy, domain_coordinator' \
    || { echo "setup.sh: step 'wheels-check': the venv cannot import rclpy / rosidl / numpy" >&2; false; }
  step_done wheels
  stamp_set wheels "$REQ_HASH"
  rm -f "$STAMPS/interfaces"  # new wheels: rebuild the interfaces against them
fi

# ---------------------------------------------------------------------------------------------------
# The interfaces: ament_cmake + rosidl, configured against the wheels' share/ in the venv. The wheels'
# CMake exports name non-existent Python/NumPy include dirs of their build machine; the one fix for
# that is scripts/cmake/wheel_include_fix.cmake, injected with CMAKE_PROJECT_INCLUDE (not needed, and
# not used, by colcon on a regular ROS install).
STEP="interfaces-stamp"
IF_SRC="$ROOT/onejoc_interfaces"
IF_HASH="$( (cd "$ROOT" && find onejoc_interfaces -type f ! -name '*.pyc' -print0 | sort -z | xargs -0 sha256sum;
             sha256sum scripts/cmake/wheel_include_fix.cmake; echo "$REQ_HASH $PREFIX") | sha256sum | cut -d' ' -f1)"
if ! stamp_ok interfaces "$IF_HASH" || [[ ! -f "$PREFIX/share/onejoc_interfaces/package.xml" ]]; then
  step interfaces-configure "cmake onejoc_interfaces -> $PREFIX"
  # CMAKE_BUILD_TYPE=None: no optimisation flags. The generated sources only convert and (de)serialise a few
  # small messages (images are sensor_msgs, built optimised in the wheels), and compiling them unoptimised
  # takes about a quarter less of the fresh set-up's longest step (4 paired builds: 66-113 s against 90-171 s).
  # ONEJOC_PYTHON_ONLY=ON: no C++ message code or type supports (nothing here is C++): 0.52 of the CPU (3 pairs).
  mkdir -p "$BUILD"
  run env CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH" \
    cmake -S "$IF_SRC" -B "$BUILD" \
      -DCMAKE_INSTALL_PREFIX="$PREFIX" \
      -DCMAKE_BUILD_TYPE=None \
      -DCMAKE_INSTALL_RPATH="$PREFIX/lib" \
      -DBUILD_TESTING=OFF \
      -DONEJOC_PYTHON_ONLY=ON \
      -DPython3_EXECUTABLE="$PY" \
      -DPython3_FIND_VIRTUALENV=ONLY \
      -DCMAKE_PROJECT_INCLUDE="$ROOT/scripts/cmake/wheel_include_fix.cmake"
  step interfaces-build "make install ($(nproc) jobs)"
  run env PATH="$VENV/bin:$PATH" cmake --build "$BUILD" --target install -- -j"${JOBS:-$(nproc)}"
  STEP="interfaces-check"
  run env PYTHONPATH="$PREFIX/lib/python3.11/site-packages" LD_LIBRARY_PATH="$PREFIX/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" \
    "$PY" -c 'from onejoc_interfaces.action import PlanFeed, PlanSensorless, ExecuteFeed; from onejoc_interfaces.msg import Plan; Plan()' \
    || { echo "setup.sh: step 'interfaces-check': the built onejoc_interfaces do not import" >&2; false; }
  step_done interfaces-build
  stamp_set interfaces "$IF_HASH"
fi

# ---------------------------------------------------------------------------------------------------
STEP="package-stamp"
PKG_HASH="$( (cd "$ROOT" && sha256sum setup.py setup.cfg package.xml resource/onejoc_ros scripts/install_entry_points.py scripts/setup.sh;
              for d in config launch; do if [[ -d $d ]]; then echo "$d/"; fi; done; echo "$REQ_HASH $PREFIX") | sha256sum | cut -d' ' -f1)"
if ! stamp_ok package "$PKG_HASH" || [[ ! -f "$PREFIX/setup.bash" ]]; then
  step package "pip install -e . (onejoc_ros, editable)"
  (cd "$ROOT" && run "${PIP[@]}" install --no-deps --no-build-isolation -e .)
  step entry-points "wrappers lib/onejoc_ros/<executable>, venv console scripts, ament index, env shim"
  run "$PY" "$ROOT/scripts/install_entry_points.py" --root "$ROOT" --prefix "$PREFIX"

  step_done entry-points
  STEP="setup.bash"
  cat >"$PREFIX/setup.bash.tmp" <<'EOF'
# Generated by scripts/setup.sh. The onejoc_ros environment: `source install/setup.bash`.
# Activates .venv and puts the built onejoc_interfaces and the onejoc_ros package (install/) on
# AMENT_PREFIX_PATH, PYTHONPATH, LD_LIBRARY_PATH and CMAKE_PREFIX_PATH. Safe to source twice.
_onejoc_prefix="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
_onejoc_root="$(dirname "$_onejoc_prefix")"
_onejoc_venv="$_onejoc_root/.venv"
_onejoc_prepend() {  # _onejoc_prepend VAR DIR...: put DIRs first in VAR, once
  local var="$1" value="${!1:-}" dir
  shift
  for dir in "$@"; do
    value=":$value:"; value="${value//:$dir:/:}"; value="${value#:}"; value="${value%:}"
    value="$dir${value:+:$value}"
  done
  export "$var=$value"
}
export VIRTUAL_ENV="$_onejoc_venv"
export ONEJOC_ROS_ROOT="$_onejoc_root"
export ROS_DISTRO=jazzy ROS_VERSION=2 ROS_PYTHON_VERSION=3
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_onejoc_root/log/ros}"
_onejoc_prepend PATH "$_onejoc_venv/bin"
_onejoc_prepend AMENT_PREFIX_PATH "$_onejoc_venv" "$_onejoc_prefix"
_onejoc_prepend CMAKE_PREFIX_PATH "$_onejoc_venv" "$_onejoc_prefix"
_onejoc_prepend PYTHONPATH "$_onejoc_prefix/lib/python3.11/site-packages"
_onejoc_prepend LD_LIBRARY_PATH "$_onejoc_venv/lib" "$_onejoc_prefix/lib"
unset -f _onejoc_prepend
unset _onejoc_prefix _onejoc_root _onejoc_venv
hash -r 2>/dev/null || true
EOF
  mv "$PREFIX/setup.bash.tmp" "$PREFIX/setup.bash"
  cp "$PREFIX/setup.bash" "$PREFIX/local_setup.bash"
  stamp_set package "$PKG_HASH"
fi

STEP="done"
trap - ERR
say "environment ready in ${SECONDS} s: source install/setup.bash, or ./run <command>"

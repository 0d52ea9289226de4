#!/usr/bin/env bash
# tests/blender on the other Blender versions: bpy 4.2 (legacy action.fcurves), 4.5 (slotted
# actions, channelbags without group_name; both Python 3.11, numpy 1.x) and the newest 5.x wheel
# (Python 3.13, numpy 2.x); the main suite (scripts/test.sh) covers bpy 5.0.1.
# One venv per bpy version (one bpy per process), made once and reused (a stamp file records
# what was installed, as scripts/_venv.sh does).
#
#   bash scripts/test_blender_versions.sh [--setup-only] [PYTEST_ARGS...]
#
# Environment: PIB_BPY_VENVS   folder for the venvs (default .venv-bpy in the repo)
#              PIB_BPY_TARGETS which of them, space separated (default "bpy42 bpy45 bpy5x")
#              PIB_DROP_VENVS  1: delete each venv once its tests ran (CI: ~1.5 GB each)
set -euo pipefail
cd "$(dirname "$0")/.."
root="${PIB_BPY_VENVS:-.venv-bpy}"
targets="${PIB_BPY_TARGETS:-bpy42 bpy45 bpy5x}"
setup_only=0
if [ "${1:-}" = "--setup-only" ]; then setup_only=1; shift; fi

common="mujoco-core==4.0.1 onnxruntime==1.32.0 pytest>=8 scipy>=1.11 onnx>=1.16"
python_for() { case "$1" in bpy42|bpy45) echo 3.11 ;; bpy5x) echo 3.13 ;; esac; }
specs_for() {
  case "$1" in
    bpy42) echo "bpy==4.2.0 numpy>=1.26,<2 ml_dtypes<0.6 $common" ;;
    bpy45) echo "bpy==4.5.15 numpy>=1.26,<2 ml_dtypes<0.6 $common" ;;
    bpy5x) echo "bpy==5.3.1 numpy>=2.2 $common" ;;
    *) echo "error: unknown target $1 (known: bpy42 bpy45 bpy5x)" >&2; return 1 ;;
  esac
}
pick_python() {  # $1 = major.minor
  for cand in "python$1" "$HOME"/.pyenv/versions/"$1".*/bin/python; do
    if command -v "$cand" >/dev/null 2>&1 &&
       "$cand" -c "import sys; assert '%d.%d' % sys.version_info[:2] == '$1'" 2>/dev/null; then
      echo "$cand"; return 0
    fi
  done
  echo "error: Python $1 is needed for this bpy version" >&2; return 1
}
make_venv() {  # $1 = target; creates or updates $root/$1 once per spec
  local dir="$root/$1" specs stamp py
  specs="$(specs_for "$1")"
  stamp="$dir/.installed-$(sha1sum < pyproject.toml | cut -c1-12)-$(echo "$specs" | sha1sum | cut -c1-8)"
  [ -f "$stamp" ] && return 0
  py="$(pick_python "$(python_for "$1")")"
  [ -x "$dir/bin/python" ] || "$py" -m venv "$dir"
  "$dir/bin/python" -m pip install -q --upgrade pip
  # shellcheck disable=SC2086  # the specs are words on purpose
  "$dir/bin/python" -m pip install -q $specs
  "$dir/bin/python" -m pip install -q --no-deps -e .
  rm -f "$dir"/.installed-*
  touch "$stamp"
}

status=0
for t in $targets; do
  start=$(date +%s)
  make_venv "$t"
  ready=$(date +%s)
  if [ "$setup_only" = 1 ]; then
    echo "$t: venv ready in $((ready - start)) s"
    continue
  fi
  bpy_version="$("$root/$t/bin/python" -c 'import importlib.metadata as m; print(m.version("bpy"))')"
  echo "== tests/blender on bpy $bpy_version ($root/$t)"
  rc=0
  "$root/$t/bin/python" -m pytest -q -p no:cacheprovider tests/blender "$@" || rc=$?
  end=$(date +%s)
  echo "== bpy $bpy_version: exit $rc, tests $((end - ready)) s (venv setup $((ready - start)) s)"
  [ "$rc" = 0 ] || status=$rc
  if [ "${PIB_DROP_VENVS:-0}" = 1 ]; then rm -rf "${root:?}/$t"; fi
done
exit "$status"

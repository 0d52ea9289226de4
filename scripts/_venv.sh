# Shared by demo.sh and test.sh: make (once) a virtual environment with Python 3.11.
# Usage: source scripts/_venv.sh VENV_DIR "PIP_SPEC..."
set -euo pipefail
venv_dir="$1"; shift
pick_python() {
  for cand in python3.11 "$HOME/.pyenv/versions/3.11.7/bin/python" python3; do
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null; then
      echo "$cand"; return 0
    fi
  done
  echo "error: Python 3.11 is needed (bpy 4.2-5.0 wheels exist only for 3.11)" >&2; return 1
}
stamp="$venv_dir/.installed-$(cat pyproject.toml | sha1sum | cut -c1-12)-$(echo "$*" | sha1sum | cut -c1-8)"
if [ ! -f "$stamp" ]; then
  py="$(pick_python)"
  [ -x "$venv_dir/bin/python" ] || "$py" -m venv "$venv_dir"
  "$venv_dir/bin/python" -m pip install -q --upgrade pip
  "$venv_dir/bin/python" -m pip install -q "$@"
  touch "$stamp"
fi

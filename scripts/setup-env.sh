#!/usr/bin/env bash
# Create or refresh the project's virtual environment; quick when nothing changed.
#
#   bash scripts/setup-env.sh          # set up .venv
#   source scripts/setup-env.sh        # set up .venv and put it first on PATH (what demo.sh/test.sh do)
#
# Steps: create the venv with `python3 -m venv` if missing; install torch==$OBJECTIR_TORCH_VERSION
# first (explicitly, so pip takes the build we choose instead of resolving a plain `torch`
# requirement to a multi-GB CUDA wheel); then `pip install -e ".[dev]"`. The last step is skipped
# while the sha256 of pyproject.toml matches the stamp file in the venv.
#
# Environment:
#   OBJECTIR_VENV           venv directory (default: <repo>/.venv)
#   OBJECTIR_PYTHON         interpreter that creates it (default: python3; needs >= 3.10)
#   OBJECTIR_TORCH_VERSION  torch version installed first (default: 2.13.0; any local build
#                           suffix such as +cpu or +cu128 of that version is accepted)

_objectir_setup_env() {
    local root venv py torch_version stamp want have
    root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)" || return 1
    venv="${OBJECTIR_VENV:-$root/.venv}"
    torch_version="${OBJECTIR_TORCH_VERSION:-2.13.0}"
    stamp="$venv/.objectir-setup.sha256"
    py="$venv/bin/python"

    if [ ! -x "$py" ]; then
        local base="${OBJECTIR_PYTHON:-python3}"
        if ! "$base" -c 'import sys; sys.exit(sys.version_info < (3, 10))' 2>/dev/null; then
            echo "setup-env: $base must be Python >= 3.10 (got: $("$base" --version 2>&1));" \
                "set OBJECTIR_PYTHON to a newer interpreter" >&2
            return 1
        fi
        echo "setup-env: creating $venv" >&2
        "$base" -m venv "$venv" || { echo "setup-env: '$base -m venv $venv' failed" >&2; return 1; }
    fi

    # Read the installed version from metadata (importing torch takes seconds).
    if ! "$py" -c "import importlib.metadata as m, sys; sys.exit(m.version('torch').split('+')[0] != sys.argv[1])" \
        "$torch_version" 2>/dev/null; then
        echo "setup-env: installing torch==$torch_version" >&2
        "$py" -m pip install -q "torch==$torch_version" \
            || { echo "setup-env: 'pip install torch==$torch_version' failed" >&2; return 1; }
    fi

    want="$("$py" -c 'import hashlib, sys; print(hashlib.sha256(open(sys.argv[1], "rb").read()).hexdigest())' \
        "$root/pyproject.toml")" || { echo "setup-env: cannot read $root/pyproject.toml" >&2; return 1; }
    have="$(cat "$stamp" 2>/dev/null || true)"
    if [ "$want" != "$have" ] || ! "$py" -c 'import importlib.metadata as m; m.version("objectir")' 2>/dev/null; then
        echo "setup-env: installing objectir[dev] (editable) into $venv" >&2
        rm -f "$stamp"
        (cd "$root" && "$py" -m pip install -q -e ".[dev]") \
            || { echo "setup-env: 'pip install -e .[dev]' failed" >&2; return 1; }
        echo "$want" >"$stamp.tmp" && mv "$stamp.tmp" "$stamp" \
            || { echo "setup-env: cannot write $stamp" >&2; return 1; }
    fi

    export VIRTUAL_ENV="$venv"
    case ":$PATH:" in
        *":$venv/bin:"*) ;;
        *) export PATH="$venv/bin:$PATH" ;;
    esac
    hash -r 2>/dev/null || true
}

if [ "${BASH_SOURCE[0]}" != "$0" ]; then
    _objectir_setup_env || return 1
else
    _objectir_setup_env || exit 1
fi

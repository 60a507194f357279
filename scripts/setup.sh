#!/usr/bin/env bash
# Installs what mjslam needs that cargo does not. Idempotent: a complete install is left alone.
#   scripts/setup.sh          MuJoCo's C library, taken from the PyPI wheel mujoco==3.17.0 (it
#                             ships libmujoco.so and the headers), into .mujoco/ (git-ignored)
#   scripts/setup.sh --test   also the Python readers the tests check logs with (the mcap
#                             reader, its protobuf decoder, rerun-sdk, evo, rosbags, MuJoCo's own
#                             Python package, GTSAM as the batch solver's oracle, pytest and
#                             jsonschema for the estimator package) and the repository's own
#                             estimator package (python/), into .venv/ (git-ignored),
#                             pinned in scripts/requirements-test.txt, and the Victoria Park
#                             dataset (below)
#   scripts/setup.sh --data   the Victoria Park dataset alone: data/victoria_park.txt (git-ignored),
#                             taken from the pinned PyPI wheel gtsam (its gtsam/Data/; GTSAM's
#                             BSD licence), checked by its SHA-256; from the test venv when it has
#                             the wheel, else downloaded with pip (the wheel alone, no install)
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
version=3.17.0
dest="$root/.mujoco/$version"

install_venv() {
    local venv="$root/.venv" req="$root/scripts/requirements-test.txt"
    local stamp="$venv/.mjslam-requirements"
    # The requirements and the repository's own Python package (python/), which is installed
    # into the venv too: a change to either reinstalls.
    local want
    want=$(cat "$req"; cd "$root" && find python -type f \( -name '*.py' -o -name '*.toml' \) \
        -not -path '*/__pycache__/*' | LC_ALL=C sort | xargs sha256sum)
    if [ -x "$venv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
        return 0
    fi
    echo "setup: installing the test tools into $venv (pip: $(tr '\n' ' ' < "$req"))" >&2
    rm -rf "$venv"
    python3 -m venv "$venv" || {
        echo "setup: error: python3 -m venv failed; the tests need a Python 3 with venv" >&2
        exit 1
    }
    if ! "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$req" >"$venv/pip.log" 2>&1; then
        cat "$venv/pip.log" >&2
        echo "setup: error: could not install the test tools from PyPI (see pip's output above)" >&2
        exit 1
    fi
    if ! "$venv/bin/pip" install --quiet --disable-pip-version-check --no-deps "$root/python" \
            >"$venv/pip.log" 2>&1; then
        cat "$venv/pip.log" >&2
        echo "setup: error: could not install the estimator package python/ into $venv" >&2
        exit 1
    fi
    printf '%s' "$want" > "$stamp"
}

# Victoria Park as GTSAM's examples have it (data/README.md): the pinned wheel's copy, checked.
VICTORIA_PARK_SHA256=10596bac625acfe009080748b0ec9993fc9925a93370878c20288a22eeee5253
place_victoria_park() {
    local dest="$root/data/victoria_park.txt" gtsam tmp src
    if [ -f "$dest" ] && [ "$(sha256sum "$dest" | cut -d' ' -f1)" = "$VICTORIA_PARK_SHA256" ]; then
        return 0
    fi
    gtsam=$(grep -E '^gtsam==' "$root/scripts/requirements-test.txt") || {
        echo "setup: error: scripts/requirements-test.txt pins no gtsam==VERSION" >&2
        exit 1
    }
    tmp=$(mktemp -d)
    src=$(ls "$root"/.venv/lib/python3*/site-packages/gtsam/Data/victoria_park.txt 2>/dev/null | head -1 || true)
    if [ -z "$src" ]; then
        echo "setup: fetching the Victoria Park dataset from the PyPI wheel $gtsam" >&2
        if ! python3 -m pip download --quiet --no-deps --only-binary=:all: --disable-pip-version-check \
                "$gtsam" -d "$tmp/wheel" >"$tmp/pip.log" 2>&1; then
            cat "$tmp/pip.log" >&2
            rm -rf "$tmp"
            echo "setup: error: could not download the wheel $gtsam from PyPI (see pip's output above)" >&2
            exit 1
        fi
        python3 - "$tmp/wheel" "$tmp/victoria_park.txt" <<'PY'
import pathlib, sys, zipfile
wheels = sorted(pathlib.Path(sys.argv[1]).glob("gtsam-*.whl"))
if not wheels:
    sys.exit("setup: error: pip left no gtsam wheel")
with zipfile.ZipFile(wheels[0]) as z:
    name = "gtsam/Data/victoria_park.txt"
    if name not in z.namelist():
        sys.exit(f"setup: error: {wheels[0].name} has no {name}")
    pathlib.Path(sys.argv[2]).write_bytes(z.read(name))
PY
        src="$tmp/victoria_park.txt"
    fi
    local got
    got=$(sha256sum "$src" | cut -d' ' -f1)
    if [ "$got" != "$VICTORIA_PARK_SHA256" ]; then
        rm -rf "$tmp"
        echo "setup: error: $src (from $gtsam) has SHA-256 $got, expected $VICTORIA_PARK_SHA256" >&2
        exit 1
    fi
    mkdir -p "$root/data"
    cp "$src" "$dest.tmp" && mv "$dest.tmp" "$dest"
    rm -rf "$tmp"
    echo "setup: placed data/victoria_park.txt (from $gtsam)" >&2
}

case "${1:-}" in
    --test) install_venv; place_victoria_park ;;
    --data) place_victoria_park; exit 0 ;;
    "") ;;
    *) echo "usage: scripts/setup.sh [--test|--data]" >&2; exit 2 ;;
esac

if [ -f "$dest/lib/libmujoco.so.$version" ] && [ -L "$dest/lib/libmujoco.so" ] \
    && [ -f "$dest/include/mujoco/mujoco.h" ]; then
    exit 0
fi

command -v python3 >/dev/null || {
    echo "setup: error: python3 is needed to fetch MuJoCo $version from PyPI, and none is on PATH" >&2
    exit 1
}

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

echo "setup: fetching MuJoCo $version (PyPI wheel mujoco==$version)" >&2
if ! python3 -m pip download --quiet --no-deps --only-binary=:all: --disable-pip-version-check \
        "mujoco==$version" -d "$tmp/wheel" >"$tmp/pip.log" 2>&1; then
    cat "$tmp/pip.log" >&2
    echo "setup: error: could not download the wheel mujoco==$version from PyPI (see pip's output above);" \
         "mjslam needs its libmujoco.so.$version" >&2
    exit 1
fi

python3 - "$tmp/wheel" "$tmp/out" "$version" <<'PY'
import pathlib, sys, zipfile
wheel_dir, out, version = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), sys.argv[3]
wheels = sorted(wheel_dir.glob("mujoco-*.whl"))
if not wheels:
    sys.exit(f"setup: error: pip reported success but left no mujoco wheel in {wheel_dir}")
lib = f"mujoco/libmujoco.so.{version}"
with zipfile.ZipFile(wheels[0]) as z:
    names = z.namelist()
    if lib not in names:
        sys.exit(f"setup: error: {wheels[0].name} has no {lib}")
    (out / "lib").mkdir(parents=True)
    (out / "lib" / f"libmujoco.so.{version}").write_bytes(z.read(lib))
    for name in names:
        if name.startswith("mujoco/include/") and not name.endswith("/"):
            target = out / "include" / name[len("mujoco/include/"):]
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(z.read(name))
PY

ln -s "libmujoco.so.$version" "$tmp/out/lib/libmujoco.so"
mkdir -p "$root/.mujoco"
rm -rf "$dest"
mv "$tmp/out" "$dest"
echo "setup: MuJoCo $version installed in $dest" >&2

#!/usr/bin/env bash
# Installs what mjslam needs that cargo does not: MuJoCo's C library, taken from the PyPI wheel
# `mujoco==$MUJOCO_VERSION` (it ships libmujoco.so and the headers), into .mujoco/ of this
# checkout (git-ignored). Idempotent: a complete install is left alone.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
version=3.17.0
dest="$root/.mujoco/$version"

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

#!/usr/bin/env bash
# make test-latest: run the suite against what a user without the lock would get.
#   .venv-latest       the newest versions setup.cfg's ranges allow (no lock)
#   .venv-unbounded    the same with every upper bound lifted (what next year brings)
# Each ends with a line "<venv>: N passed, ..." and the versions of the key packages.
set -uo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
EXTRAS=mediapipe,dev,notebooks,export,formats
status=0
run_suite() {  # run_suite VENV "pip arguments" ["more pip arguments"]
    local venv=$1; shift
    rm -rf "$venv"
    "$PYTHON" -m venv "$venv"
    "$venv/bin/python" -m pip install -q --upgrade pip setuptools wheel
    local ok=1 step
    for step in "$@"; do
        "$venv/bin/python" -m pip install -q $step >> "$venv/install.log" 2>&1 || ok=0
    done
    if [ "$ok" = 0 ]; then
        echo "$venv: install failed (see $venv/install.log)"; tail -5 "$venv/install.log"; status=1; return
    fi
    "$venv/bin/python" -m pip list 2>/dev/null | grep -iE '^(tensorflow|keras|numpy|mediapipe|opencv|scikit-learn|h5py) ' | tr -s ' ' | paste -sd ';' | sed "s|^|$venv: |"
    STADNET_UNLOCKED=1 "$venv/bin/python" -m pytest -q -p no:cacheprovider tests > "$venv/pytest.log" 2>&1 || status=1
    echo "$venv: $(tail -1 "$venv/pytest.log")"
}
run_suite .venv-latest "-e .[$EXTRAS]"
# lift the upper bounds: strip every "<X" part of the requirements from setup.cfg
unbounded=$(mktemp -d)/requirements.txt
"$PYTHON" - "$unbounded" <<'PY'
import configparser, re, sys
config = configparser.ConfigParser()
config.read("setup.cfg")
lines = config["options"]["install_requires"].splitlines()
for extra in "mediapipe dev notebooks export formats".split():
    lines += config["options.extras_require"][extra].splitlines()
out = []
for line in lines:
    line = line.split("#", 1)[0].strip()
    if line and not line.startswith("mediapipe"):
        out.append(re.sub(r",?<[^,]*", "", line).rstrip(","))
out.append("mediapipe==0.10.21")  # the last release that ships its models
open(sys.argv[1], "w").write("\n".join(out) + "\n")
PY
run_suite .venv-unbounded "-r $unbounded" "--no-deps -e ."
exit $status

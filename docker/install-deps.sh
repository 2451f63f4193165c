#!/bin/sh
# The image's dependency layer (run in the Dockerfile's deps stage): a venv at /opt/venv with pyproject's build
# requirements and dependencies (docker/requirements.py), then trimmed of what no container runs.
#
#   install-deps.sh PYPROJECT WHEEL_DIR
#
# WHEEL_DIR holding wheels (make images puts them there): installed from them alone, with no index (offline).
# An empty WHEEL_DIR: from PyPI.
set -eu
pyproject=$1 wheels=$2
here=$(dirname "$0")

python3 "$here/requirements.py" "$pyproject" > /tmp/requirements.txt
offline=""
if ls "$wheels"/*.whl >/dev/null 2>&1; then
    offline="--no-index --find-links $wheels"
fi
python3 -m venv /opt/venv
# shellcheck disable=SC2086  # $offline is two options or none
/opt/venv/bin/pip install --quiet --no-cache-dir $offline -r /tmp/requirements.txt

site=$(/opt/venv/bin/python -c 'import sysconfig; print(sysconfig.get_path("purelib"))')
# Test suites of the dependencies (numpy's, scipy's: about 30 MB).
find "$site" -depth -type d -path "$site/*/tests" -exec rm -rf {} +
# pymavlink ships 24 generated dialects twice (MAVLink 1 and 2; about 80 MB with their bytecode). Kept: the ones
# the project and mavutil load: common, all (mavutil's default), ardupilotmega, and the base sets.
keep='common all ardupilotmega minimal standard'
for dir in "$site"/pymavlink/dialects/v10 "$site"/pymavlink/dialects/v20; do
    for path in "$dir"/*.py "$dir"/*.xml "$dir"/__pycache__/*.pyc; do
        name=$(basename "$path"); name=${name%%.*}
        case " __init__ $keep " in *" $name "*) ;; *) rm -f "$path" ;; esac
    done
done
rm -f /tmp/requirements.txt

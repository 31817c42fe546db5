#!/bin/sh
# The SocketCAN tier inside the VM (tests/socketcan_tier.py boots it): make vcan0, apply
# the units' sysctl drop-in, run the tier's tests with the host's virtual environment, and
# leave the exit status and the JUnit report in the writable results directory.
# Usage: socketcan_guest.sh REPO RESULTS PYTHON [PYTEST ARGS...]
set -eu
repo=$1 results=$2 python=$3
shift 3
echo "guest: kernel $(uname -r), $(nproc) CPUs"
modprobe vcan
ip link add dev vcan0 type vcan
ip link set vcan0 mtu 72
ip link set vcan0 up
sysctl -q -p "$repo/systemd/60-tireforce-rmem.conf"
cd "$repo"
status=0
PYTHONDONTWRITEBYTECODE=1 "$python" -m pytest -p no:cacheprovider -p no:hypothesispytest -m socketcan \
    --junitxml="$results/junit.xml" "$@" tests/test_socketcan.py || status=$?
echo "$status" > "$results/status"

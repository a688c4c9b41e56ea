#!/usr/bin/env bash
# Bring up a virtual SocketCAN interface for SITL: modprobe vcan, ip link add, up.
# Usage: sudo scripts/setup_vcan.sh [IFNAME]   (default vcan0; idempotent)
# Needs a kernel with CONFIG_CAN_VCAN (Debian's linux-image-* ships vcan.ko) and iproute2.
set -euo pipefail
IFNAME="${1:-vcan0}"
if [[ ! "$IFNAME" =~ ^[A-Za-z][A-Za-z0-9_.-]{0,14}$ ]]; then
    echo "setup_vcan: bad interface name '$IFNAME' (letters, digits, _ . -; at most 15)" >&2
    exit 2
fi
if ! ip link show "$IFNAME" >/dev/null 2>&1; then
    if ! modprobe vcan 2>/dev/null && ! grep -qw vcan /proc/modules 2>/dev/null; then
        echo "setup_vcan: cannot load the vcan module (no kernel CAN here?);" \
             "use the local gateway instead (bus: {interface: remote})" >&2
        exit 1
    fi
    ip link add dev "$IFNAME" type vcan
fi
ip link set up "$IFNAME"
ip -details link show "$IFNAME"

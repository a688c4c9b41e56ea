#!/usr/bin/env bash
# Run the SocketCAN/vcan tests inside a qemu guest whose kernel has vcan, for machines (and CI)
# whose own kernel has no CAN.
#
# The guest boots Debian's stock kernel (linux-image-amd64 ships vcan.ko) under
# qemu-system-x86_64 with software emulation (no KVM needed), from a small busybox initramfs
# that loads virtio + 9p + CAN modules, mounts this machine's root file system READ-ONLY over
# virtio-9p, brings up lo and vcan0, and runs pytest from this repository's .venv inside a
# chroot of it (scratch on a guest tmpfs, no bytecode or pytest cache written). The guest's exit status is
# read from its serial console.
#
# Usage: [VCAN_QEMU_CONTROLLER=rdo-mpc|los-pid] scripts/vcan_qemu.sh [PYTEST ARGS...]
#        (default: the vcan tests of tests/test_can_bus.py and tests/test_can_sitl_processes.py,
#        the two-process one flying los-pid)
# Needs root for apt-get (qemu-system-x86; the kernel and busybox .debs are only downloaded
# and unpacked, never installed). Cache: $VCAN_QEMU_CACHE (default /var/cache/explorer-vcan-qemu).
# Exit status: pytest's inside the guest; 3 if the guest gave no result (boot failure/timeout).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
CACHE="${VCAN_QEMU_CACHE:-/var/cache/explorer-vcan-qemu}"
TIMEOUT_S="${VCAN_QEMU_TIMEOUT_S:-900}"
MEM_MB="${VCAN_QEMU_MEM_MB:-1536}"
# The controller the two-process vcan test flies in the guest (its USV_VCAN_TEST_CONTROLLER).
# los-pid by default: the RDO-MPC passes there too, but its run takes 795 s of guest time
# against 220–280 s (2026-12-17), more than CI's 20 minutes allow.
CONTROLLER="${VCAN_QEMU_CONTROLLER:-los-pid}"
case "$CONTROLLER" in
    rdo-mpc|los-pid) ;;
    *) echo "vcan_qemu: VCAN_QEMU_CONTROLLER=$CONTROLLER: expected rdo-mpc or los-pid" >&2
       exit 64 ;;  # not 2 or 3, which .ci/run reads as "no guest on this machine"
esac
if [[ $# -eq 0 ]]; then
    set -- -q -p no:cacheprovider -rs -s tests/test_can_bus.py tests/test_can_sitl_processes.py \
        -k "socketcan_vcan_round_trip or socketcan_open_error or socketcan-vcan0"
fi
log() { echo "vcan_qemu: $*" >&2; }

if [[ ! -x "$ROOT/.venv/bin/python" ]]; then
    log "no $ROOT/.venv (run scripts/setup.sh first)"; exit 2
fi
if ! command -v qemu-system-x86_64 >/dev/null; then
    log "installing qemu-system-x86"
    apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        qemu-system-x86 >/dev/null
fi

mkdir -p "$CACHE"
cd "$CACHE"
KPKG="$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-/{print $2; exit}')"
if [[ -z "$KPKG" ]]; then
    apt-get update -qq >/dev/null
    KPKG="$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-/{print $2; exit}')"
fi
[[ -n "$KPKG" ]] || { log "cannot resolve linux-image-amd64"; exit 2; }
KVER="${KPKG#linux-image-}"
if [[ ! -f "k-$KVER/boot/vmlinuz-$KVER" ]]; then
    log "downloading $KPKG"
    rm -f ./"$KPKG"_*.deb
    apt-get download "$KPKG" 2>/dev/null
    rm -rf "k-$KVER.tmp" && mkdir "k-$KVER.tmp"
    dpkg-deb -x ./"$KPKG"_*.deb "k-$KVER.tmp"
    rm -f ./"$KPKG"_*.deb
    mv "k-$KVER.tmp" "k-$KVER"
fi
if [[ ! -x bb/bin/busybox ]]; then
    log "downloading busybox-static"
    rm -f ./busybox-static_*.deb
    apt-get download busybox-static 2>/dev/null
    rm -rf bb && mkdir bb && dpkg-deb -x ./busybox-static_*.deb bb && rm -f ./busybox-static_*.deb
fi

WORK="$(mktemp -d /tmp/vcan-qemu.XXXXXX)"
trap 'rm -rf "$WORK"' EXIT
INITRD="$WORK/initrd"
mkdir -p "$INITRD"/{bin,dev,proc,sys,host,mod}
cp bb/bin/busybox "$INITRD/bin/busybox"
for a in sh mount umount insmod mkdir chroot poweroff sleep cat echo; do
    ln -s busybox "$INITRD/bin/$a"
done
MODDIR="k-$KVER/lib/modules/$KVER/kernel"
MODS=(drivers/virtio/virtio_ring drivers/virtio/virtio drivers/virtio/virtio_pci_modern_dev
      drivers/virtio/virtio_pci_legacy_dev drivers/virtio/virtio_pci net/9p/9pnet
      net/9p/9pnet_virtio fs/netfs/netfs fs/fscache/fscache fs/9p/9p net/can/can
      net/can/can-raw drivers/net/can/dev/can-dev drivers/net/can/vcan
      drivers/block/virtio_blk lib/crc16 fs/mbcache fs/jbd2/jbd2
      crypto/crc32c_generic fs/ext4/ext4)
: > "$INITRD/modules.list"
for m in "${MODS[@]}"; do
    f="$MODDIR/$m.ko"
    [[ -f "$f" ]] || f="$MODDIR/$m.ko.xz"
    [[ -f "$f" ]] || { log "module $m not in $KPKG"; exit 2; }
    cp "$f" "$INITRD/mod/"
    basename "$f" >> "$INITRD/modules.list"
done

# Python's start-up and imports over virtio-9p under emulation are the guest's bottleneck
# (measured: `python -c pass` 9 s, `import numpy` 23 s, `import scipy.linalg` 59 s). So the
# files Python reads (the interpreter's standard library and this checkout with its .venv)
# also go into an ext4 image on a virtio disk, which the guest binds over the 9p paths: block
# I/O with a guest page cache instead of one 9p round trip per file operation. The image is
# built without root or loop devices (mke2fs -d) from a hard-linked copy; the heaviest
# packages no vcan test imports are left out ($VCAN_QEMU_EXCLUDE, glob patterns under
# site-packages; the 9p copies stay hidden behind the bind, so an import of one fails loudly).
PYVER="$("$ROOT/.venv/bin/python" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')"
STDLIB="$("$ROOT/.venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["stdlib"])')"
EXCLUDE="${VCAN_QEMU_EXCLUDE:-vtkmodules* cv2 opencv_python* MAVProxy* casadi* pillow.libs}"
STAGE="$WORK/stage"
IMG_START=$(date +%s)
mkdir -p "$STAGE"
if ! cp -al "$STDLIB" "$STAGE/stdlib" 2>/dev/null; then cp -a "$STDLIB" "$STAGE/stdlib"; fi
# The interpreter's own test suite and build files are never imported; its site-packages only
# when the venv includes the system's.
rm -rf "$STAGE/stdlib/test" "$STAGE/stdlib"/config-*
if ! grep -qi '^include-system-site-packages *= *true' "$ROOT/.venv/pyvenv.cfg"; then
    rm -rf "$STAGE/stdlib/site-packages" && mkdir "$STAGE/stdlib/site-packages"
fi
mkdir -p "$STAGE/repo"
for entry in "$ROOT"/* "$ROOT"/.venv; do
    name="$(basename "$entry")"
    [[ "$name" == .git ]] && continue
    if ! cp -al "$entry" "$STAGE/repo/$name" 2>/dev/null; then cp -a "$entry" "$STAGE/repo/$name"; fi
done
SITE="$STAGE/repo/.venv/lib/python$PYVER/site-packages"
for pat in $EXCLUDE; do
    for x in "$SITE"/$pat; do [[ -e "$x" ]] && rm -rf "$x"; done
done
# The RDO-MPC's numba kernels, compiled here for a generic x86-64 into a cache inside the
# image. The checkout's own cache (beside the code) is for this machine's CPU; the emulated
# CPU is another, so the guest would compile them afresh, 20-40x slower than here (what kept
# the default controller out of the guest until 2026-12-17). NUMBA_CPU_NAME=generic makes
# the cache's key the same on both; the guest's run.sh sets the same variable and copies the
# cache to a folder it can write. The cache is keyed on the sources' paths and stamps, which
# the guest binds at the same place.
if [[ "$CONTROLLER" == rdo-mpc ]]; then
    NB_START=$(date +%s)
    NUMBA_CPU_NAME=generic NUMBA_CACHE_DIR="$STAGE/repo/.vcan-numba-cache" \
        "$ROOT/.venv/bin/python" -m autopilot.control.warm_kernels 2>&1 \
        | sed 's/^/vcan_qemu: /' >&2
    log "generic kernels for the guest in $(( $(date +%s) - NB_START )) s"
fi
IMG_MB=$(( $(du -sm "$STAGE" | cut -f1) * 13 / 10 + 64 ))
mke2fs -q -t ext4 -O ^has_journal -L vcanfiles -d "$STAGE" "$WORK/files.img" "${IMG_MB}M"
rm -rf "$STAGE"
echo "$STDLIB" > "$INITRD/stdlib_path"
echo "$ROOT" > "$INITRD/root_path"
log "files image ${IMG_MB} MiB in $(( $(date +%s) - IMG_START )) s (stdlib + checkout + .venv, without: $EXCLUDE)"

# The command run in the chroot, with the pytest arguments quoted for sh.
ARGS=""
for a in "$@"; do ARGS+=" '${a//\'/\'\\\'\'}'"; done
cat > "$INITRD/run.sh" <<EOF
ip link set lo up
ip link add dev vcan0 type vcan && ip link set up vcan0
cd '$ROOT'
# Scratch space on the guest's own tmpfs at /run: the host's /tmp stays visible (read-only)
# when the checkout itself lives under /tmp, as CI clones may.
export HOME=/run/vcan-home TMPDIR=/run/vcan-tmp PYTHONDONTWRITEBYTECODE=1 CI="\${CI:-}"
export USV_VCAN_TEST_CONTROLLER='$CONTROLLER'
# numba takes a cache folder only where it can write: the image's copy goes to the tmpfs
if [ -d '$ROOT/.vcan-numba-cache' ]; then
    cp -a '$ROOT/.vcan-numba-cache' /run/vcan-numba-cache
    export NUMBA_CPU_NAME=generic NUMBA_CACHE_DIR=/run/vcan-numba-cache
fi
mkdir -p "\$HOME" "\$TMPDIR"
.venv/bin/python -m pytest$ARGS
echo "VCAN_QEMU_RESULT=\$?"
EOF
case "$ROOT" in
    /tmp|/tmp/*) echo no ;;
    *) echo yes ;;
esac > "$INITRD/tmp_overlay"
cat > "$INITRD/init" <<'EOF'
#!/bin/sh
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $(cat /modules.list); do insmod /mod/$m || echo "insmod $m failed"; done
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=524288,cache=loose hostroot /host \
    || { echo "VCAN_QEMU_RESULT=boot-9p"; poweroff -f; }
mount -t proc proc /host/proc
mount -t sysfs sys /host/sys
mount -t devtmpfs dev /host/dev
mount -t tmpfs run /host/run || { echo "VCAN_QEMU_RESULT=boot-run"; poweroff -f; }
# A fresh /tmp only when the checkout is not under it (else it would hide the checkout).
[ "$(cat /tmp_overlay)" = yes ] && mount -t tmpfs tmp /host/tmp
mkdir -p /host/run/files
if mount -t ext4 -o ro /dev/vda /host/run/files; then
    mount -o bind /host/run/files/stdlib "/host$(cat /stdlib_path)" \
        && mount -o bind /host/run/files/repo "/host$(cat /root_path)" \
        || { echo "VCAN_QEMU_RESULT=boot-bind"; poweroff -f; }
else
    echo "VCAN_QEMU_RESULT=boot-image"; poweroff -f
fi
cat /run.sh > /host/run/run.sh
echo "vcan_qemu: guest $(cat /proc/version | cut -d' ' -f1-3) up"
chroot /host /bin/sh /run/run.sh
sync
poweroff -f
EOF
chmod +x "$INITRD/init"
(cd "$INITRD" && find . | "$CACHE/bb/bin/busybox" cpio -o -H newc 2>/dev/null | gzip -1) \
    > "$WORK/initrd.gz"

log "booting $KVER under qemu (tcg, ${MEM_MB} MiB); timeout ${TIMEOUT_S} s"
START=$(date +%s)
set +e
timeout "$TIMEOUT_S" qemu-system-x86_64 -accel tcg -cpu max -smp 2 -m "$MEM_MB" \
    -nographic -no-reboot -nic none \
    -kernel "k-$KVER/boot/vmlinuz-$KVER" -initrd "$WORK/initrd.gz" \
    -append "console=ttyS0 quiet panic=-1 rdinit=/init" \
    -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
    -drive file="$WORK/files.img",if=virtio,format=raw,readonly=on \
    < /dev/null | tee "$WORK/console.log"
set -e
log "guest ran $(( $(date +%s) - START )) s"
RESULT="$(tr -d '\r' < "$WORK/console.log" | sed -n 's/^VCAN_QEMU_RESULT=//p' | tail -1)"
if [[ "$RESULT" =~ ^[0-9]+$ ]]; then
    exit "$RESULT"
fi
log "no result from the guest (${RESULT:-none}); console above"
exit 3

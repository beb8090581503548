#!/usr/bin/env bash
# Run one command inside a User-Mode Linux (UML) guest that has SocketCAN and vcan0..vcanN-1.
#
# Why: the host kernel of the development and CI machines has no CAN support, but the Debian
# UML kernel has it as modules. The guest mounts the host's root filesystem (hostfs), so the
# command runs in the same working directory, with the same files, venv and environment.
#
# Usage: tools/uml/run-in-uml.sh [options] -- COMMAND [ARG...]
#   --timeout SECONDS   kill the guest after this long (default $UML_TIMEOUT or 600)
#   --buses N           create vcan0..vcan(N-1) (default $UML_BUSES or 4)
#   --mem SIZE          guest memory (default $UML_MEM or 512M)
#   --status-file PATH  also write the command's exit status there
#   --keep              keep the run directory (init script, boot log) for debugging
#   --check             only check that UML can be used here; prints the reason if not
#
# The command's output (stdout and stderr merged; the guest console, with TERM=dumb) is streamed
# to this script's stdout, and processes it leaves behind are killed when it ends; the
# kernel's boot log is kept aside and printed only when the guest fails to report a status.
# Exit status: the command's own, or 125 for any failure of the runner or guest (one line
# on stderr starting with "run-in-uml:" says why), 124 on timeout.
# Inside the guest SUPERVISOR_IN_UML=1 is set.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
timeout_s=${UML_TIMEOUT:-600}
buses=${UML_BUSES:-4}
mem=${UML_MEM:-512M}
status_file=""
keep=${UML_KEEP:-0}
check_only=0

fail() {
    echo "run-in-uml: $*" >&2
    exit 125
}

while [[ $# -gt 0 ]]; do
    case "$1" in
        --timeout) timeout_s=$2; shift 2 ;;
        --buses) buses=$2; shift 2 ;;
        --mem) mem=$2; shift 2 ;;
        --status-file) status_file=$2; shift 2 ;;
        --keep) keep=1; shift ;;
        --check) check_only=1; shift ;;
        --) shift; break ;;
        -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        *) fail "unknown option '$1' (usage: run-in-uml.sh [options] -- COMMAND...)" ;;
    esac
done
[[ $check_only == 1 || $# -gt 0 ]] || fail "no command given (usage: run-in-uml.sh [options] -- COMMAND...)"
[[ $timeout_s =~ ^[0-9]+$ && $timeout_s -gt 0 ]] || fail "--timeout must be a positive integer, got '$timeout_s'"
[[ $buses =~ ^[0-9]+$ && $buses -ge 1 && $buses -le 16 ]] || fail "--buses must be 1..16, got '$buses'"

# --- what the host must have --------------------------------------------------------------
kernel=${UML_KERNEL:-$(command -v linux.uml || true)}
[[ -n $kernel && -x $kernel ]] || fail "User-Mode Linux kernel 'linux.uml' not found (apt-get install user-mode-linux)"
version=$("$kernel" --version 2>/dev/null | head -n1 | tr -d '[:space:]') || true
[[ -n $version ]] || fail "cannot read the UML kernel version from '$kernel --version'"
moddir=${UML_MODULES_DIR:-/usr/lib/uml/modules/$version/kernel}
required_modules=(net/can/can.ko net/can/can-raw.ko drivers/net/can/dev/can-dev.ko
    drivers/net/can/vcan.ko net/can/can-gw.ko)
optional_modules=(net/can/can-bcm.ko drivers/net/can/slcan/slcan.ko)
for m in "${required_modules[@]}"; do
    [[ -f $moddir/$m ]] || fail "UML kernel module $moddir/$m missing (apt-get install user-mode-linux)"
done
for tool in insmod:kmod ip:iproute2 timeout:coreutils; do
    command -v "${tool%%:*}" >/dev/null || fail "'${tool%%:*}' not found (apt-get install ${tool#*:})"
done
cc=${CC:-$(command -v cc || command -v gcc || true)}
[[ -n $cc ]] || fail "no C compiler to build the UML xstate shim (apt-get install gcc libc6-dev)"

# A directory where a file can be executed (UML maps its guest memory file PROT_EXEC).
can_exec_in() {
    local d=$1 probe
    [[ -d $d && -w $d ]] || return 1
    probe=$(mktemp "$d/uml-exec-probe.XXXXXX") || return 1
    printf '#!/bin/sh\nexit 0\n' >"$probe" && chmod +x "$probe"
    if "$probe" 2>/dev/null; then rm -f "$probe"; return 0; fi
    rm -f "$probe"
    return 1
}

# The run directory must be visible from the guest through hostfs, so not under a path the
# guest mounts its own file system on.
base=${TMPDIR:-/tmp}
case "$base" in /dev|/dev/*|/proc|/proc/*|/sys|/sys/*|/run|/run/*) base=/tmp ;; esac
rundir=$(mktemp -d "$base/run-in-uml.XXXXXX") || fail "cannot create a run directory in $base"
cleanup() { if [[ $keep == 1 ]]; then echo "run-in-uml: kept $rundir" >&2; else rm -rf "$rundir"; fi; }
trap cleanup EXIT

memdir=""
for d in "${UML_TMPDIR:-}" /dev/shm "$rundir"; do
    if [[ -n $d ]] && can_exec_in "$d"; then memdir=$d; break; fi
done
[[ -n $memdir ]] || fail "no writable directory allowing exec for UML's memory file (tried /dev/shm, $base; set UML_TMPDIR)"

"$cc" -O2 -shared -fPIC -o "$rundir/xstate_shim.so" "$here/xstate_shim.c" -ldl 2>"$rundir/cc.log" \
    || fail "building the xstate shim failed: $(head -n1 "$rundir/cc.log")"

if [[ $check_only == 1 ]]; then
    echo "run-in-uml: ok (kernel $kernel $version, modules $moddir, memory in $memdir)"
    exit 0
fi

# --- the guest's init script ----------------------------------------------------------------
nonce=$RANDOM$RANDOM$RANDOM
begin="@@run-in-uml-begin-$nonce@@"
end="@@run-in-uml-end-$nonce@@"
{
    echo '#!/bin/bash'
    echo '# generated by tools/uml/run-in-uml.sh: runs as PID 1 inside the UML guest'
    # The caller's environment, minus what describes the host session or is set anew below.
    while IFS= read -r name; do
        case "$name" in
            PWD|OLDPWD|SHLVL|_|TMPDIR|TMP|TEMP|LD_PRELOAD|TERM|COLUMNS|LINES|DISPLAY|SSH_*|DBUS_*|XDG_RUNTIME_DIR|BASH_FUNC_*) continue ;;
        esac
        printf 'export %s=%q\n' "$name" "${!name}"
    done < <(compgen -e)
    printf 'export SUPERVISOR_IN_UML=1 TMPDIR=/run/tmp TERM=dumb\n'
    printf 'rundir=%q\nworkdir=%q\nmoddir_rel=%q\nbuses=%q\n' "$rundir" "$PWD" \
        "${moddir#/usr/lib/uml/modules/$version/}" "$buses"
    printf 'cmd=('; printf '%q ' "$@"; printf ')\n'
    printf 'required=('; printf '%q ' "${required_modules[@]}"; printf ')\n'
    printf 'optional=('; printf '%q ' "${optional_modules[@]}"; printf ')\n'
    printf 'begin=%q\nend=%q\n' "$begin" "$end"
    cat <<'EOF'
finish() {
    echo "$1" >"$rundir/status"
    sync
    halt -f 2>/dev/null || poweroff -f 2>/dev/null || echo o >/proc/sysrq-trigger
    sleep 5
}
setup_fail() {
    echo "run-in-uml: guest setup failed: $*" >"$rundir/setup-error"
    finish 125
}
mount -t proc proc /proc || setup_fail "mount /proc"
mount -t sysfs sysfs /sys || setup_fail "mount /sys"
mount -t tmpfs -o mode=0755 tmpfs /run || setup_fail "mount tmpfs on /run"
mkdir -p /run/tmp /dev/shm && chmod 1777 /run/tmp
mount -t tmpfs -o mode=1777 tmpfs /dev/shm || setup_fail "mount tmpfs on /dev/shm"
ip link set lo up || true
# Modules of the running UML kernel (the version is the guest's own uname -r).
mods=/usr/lib/uml/modules/$(uname -r)/${moddir_rel}
for m in "${required[@]}"; do
    insmod "$mods/$m" || setup_fail "insmod $mods/$m"
done
for m in "${optional[@]}"; do
    [[ -f $mods/$m ]] && insmod "$mods/$m" || true
done
for ((i = 0; i < buses; i++)); do
    ip link add dev "vcan$i" type vcan && ip link set up "vcan$i" || setup_fail "creating vcan$i"
done
cd "$workdir" || setup_fail "cd $workdir"
echo "$begin"
"${cmd[@]}" </dev/null 2>&1
rc=$?
# Processes the command left behind would keep the console busy: end them (PID 1 survives).
kill -KILL -1 2>/dev/null
echo "$end"
finish "$rc"
EOF
} >"$rundir/init"
chmod +x "$rundir/init"

# --- boot -------------------------------------------------------------------------------------
# Only the lines between the markers are the command's output; the rest is the boot log.
# Both run in the background so that a signal to this script is handled at once: it kills
# the guest (timeout(1) leads its own process group, UML's host processes included).
mkfifo "$rundir/console"
awk -v b="$begin" -v e="$end" -v logf="$rundir/boot.log" '
    { sub(/\r$/, "") }
    $0 == b { on = 1; next }
    $0 == e { on = 0; next }
    on { print; fflush(); next }
    { print >> logf; fflush(logf) }' <"$rundir/console" &
filter_pid=$!
t0=$(date +%s.%N)
TMPDIR=$memdir LD_PRELOAD=$rundir/xstate_shim.so timeout -k 10 "$timeout_s" \
    "$kernel" mem="$mem" root=/dev/root rootfstype=hostfs rw loglevel=3 \
    umid="uml$nonce" uml_dir="$rundir/uml" init="$rundir/init" con=null con0=fd:0,fd:1 \
    </dev/null >"$rundir/console" 2>"$rundir/uml-stderr.log" &
uml_pid=$!
on_signal() {
    echo "run-in-uml: interrupted, killing the guest" >&2
    kill -KILL -- "-$uml_pid" 2>/dev/null || kill -KILL "$uml_pid" 2>/dev/null
    wait "$filter_pid" 2>/dev/null
    exit 130
}
trap on_signal INT TERM HUP
set +e
wait "$uml_pid"
uml_rc=$?
wait "$filter_pid"
set -e
t1=$(date +%s.%N)
elapsed=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')

if [[ -s $rundir/setup-error ]]; then
    cat "$rundir/setup-error" >&2
    rc=125
elif [[ -s $rundir/status ]]; then
    rc=$(tr -d '[:space:]' <"$rundir/status")
    [[ $rc =~ ^[0-9]+$ ]] || { echo "run-in-uml: bad status '$rc' from guest" >&2; rc=125; }
elif [[ $uml_rc == 124 ]]; then
    echo "run-in-uml: guest timed out after ${timeout_s}s and was killed" >&2
    rc=124
else
    echo "run-in-uml: guest ended (UML exit $uml_rc) without reporting a status; boot log tail:" >&2
    tail -n 25 "$rundir/boot.log" "$rundir/uml-stderr.log" >&2 2>/dev/null || true
    rc=125
fi
echo "run-in-uml: exit status $rc after ${elapsed}s" >&2
[[ -z $status_file ]] || echo "$rc" >"$status_file"
exit "$rc"

#!/usr/bin/env bash
# Remove what install.sh installed. Keeps the configuration (/etc/NAME, the can0 .network file)
# and the service user unless --purge is given, so a reinstall picks up where it left off.
#
#   sudo deploy/uninstall.sh [--name NAME] [--prefix DIR] [--purge]
#   deploy/uninstall.sh --destdir /tmp/root      # from a staged root; runs nothing on the host
set -euo pipefail

NAME=uav-supervisor
PREFIX=
DESTDIR=${DESTDIR:-}
PURGE=0

usage() {
    cat <<USAGE
usage: $0 [--prefix DIR] [--destdir DIR] [--name NAME] [--purge]
  --purge   also remove /etc/NAME, /etc/systemd/network/{79-can0-restart,80-can0}.network,
            /var/lib/NAME, /etc/sysusers.d/NAME.conf and the service user
USAGE
}
die() { echo "uninstall.sh: error: $*" >&2; exit 2; }
say() { echo "uninstall.sh: $*"; }

while [ $# -gt 0 ]; do
    case "$1" in
        --prefix) PREFIX=${2:?--prefix needs a directory}; shift 2 ;;
        --prefix=*) PREFIX=${1#*=}; shift ;;
        --destdir) DESTDIR=${2:?--destdir needs a directory}; shift 2 ;;
        --destdir=*) DESTDIR=${1#*=}; shift ;;
        --name) NAME=${2:?--name needs a value}; shift 2 ;;
        --name=*) NAME=${1#*=}; shift ;;
        --purge) PURGE=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) usage >&2; die "unknown option: $1" ;;
    esac
done

[[ $NAME =~ ^[a-z][a-z0-9-]{0,30}$ ]] || die "--name '$NAME': use lower-case letters, digits and '-'"
PREFIX=${PREFIX:-/opt/$NAME}
[[ $PREFIX == /* && $PREFIX != / ]] || die "--prefix '$PREFIX' must be an absolute path below /"
PREFIX=${PREFIX%/}
if [ -n "$DESTDIR" ]; then
    [ -d "$DESTDIR" ] || die "--destdir $DESTDIR does not exist"
    DESTDIR=$(cd "$DESTDIR" && pwd)
    [ "$DESTDIR" != / ] || DESTDIR=
fi
ROOT=$DESTDIR
HOST=1; [ -z "$DESTDIR" ] || HOST=0
if [ "$HOST" = 1 ] && [ "$(id -u)" != 0 ]; then
    die "run as root (sudo), or give --destdir"
fi

host() {
    if [ "$HOST" = 1 ]; then
        say "run: $*"
        "$@" || say "(failed, continuing): $*"
    else
        say "skip (destdir): $*"
    fi
}
remove() {
    local p
    for p in "$@"; do
        if [ -e "$ROOT$p" ] || [ -L "$ROOT$p" ]; then
            rm -rf -- "$ROOT$p"
            say "removed: $p"
        fi
    done
}

host systemctl disable --now "$NAME.service"
remove "/etc/systemd/system/$NAME.service" "/etc/systemd/system/$NAME-failure@.service" \
    "/etc/sysctl.d/60-$NAME-can.conf" "$PREFIX"
host systemctl daemon-reload
if [ "$PURGE" = 1 ]; then
    remove "/etc/$NAME" "/etc/systemd/network/80-can0.network" \
        "/etc/systemd/network/79-can0-restart.network" "/var/lib/$NAME" \
        "/etc/sysusers.d/$NAME.conf"
    if [ "$HOST" = 0 ] || getent passwd "$NAME" >/dev/null; then host userdel "$NAME"; fi
    if [ "$HOST" = 0 ] || getent group "$NAME" >/dev/null; then host groupdel "$NAME"; fi
else
    say "kept: /etc/$NAME, /etc/systemd/network/{79-can0-restart,80-can0}.network and the" \
        "user $NAME" \
        "(--purge removes them)"
fi
say "done"

#!/usr/bin/env bash
# Install the UAV mission supervisor as a systemd service (Raspberry Pi OS Bookworm, Debian 12).
#
#   sudo deploy/install.sh                      # install, enable (does not start)
#   deploy/install.sh --destdir /tmp/root       # stage into a root; touches nothing on the host
#   sudo deploy/install.sh --bundle fleet/aircraft-alpha   # and deploy this aircraft's bundle
#
# Idempotent: running it again upgrades the program and the units and leaves every
# configuration file (supervisor.toml, formations, rules, the can0 .network file) alone once it
# exists, so an edited config is never overwritten; the shipped version of supervisor.toml is
# always refreshed as supervisor.toml.example next to it for comparison.
#
# What goes where (defaults; NAME=uav-supervisor):
#   /opt/NAME/venv                      Python venv with the supervisor (pip install of --source)
#   /opt/NAME/libexec/NAME-on-failure   OnFailure= reporter
#   /opt/NAME/share/doc/README.md       deploy/README.md
#   /etc/NAME/supervisor.toml           configuration (+ formations/, rules/ and their
#                                       test cases rules/tests/ when shipped)
#   /etc/systemd/system/NAME.service, NAME-failure@.service
#   /etc/systemd/network/79-can0-restart.network   can0 on a HAT, restarts after bus-off
#   /etc/systemd/network/80-can0.network   can0 at 500 kbit/s via systemd-networkd
#   /etc/sysctl.d/60-NAME-can.conf      larger socket receive buffers
#   /etc/sysusers.d/NAME.conf           the service user, created by systemd-sysusers
#
# With --destdir (or DESTDIR=) nothing is run on the host: no user is created, systemctl and
# sysctl are not called; the commands that would run are printed ("skip:"). A venv is not
# relocatable, so a venv staged with --destdir only works at its staging path: use --no-venv
# to build a package and create the venv on the target.
set -euo pipefail

NAME=uav-supervisor
PREFIX=
DESTDIR=${DESTDIR:-}
MAKE_VENV=1
ENABLE=1
PYTHON=${PYTHON:-python3}
PIP_ARGS=()
BUNDLE=
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
SOURCE=$(cd "$HERE/.." && pwd)

usage() {
    cat <<EOF
usage: $0 [options]
  --prefix DIR      install root of the program (default /opt/NAME)
  --destdir DIR     stage into DIR instead of / (also DESTDIR=); runs nothing on the host
  --name NAME       service, user and config name (default uav-supervisor)
  --source DIR      project to pip-install (default: this repository, $SOURCE)
  --python PY       interpreter for the venv (default python3; Bookworm: Python 3.11)
  --pip-arg ARG     extra argument for pip install (repeatable), e.g. --pip-arg=--no-index
  --no-venv         do not create or update the venv
  --no-enable       install units but do not enable them
  --bundle DIR      deploy one aircraft's bundle from 'supervisor fleet plan' (DIR =
                    fleet/aircraft-NAME): it is checked first, then replaces the config,
                    formation, mission and rules; the replaced ones go to CONFDIR/previous/
  -h, --help        this help
EOF
}

die() { echo "install.sh: error: $*" >&2; exit 2; }
say() { echo "install.sh: $*"; }

while [ $# -gt 0 ]; do
    case "$1" in
        --prefix) PREFIX=${2:?--prefix needs a directory}; shift 2 ;;
        --prefix=*) PREFIX=${1#*=}; shift ;;
        --destdir) DESTDIR=${2:?--destdir needs a directory}; shift 2 ;;
        --destdir=*) DESTDIR=${1#*=}; shift ;;
        --name) NAME=${2:?--name needs a value}; shift 2 ;;
        --name=*) NAME=${1#*=}; shift ;;
        --source) SOURCE=${2:?--source needs a directory}; shift 2 ;;
        --source=*) SOURCE=${1#*=}; shift ;;
        --python) PYTHON=${2:?--python needs an interpreter}; shift 2 ;;
        --python=*) PYTHON=${1#*=}; shift ;;
        --pip-arg) PIP_ARGS+=("${2:?--pip-arg needs a value}"); shift 2 ;;
        --pip-arg=*) PIP_ARGS+=("${1#*=}"); shift ;;
        --no-venv) MAKE_VENV=0; shift ;;
        --no-enable) ENABLE=0; shift ;;
        --bundle) BUNDLE=${2:?--bundle needs a directory}; shift 2 ;;
        --bundle=*) BUNDLE=${1#*=}; shift ;;
        -h|--help) usage; exit 0 ;;
        *) usage >&2; die "unknown option: $1" ;;
    esac
done

[[ $NAME =~ ^[a-z][a-z0-9-]{0,30}$ ]] || die "--name '$NAME': use lower-case letters, digits and '-'"
PREFIX=${PREFIX:-/opt/$NAME}
if [ -n "$BUNDLE" ]; then
    [ -f "$BUNDLE/supervisor.toml" ] ||
        die "--bundle '$BUNDLE': no supervisor.toml there (a fleet/aircraft-NAME directory that 'supervisor fleet plan' wrote)"
    BUNDLE=$(cd "$BUNDLE" && pwd)
fi
[[ $PREFIX == /* ]] || die "--prefix '$PREFIX' must be an absolute path"
[[ $PREFIX =~ ^[A-Za-z0-9/._-]+$ ]] || die "--prefix '$PREFIX': only letters, digits and / . _ -"
PREFIX=${PREFIX%/}
if [ -n "$DESTDIR" ]; then
    mkdir -p "$DESTDIR"
    DESTDIR=$(cd "$DESTDIR" && pwd)
    [ "$DESTDIR" != / ] || DESTDIR=
fi
[ -f "$HERE/systemd/uav-supervisor.service" ] || die "$HERE does not look like the deploy/ directory"

CONFDIR=/etc/$NAME
ROOT=${DESTDIR}
HOST=1; [ -z "$DESTDIR" ] || HOST=0
if [ "$HOST" = 1 ] && [ "$(id -u)" != 0 ]; then
    die "run as root (sudo), or stage into a directory with --destdir"
fi

# Run a command on the host, or only say what would run when staging.
host() {
    if [ "$HOST" = 1 ]; then
        say "run: $*"
        "$@"
    else
        say "skip (destdir): $*"
    fi
}

# Rewrite the shipped files' defaults to this installation's name and prefix.
render() {
    sed -e "s|/opt/uav-supervisor|@PREFIX@|g" \
        -e "s|uav-supervisor|$NAME|g" \
        -e "s|@PREFIX@|$PREFIX|g" "$1"
}

# Install rendered program file $1 as $2 (mode $3), replacing it only when it changed.
put() {
    local src=$1 dst=$ROOT$2 mode=$3 tmp
    mkdir -p "$(dirname "$dst")"
    tmp=$(mktemp "$dst.XXXXXX")
    render "$src" > "$tmp"
    chmod "$mode" "$tmp"
    if [ -f "$dst" ] && cmp -s "$tmp" "$dst"; then
        rm -f "$tmp"
        say "unchanged: $2"
    else
        mv -f "$tmp" "$dst"
        say "installed: $2"
    fi
}

# Install configuration file $1 as $2 (mode $3) only if there is none yet.
put_config() {
    local src=$1 dst=$ROOT$2 mode=$3
    if [ -e "$dst" ]; then
        if render "$src" | cmp -s - "$dst"; then
            say "unchanged: $2"
        else
            say "kept (edited): $2"
        fi
        return 0
    fi
    mkdir -p "$(dirname "$dst")"
    render "$src" > "$dst.tmp.$$"
    chmod "$mode" "$dst.tmp.$$"
    mv -f "$dst.tmp.$$" "$dst"
    say "installed: $2"
}

# Remove $1 if it is byte for byte one of the earlier shipped versions (sha256 $2...), so
# that put_config installs the current one instead of keeping it as "edited".
replace_if_shipped() {
    local dst=$ROOT$1 sum old
    shift
    [ -e "$dst" ] || return 0
    sum=$(sha256sum "$dst" | cut -d' ' -f1)
    for old in "$@"; do
        if [ "$sum" = "$old" ]; then
            rm -f "$dst"
            say "replacing an earlier release's unedited ${dst#"$ROOT"}"
            return 0
        fi
    done
}

# The .network files an administrator put in for links other than can0 (ours are
# 79-can0-restart and 80-can0; the vendor's in /usr/lib match only containers and VMs), as
# " FILE..." ; empty when networkd runs only can0. A file masked to /dev/null does not count.
networkd_other_links() {
    local f
    for f in "$ROOT"/etc/systemd/network/*.network "$ROOT"/run/systemd/network/*.network; do
        [ -e "$f" ] || continue
        case "$(basename "$f")" in 79-can0-restart.network|80-can0.network) continue ;; esac
        [ "$(readlink -- "$f" 2>/dev/null)" != /dev/null ] || continue
        printf ' %s' "${f#"$ROOT"}"
    done
}

say "installing $NAME into ${DESTDIR:-/} (prefix $PREFIX, config $CONFDIR)"

# 1. The service user (system user, no login, no home of its own besides the state dir).
put "$HERE/sysusers.d/uav-supervisor.conf" "/etc/sysusers.d/$NAME.conf" 0644
host systemd-sysusers "/etc/sysusers.d/$NAME.conf"

# 2. Program files.
put "$HERE/libexec/uav-supervisor-on-failure" "$PREFIX/libexec/$NAME-on-failure" 0755
put "$HERE/README.md" "$PREFIX/share/doc/README.md" 0644

# 3. The venv with the supervisor in it.
VENV=$ROOT$PREFIX/venv
if [ "$MAKE_VENV" = 1 ]; then
    if [ ! -x "$VENV/bin/python" ]; then
        say "creating venv $PREFIX/venv with $("$PYTHON" --version 2>&1)"
        "$PYTHON" -m venv "$VENV"
    else
        say "reusing venv $PREFIX/venv"
    fi
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        ${PIP_ARGS[@]+"${PIP_ARGS[@]}"} "$SOURCE"
    "$VENV/bin/supervisor" --version >/dev/null || die "the installed supervisor does not run"
    say "installed: $PREFIX/venv ($("$VENV/bin/supervisor" --version))"
else
    say "skip: venv (--no-venv); the units expect $PREFIX/venv/bin/supervisor"
fi

# 4. Configuration: never overwrite what is there.
mkdir -p "$ROOT$CONFDIR"
chmod 0750 "$ROOT$CONFDIR"
put_config "$HERE/supervisor.toml.example" "$CONFDIR/supervisor.toml" 0640
put "$HERE/supervisor.toml.example" "$CONFDIR/supervisor.toml.example" 0640
if [ -d "$SOURCE/rules" ] && compgen -G "$SOURCE/rules/*.clp" >/dev/null; then
    for f in "$SOURCE"/rules/*.clp; do
        put_config "$f" "$CONFDIR/rules/$(basename "$f")" 0640
    done
    # Their test cases beside them, so 'supervisor rules test' has cases for a config that
    # runs these (dir = "rules"); kept when edited, like the rules.
    if compgen -G "$SOURCE/rules/tests/*.toml" >/dev/null; then
        for f in "$SOURCE"/rules/tests/*.toml; do
            put_config "$f" "$CONFDIR/rules/tests/$(basename "$f")" 0640
        done
    fi
fi
if compgen -G "$SOURCE/supervisor/data/formations/*.json" >/dev/null; then
    for f in "$SOURCE"/supervisor/data/formations/*.json; do
        put_config "$f" "$CONFDIR/formations/$(basename "$f")" 0640
    done
fi
# 4b. One aircraft's bundle (supervisor fleet plan): a deployment, so unlike the shipped
# defaults it replaces what is there (the replaced files are kept in CONFDIR/previous/). It is
# checked before anything is touched: a bundle that does not check installs nothing.
if [ -n "$BUNDLE" ]; then
    checker=
    if [ -x "$VENV/bin/supervisor" ]; then checker=$VENV/bin/supervisor
    elif command -v supervisor >/dev/null; then checker=$(command -v supervisor)
    fi
    if [ -n "$checker" ]; then
        "$checker" check --config "$BUNDLE/supervisor.toml" >&2 ||
            die "bundle $BUNDLE does not check (above): nothing of it installed"
        say "checked: bundle $BUNDLE"
    else
        say "warning: no supervisor to check bundle $BUNDLE with (--no-venv, none on PATH):" \
            "run 'supervisor check --config $CONFDIR/supervisor.toml' on the aircraft"
    fi
    prev=$ROOT$CONFDIR/previous
    rm -rf "$prev.new"
    mkdir -p "$prev.new"
    for f in supervisor.toml formation.json mission.toml fleet.json rules; do
        [ -e "$ROOT$CONFDIR/$f" ] && cp -a "$ROOT$CONFDIR/$f" "$prev.new/"
    done
    rm -rf "$prev" && mv "$prev.new" "$prev"
    say "kept the replaced configuration in $CONFDIR/previous/"
    for f in "$BUNDLE"/*; do
        [ -f "$f" ] || continue
        dst=$ROOT$CONFDIR/$(basename "$f")
        install -m 0640 "$f" "$dst.tmp.$$" && mv -f "$dst.tmp.$$" "$dst"
        say "deployed: $CONFDIR/$(basename "$f")"
    done
    # the fleet's manifest beside it: which fleet, formation and mission hashes
    if [ -f "$BUNDLE/../fleet.json" ]; then
        install -m 0640 "$BUNDLE/../fleet.json" "$ROOT$CONFDIR/fleet.json"
        say "deployed: $CONFDIR/fleet.json"
    fi
    if [ -d "$BUNDLE/rules" ]; then
        rm -rf "$ROOT$CONFDIR/rules.new"
        cp -a "$BUNDLE/rules" "$ROOT$CONFDIR/rules.new"
        find "$ROOT$CONFDIR/rules.new" -type f -exec chmod 0640 {} +
        rm -rf "$ROOT$CONFDIR/rules" && mv "$ROOT$CONFDIR/rules.new" "$ROOT$CONFDIR/rules"
        say "deployed: $CONFDIR/rules/ ($(find "$BUNDLE/rules" -name '*.clp' | wc -l) rule files)"
    fi
fi
if [ "$HOST" = 1 ]; then
    # Readable by the service's group, writable only by root.
    host chown -R "root:$NAME" "$CONFDIR"
    host find "$CONFDIR" -type d -exec chmod 0750 {} +
else
    say "skip (destdir): chown -R root:$NAME $CONFDIR"
fi

# 5. systemd units, can0, socket buffers.
put "$HERE/systemd/uav-supervisor.service" "/etc/systemd/system/$NAME.service" 0644
put "$HERE/systemd/uav-supervisor-failure@.service" "/etc/systemd/system/$NAME-failure@.service" 0644
# Earlier releases shipped an 80-can0.network with RestartSec=100ms, which leaves can0 down for
# good on drivers that cannot restart from bus-off (slcan, gs_usb): an unedited copy of one of
# them is replaced; an edited one that still sets RestartSec= gets a warning.
replace_if_shipped "/etc/systemd/network/80-can0.network" \
    fe30c1db088152a48d079676f0dcb599febd7218b2910db8f4ea5bacc0303cbc \
    bfda239eef5a025bf4b5fcc795160bcaccbca3ea8f85b398918709a1c42a256f
put_config "$HERE/network/79-can0-restart.network" "/etc/systemd/network/79-can0-restart.network" 0644
put_config "$HERE/network/80-can0.network" "/etc/systemd/network/80-can0.network" 0644
if grep -qs '^[[:space:]]*RestartSec[[:space:]]*=' "$ROOT/etc/systemd/network/80-can0.network"; then
    say "warning: /etc/systemd/network/80-can0.network sets RestartSec=, which the kernel" \
        "refuses for drivers that cannot restart from bus-off (slcan, gs_usb): networkd then" \
        "leaves can0 down. Move it to 79-can0-restart.network (matched by driver)."
fi
put "$HERE/sysctl.d/60-uav-supervisor-can.conf" "/etc/sysctl.d/60-$NAME-can.conf" 0644

host sysctl -q -p "/etc/sysctl.d/60-$NAME-can.conf"
host systemctl daemon-reload
if [ "$ENABLE" = 1 ]; then
    host systemctl enable "$NAME.service"
    host systemctl enable --now systemd-networkd.service
    # Enabling networkd also enables its wait-online service (Also=), which waits until a
    # link networkd runs is online: can0 never is (RequiredForOnline=no, no address), so
    # where networkd runs nothing else it would hold network-online.target for two minutes.
    others=$(networkd_other_links)
    if [ "$HOST" = 1 ] && systemctl is-enabled --quiet NetworkManager.service 2>/dev/null; then
        say "NetworkManager runs the other links: systemd-networkd-wait-online is not needed"
        host systemctl disable systemd-networkd-wait-online.service
    elif [ -n "$others" ]; then
        say "kept: systemd-networkd-wait-online (networkd also runs$others; can0 is" \
            "RequiredForOnline=no)"
    else
        say "networkd runs only can0, which is never 'online': disabling" \
            "systemd-networkd-wait-online (it would hold network-online.target for 2 minutes)"
        host systemctl disable systemd-networkd-wait-online.service
    fi
    host networkctl reload
else
    say "skip: enabling units (--no-enable)"
fi

say "done. Next: edit $CONFDIR/supervisor.toml, run '$PREFIX/venv/bin/supervisor doctor" \
    "--config $CONFDIR/supervisor.toml', then 'systemctl start $NAME'"

#!/usr/bin/env bash
# Installs the Debian packages of install/debian-packages.txt that are missing; does nothing when
# all are installed. Used by the Makefile (make run, make test) and by the Dockerfile, so the two
# cannot drift. Runs apt-get directly as root, through sudo otherwise; on failure prints one line
# naming the missing packages and exits 1.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
list="${1:-$here/debian-packages.txt}"

if ! command -v dpkg-query >/dev/null 2>&1; then
    echo "morphofold: install/install-system-packages.sh needs a Debian 12 system (no dpkg-query here); install the packages of $list by hand" >&2
    exit 1
fi

mapfile -t wanted < <(sed -e 's/#.*//' -e 's/[[:space:]]//g' "$list" | grep -v '^$')
missing=()
for pkg in "${wanted[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$pkg")
    fi
done
[ "${#missing[@]}" -eq 0 ] && exit 0

echo "morphofold: installing Debian packages: ${missing[*]}"
if [ "$(id -u)" -eq 0 ]; then
    sudo=()
elif command -v sudo >/dev/null 2>&1; then
    sudo=(sudo)
else
    echo "morphofold: missing Debian packages ${missing[*]} and not root (no sudo): run 'apt-get install ${missing[*]}' as root" >&2
    exit 1
fi
log="$(mktemp)"
if ! { "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -q \
       && "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"; } >"$log" 2>&1; then
    still=()
    for pkg in "${missing[@]}"; do
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || still+=("$pkg")
    done
    echo "morphofold: could not install Debian packages ${still[*]:-${missing[*]}} (apt-get: $(tail -n 1 "$log"))" >&2
    rm -f "$log"
    exit 1
fi
rm -f "$log"

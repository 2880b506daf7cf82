#!/bin/sh
# Install the benchmark's peers (Debian/Ubuntu, as root): CuraEngine and PrusaSlicer, and
# unpack Cura's printer definitions (fdmprinter.def.json and the extruder definitions)
# from the `cura` package without installing Cura itself.  Idempotent: run it again freely.
#
#   sudo sh bench/install_peers.sh      # definitions go to ~/.cache/lipro-bench/cura
#   CURA_DEFS_DIR=/opt/cura-defs sh bench/install_peers.sh
set -eu

DEST=${CURA_DEFS_DIR:-"${XDG_CACHE_HOME:-$HOME/.cache}/lipro-bench/cura"}
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y --no-install-recommends cura-engine prusa-slicer

if [ ! -f "$DEST/definitions/fdmprinter.def.json" ]; then
    WORK=$(mktemp -d)
    trap 'rm -rf "$WORK"' EXIT
    chmod 755 "$WORK"  # lets apt's _apt user write the download there
    (cd "$WORK" && apt-get download cura)
    dpkg -x "$WORK"/cura_*.deb "$WORK/root"
    RES=$(dirname "$(find "$WORK/root" -name fdmprinter.def.json -path '*definitions*' | head -n 1)")
    if [ ! -f "$RES/fdmprinter.def.json" ]; then
        echo "install_peers: fdmprinter.def.json not found in the cura package" >&2
        exit 1
    fi
    mkdir -p "$DEST"
    rm -rf "$DEST/definitions" "$DEST/extruders"
    cp -r "$RES" "$DEST/definitions"
    cp -r "$(dirname "$RES")/extruders" "$DEST/extruders"
fi

echo "CuraEngine: $(command -v CuraEngine || echo missing)"
echo "PrusaSlicer: $(command -v prusa-slicer || echo missing)"
echo "Cura definitions: $DEST/definitions/fdmprinter.def.json"

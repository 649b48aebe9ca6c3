#!/usr/bin/env bash
# Fetches a second set of photographs, none of which the detector was ever
# tuned or checked on before this set was added: the nature photographs of
# Debian's mate-backgrounds package. `evaluate --photos DIR` reads them like
# the main set, so the same report on them tells whether its figures hold on
# photographs the work on the detector never saw.
#
#   scripts/fetch-held-out-photos.sh [DIR]   (default DIR: target/photos-held-out)
#
# Writes DIR/<name>.jpg and DIR/manifest.tsv in the format of fetch-photos.sh
# (its header explains the categories). Idempotent; needs apt-get and dpkg-deb.
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=${1:-target/photos-held-out}
mkdir -p "$DIR"
WORK="$DIR/.download"
PKG=mate-backgrounds
PKG_DIR=usr/share/backgrounds/mate/nature

# name | file inside $PKG_DIR | licence | category
PHOTOS=$(cat <<'EOF'
fresh_flower|FreshFlower.jpg|GPL-2+ (Jens Ansorg)|hue
garden|Garden.jpg|GPL-2+ (Charles Barbin)|hue
two_wings|TwoWings.jpg|GPL-2+ (Charles Barbin, Hylke Bons)|hue
yellow_flower|YellowFlower.jpg|GPL-2+ (Charles Barbin)|hue
wood|Wood.jpg|GPL-2+ (Jean-François Fortin Tam)|pale
aqua|Aqua.jpg|GPL-2+ (Charles Barbin)|pale
storm|Storm.jpg|GPL-2+ (Sergey Nazarov)|dark
dune|Dune.jpg|GPL-2+ (Marco Cogoni, Hylke Bons)|plain
blinds|Blinds.jpg|GPL-2+ (Lennart Poettering, Andrea Cimitan)|plain
green_meadow|GreenMeadow.jpg|GPL-2+ (Timothy Schellhase, Lapo Calamandrei)|plain
rain_drops|RainDrops.jpg|GPL-2+ (blackcombwhistler07)|plain
lady_bird|LadyBird.jpg|GPL-2+ (Charles Barbin)|plain
EOF
)

need=0
while IFS='|' read -r name _ _ _; do
    [[ -f "$DIR/$name.jpg" ]] || need=1
done <<<"$PHOTOS"
if ((need)); then
    echo "fetching $PKG (Debian)"
    mkdir -p "$WORK"
    (cd "$WORK" && apt-get download "$PKG")
    dpkg-deb -x "$(ls "$WORK"/"$PKG"_*.deb | head -n 1)" "$WORK/x"
fi

manifest="$DIR/manifest.tsv"
printf 'name\tfile\tpackage\tlicence\tcategory\torigin\n' >"$manifest.tmp"
while IFS='|' read -r name file licence category; do
    out="$name.jpg"
    [[ -f "$DIR/$out" ]] || cp "$WORK/x/$PKG_DIR/$file" "$DIR/$out"
    printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$name" "$out" "$PKG" "$licence" "$category" "$PKG_DIR/$file" >>"$manifest.tmp"
done <<<"$PHOTOS"
mv "$manifest.tmp" "$manifest"
rm -rf "$WORK"
echo "$(($(wc -l <"$manifest") - 1)) photographs in $DIR (manifest.tsv)"

#!/usr/bin/env bash
# Fetches a photograph set on which the detector was never tuned or checked
# before the set was added, so that `evaluate --photos DIR` on it tells
# whether the main set's figures hold on photographs the work never saw.
#
#   scripts/fetch-held-out-photos.sh [SET] [DIR]
#
#   SET mate    (default) the 12 nature photographs of Debian's mate-backgrounds;
#               DIR defaults to target/photos-held-out. Held out until 7e6f353,
#               whose saturation ceilings were built from its misses.
#   SET lomiri  the 15 photographs of Debian's lomiri-wallpapers-16.04 and
#               lomiri-wallpapers-20.04 (the graphics among their files left
#               out); DIR defaults to target/photos-held-out-lomiri.
#
# Writes DIR/<name>.jpg and DIR/manifest.tsv in the format of fetch-photos.sh
# (its header explains the categories). Idempotent; needs apt-get and dpkg-deb.
set -euo pipefail
cd "$(dirname "$0")/.."
SET=${1:-mate}

# name | Debian package | file inside the package | licence | category
case $SET in
mate)
    DIR=${2:-target/photos-held-out}
    M=usr/share/backgrounds/mate/nature
    PHOTOS=$(cat <<EOF
fresh_flower|mate-backgrounds|$M/FreshFlower.jpg|GPL-2+ (Jens Ansorg)|hue
garden|mate-backgrounds|$M/Garden.jpg|GPL-2+ (Charles Barbin)|hue
two_wings|mate-backgrounds|$M/TwoWings.jpg|GPL-2+ (Charles Barbin, Hylke Bons)|hue
yellow_flower|mate-backgrounds|$M/YellowFlower.jpg|GPL-2+ (Charles Barbin)|hue
wood|mate-backgrounds|$M/Wood.jpg|GPL-2+ (Jean-François Fortin Tam)|pale
aqua|mate-backgrounds|$M/Aqua.jpg|GPL-2+ (Charles Barbin)|pale
storm|mate-backgrounds|$M/Storm.jpg|GPL-2+ (Sergey Nazarov)|dark
dune|mate-backgrounds|$M/Dune.jpg|GPL-2+ (Marco Cogoni, Hylke Bons)|plain
blinds|mate-backgrounds|$M/Blinds.jpg|GPL-2+ (Lennart Poettering, Andrea Cimitan)|plain
green_meadow|mate-backgrounds|$M/GreenMeadow.jpg|GPL-2+ (Timothy Schellhase, Lapo Calamandrei)|plain
rain_drops|mate-backgrounds|$M/RainDrops.jpg|GPL-2+ (blackcombwhistler07)|plain
lady_bird|mate-backgrounds|$M/LadyBird.jpg|GPL-2+ (Charles Barbin)|plain
EOF
    )
    ;;
lomiri)
    DIR=${2:-target/photos-held-out-lomiri}
    # Neither package has a photograph that is dark all over; the two with the
    # most dark ground (backlit grass, a forest gorge) stand for that category,
    # and the evaluation darkens them further (its night versions).
    L=lomiri-wallpapers-16.04
    B=usr/share/backgrounds
    PHOTOS=$(cat <<EOF
red_bowl|$L|$B/Picture_0B_by_freespace.jpg|CC-BY-4.0 (Trevor "Freespace")|hue
brushes|$L|$B/Picture_1A_by_freespace.jpg|CC-BY-4.0 (Trevor "Freespace")|hue
wine|$L|$B/Wine_by_Jakkub_Mede.jpg|CC-BY-4.0 (Jakub Mede)|hue
aitzgorri|$L|$B/aitzgorri_by_Aitzol_Berasategi.jpg|CC-BY-4.0 (Aitzol Berasategi)|hue
bridge|$L|$B/Bridge_by_Sander_Klootwijk.jpg|CC-BY-SA-4.0 (Sander Klootwijk)|pale
clock|$L|$B/greentock_by_Peter_Nerlich.jpg|CC-BY-SA-4.0 (Peter Nerlich)|pale
lamp|$L|$B/free_by_Peter_Nerlich.jpg|CC-BY-SA-4.0 (Peter Nerlich)|pale
seeding|$L|$B/seeding_by_Clements_Engelhardt.jpg|CC0-1.0 (Clemens Engelhardt)|dark
gorge|$L|$B/life_by_Aitzol_Berasategi.jpg|CC-BY-4.0 (Aitzol Berasategi)|dark
dragonfly|$L|$B/Dragonfly_by_Bolly.jpg|CC-BY-SA-4.0 ("Bolly")|plain
friends|$L|$B/friends_by_Aitzol_Berasategi.jpg|CC-BY-4.0 (Aitzol Berasategi)|plain
picos|$L|$B/picosdeeuropa_by_Aitzol_Berasategi.jpg|CC-BY-4.0 (Aitzol Berasategi)|plain
sunset|$L|$B/sunset_by_Aitzol_Berasategi.jpg|CC-BY-4.0 (Aitzol Berasategi)|plain
plaster|$L|$B/analogpattern_by_Peter_Nerlich.jpg|CC-BY-SA-4.0 (Peter Nerlich)|plain
nuthatch|lomiri-wallpapers-20.04|$B/Kleiber_by_Lukas_Baubkus.jpg|CC-BY-SA-3.0 (Lukas Baubkus)|plain
EOF
    )
    ;;
*)
    echo "unknown set $SET (mate or lomiri)" >&2
    exit 2
    ;;
esac

mkdir -p "$DIR"
WORK="$DIR/.download"
# Each package whose photographs are not all in DIR yet is fetched and
# unpacked once.
while read -r pkg; do
    need=0
    while IFS='|' read -r name p _ _ _; do
        [[ $p == "$pkg" && ! -f "$DIR/$name.jpg" ]] && need=1
    done <<<"$PHOTOS"
    ((need)) || continue
    echo "fetching $pkg (Debian)"
    mkdir -p "$WORK/$pkg"
    # apt-get reads nothing, but the loop's list is on standard input.
    (cd "$WORK/$pkg" && apt-get download "$pkg" </dev/null)
    dpkg-deb -x "$(ls "$WORK/$pkg/$pkg"_*.deb | head -n 1)" "$WORK/$pkg/x"
done < <(cut -d'|' -f2 <<<"$PHOTOS" | sort -u)

manifest="$DIR/manifest.tsv"
printf 'name\tfile\tpackage\tlicence\tcategory\torigin\n' >"$manifest.tmp"
while IFS='|' read -r name pkg file licence category; do
    out="$name.jpg"
    # Copied under another name first: an interrupted copy is not taken
    # for a photograph the next run.
    if [[ ! -f "$DIR/$out" ]]; then
        cp "$WORK/$pkg/x/$file" "$DIR/$out.part"
        mv "$DIR/$out.part" "$DIR/$out"
    fi
    printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$name" "$out" "$pkg" "$licence" "$category" "$file" >>"$manifest.tmp"
done <<<"$PHOTOS"
mv "$manifest.tmp" "$manifest"
rm -rf "$WORK"
echo "$(($(wc -l <"$manifest") - 1)) photographs in $DIR (manifest.tsv)"

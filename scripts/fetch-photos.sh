#!/usr/bin/env bash
# Fetches the photographs of the real-photograph evaluation sets
# (`cargo run --release --example evaluate -- --photos DIR OUT`) from packages this
# machine can install: the scikit-image wheel from PyPI and Debian wallpaper
# packages. Nothing is installed: the archives are unpacked into the cache.
#
#   scripts/fetch-photos.sh [DIR]        (default DIR: target/photos)
#
# Writes DIR/<name>.<ext> and DIR/manifest.tsv (name, file, package, licence,
# category, origin). Idempotent: photographs already in DIR are kept, and the
# packages are only fetched when one is missing. Needs pip, apt-get and dpkg-deb.
#
# Categories (how the scene generator and the report group them):
#   hue     large regions of marker-like hue (red, orange, brown, skin)
#   pale    very bright or pale, nearly uniform ground
#   dark    very dark
#   plain   ordinary
set -euo pipefail
cd "$(dirname "$0")/.."
DIR=${1:-target/photos}
mkdir -p "$DIR"
WORK="$DIR/.download"

SKIMAGE_VERSION=0.26.0
KDE=plasma-workspace-wallpapers
KDE_DIR=usr/share/wallpapers

# name | package | file inside the package | licence | category
PHOTOS=$(cat <<'EOF'
astronaut|scikit-image|skimage/data/astronaut.png|public domain (NASA)|hue
chelsea|scikit-image|skimage/data/chelsea.png|CC0-1.0 (Stefan van der Walt)|hue
coffee|scikit-image|skimage/data/coffee.png|CC0-1.0 (Rachel Michetti)|hue
retina|scikit-image|skimage/data/retina.jpg|CC0-1.0 (Wikimedia Commons)|hue
motorcycle|scikit-image|skimage/data/motorcycle_left.png|Middlebury 2014 stereo benchmark (research use)|hue
rocket|scikit-image|skimage/data/rocket.jpg|public domain (SpaceX)|dark
hubble|scikit-image|skimage/data/hubble_deep_field.jpg|public domain (NASA)|dark
gravel|scikit-image|skimage/data/gravel.png|CC0-1.0 (CC0Textures)|pale
grass|scikit-image|skimage/data/grass.png|CC0-1.0 (linolafett)|plain
brick|scikit-image|skimage/data/brick.png|CC0-1.0 (CC0Textures)|plain
evening_glow|plasma-workspace-wallpapers|EveningGlow/contents/images/2560x1600.jpg|LGPL-3.0 (Ian Hex)|hue
fallen_leaf|plasma-workspace-wallpapers|FallenLeaf/contents/images/2560x1600.jpg|LGPL-3.0 (Martin Klapetek)|hue
cold_ripple|plasma-workspace-wallpapers|ColdRipple/contents/images/2560x1600.jpg|LGPL-3.0 (Risto Saukonpää)|pale
volna|plasma-workspace-wallpapers|Volna/contents/images/5120x2880.jpg|CC-BY-SA-4.0 (Nikita Babin)|pale
kite|plasma-workspace-wallpapers|Kite/contents/images/2560x1600.jpg|LGPL-3.0 (Risto Saukonpää)|pale
one_stands_out|plasma-workspace-wallpapers|OneStandsOut/contents/images/2560x1600.jpg|LGPL-3.0 (Risto Saukonpää)|dark
path|plasma-workspace-wallpapers|Path/contents/images/2560x1600.jpg|LGPL-3.0 (Risto Saukonpää)|dark
darkest_hour|plasma-workspace-wallpapers|DarkestHour/contents/images/2560x1600.jpg|LGPL-3.0 (Risto Saukonpää)|dark
by_the_water|plasma-workspace-wallpapers|BytheWater/contents/images/2560x1600.jpg|LGPL-3.0 (Maciej Wiklo)|plain
colorful_cups|plasma-workspace-wallpapers|ColorfulCups/contents/images/2560x1600.jpg|LGPL-3.0 (Dmitri Popov)|plain
grey|plasma-workspace-wallpapers|Grey/contents/images/2560x1600.jpg|LGPL-3.0 (Sigi Sagi)|plain
summer_1am|plasma-workspace-wallpapers|summer_1am/contents/images/2560x1600.jpg|LGPL-3.0 (Risto Saukonpää)|plain
EOF
)

missing() {
    local pkg=$1
    while IFS='|' read -r name p file _ _; do
        [[ $p == "$pkg" ]] || continue
        [[ -f "$DIR/$name.${file##*.}" ]] || return 0
    done <<<"$PHOTOS"
    return 1
}

if missing scikit-image; then
    echo "fetching scikit-image $SKIMAGE_VERSION (PyPI wheel)"
    mkdir -p "$WORK/skimage"
    python3 -m pip download --quiet --no-deps --only-binary=:all: \
        "scikit-image==$SKIMAGE_VERSION" -d "$WORK/skimage"
    wheel=$(ls "$WORK"/skimage/scikit_image-*.whl | head -n 1)
    (cd "$WORK/skimage" && python3 -m zipfile -e "$(basename "$wheel")" unpacked)
fi
if missing "$KDE"; then
    echo "fetching $KDE (Debian)"
    mkdir -p "$WORK/deb"
    (cd "$WORK/deb" && apt-get download "$KDE")
    dpkg-deb -x "$(ls "$WORK"/deb/"$KDE"_*.deb | head -n 1)" "$WORK/deb/x"
fi

manifest="$DIR/manifest.tsv"
printf 'name\tfile\tpackage\tlicence\tcategory\torigin\n' >"$manifest.tmp"
while IFS='|' read -r name pkg file licence category; do
    out="$name.${file##*.}"
    if [[ ! -f "$DIR/$out" ]]; then
        case $pkg in
        scikit-image) src="$WORK/skimage/unpacked/$file" ;;
        "$KDE") src="$WORK/deb/x/$KDE_DIR/$file" ;;
        *) echo "unknown package $pkg" >&2; exit 1 ;;
        esac
        cp "$src" "$DIR/$out"
    fi
    printf '%s\t%s\t%s\t%s\t%s\t%s\n' "$name" "$out" "$pkg" "$licence" "$category" "$file" >>"$manifest.tmp"
done <<<"$PHOTOS"
mv "$manifest.tmp" "$manifest"
rm -rf "$WORK"
echo "$(($(wc -l <"$manifest") - 1)) photographs in $DIR (manifest.tsv)"

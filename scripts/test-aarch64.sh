#!/usr/bin/env bash
# Cross-compiles colormark with its tests for aarch64-unknown-linux-gnu (the
# Raspberry Pi 4B's target) and runs them under qemu user emulation.
#
# rustup cannot add targets on this machine kind, so this uses Debian's packaged
# Rust (rustc-web, whose arm64 std comes as libstd-rust-web-dev:arm64), Debian's
# cross linker and qemu-aarch64-static. Missing pieces are installed with apt
# (needs root, as in CI); when they are all present apt is not touched.
#
# Usage: scripts/test-aarch64.sh [extra `cargo test` arguments, e.g. a test name]
set -euo pipefail
cd "$(dirname "$0")/.."

TARGET=aarch64-unknown-linux-gnu
# Debian's toolchain lives in /usr/bin; call it by path so rustup's proxies in
# ~/.cargo/bin (which have no arm64 std) are never picked up.
DEB_RUSTC=/usr/bin/rustc
DEB_RUSTDOC=/usr/bin/rustdoc
DEB_CARGO=/usr/bin/cargo
ARM64_STD=/usr/lib/rustlib/$TARGET/lib
ARM64_LIBC_HEADERS=/usr/aarch64-linux-gnu/include/stdio.h
# libc6-dev-arm64-cross: criterion (a dev-dependency) pulls in `alloca`, which
# compiles C for the target and needs its libc headers.
PACKAGES=(rustc-web cargo-web "libstd-rust-web-dev:arm64" gcc-aarch64-linux-gnu
    libc6-dev-arm64-cross qemu-user-static)

have_tools() {
    [[ -x $DEB_RUSTC && -x $DEB_CARGO && -d $ARM64_STD && -f $ARM64_LIBC_HEADERS ]] &&
        command -v aarch64-linux-gnu-gcc >/dev/null &&
        command -v qemu-aarch64-static >/dev/null
}

if ! have_tools; then
    echo "== installing the Debian cross toolchain: ${PACKAGES[*]}"
    sudo=()
    if [[ $(id -u) -ne 0 ]]; then
        command -v sudo >/dev/null || {
            echo "error: not root and no sudo; install as root: apt-get install ${PACKAGES[*]}" >&2
            exit 1
        }
        sudo=(sudo -n)
    fi
    if ! dpkg --print-foreign-architectures | grep -qx arm64; then
        "${sudo[@]}" dpkg --add-architecture arm64
    fi
    "${sudo[@]}" apt-get update -q
    # No stdin in CI: never prompt.
    "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -q --no-install-recommends "${PACKAGES[@]}"
    have_tools || { echo "error: tools still missing after apt-get install" >&2; exit 1; }
fi

echo "== $($DEB_RUSTC --version) (Debian) for $TARGET, under $(qemu-aarch64-static --version | sed -n 1p)"
export RUSTC=$DEB_RUSTC
# Doctests are cross-compiled by newer cargo too; they need the same std.
[[ -x $DEB_RUSTDOC ]] && export RUSTDOC=$DEB_RUSTDOC
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
# No `-L /usr/aarch64-linux-gnu`: with it qemu makes threaded programs hang.
# It is not needed: libc6:arm64 (multiarch, pulled in by the arm64 std) puts
# the loader at /lib/ld-linux-aarch64.so.1 where the binaries look for it.
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER=qemu-aarch64-static
# No debuginfo for this build: linking the test binaries with it made the cold
# build about twice as slow here (panics still give file:line, backtraces only
# lose line numbers).
export CARGO_PROFILE_RELEASE_DEBUG=0
# Release: the property tests render and detect 1280x720 scenes, far too slow
# unoptimised under emulation. Own target dir so the host build is not rebuilt.
# The dependencies unoptimised: building them was most of this script's time
# (7.9 of 10 minutes in CI's selection), and what the tests run of them is
# mostly generic code (nalgebra, rayon's iterators), which is compiled into
# colormark at its own level; colormark and its NEON kernels stay at the
# release profile's. Measured on this machine kind, each with other builds
# running beside it: the cross build 7m54s -> 3m02s, the unit tests under
# qemu 77 -> 74 s.
time "$DEB_CARGO" test --locked --release --target "$TARGET" \
    --target-dir target/aarch64 \
    --config 'profile.release.package."*".opt-level=0' "$@"

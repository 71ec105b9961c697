#!/usr/bin/env bash
# System libraries surfanim needs that pip cannot install: Mesa's EGL and its software
# rasteriser for headless OpenGL (the GPU driver takes over where there is one), and a C++
# compiler for the one extension pip builds from source (meshoptimizer), and jq for the
# README's `--json | jq` example.
# Installs them with apt when they are missing; does nothing when they are there.
set -euo pipefail

have_lib() { ldconfig -p 2>/dev/null | grep -q "$1"; }

missing=()
have_lib "libEGL.so.1" || missing+=(libegl1)
have_lib "libEGL_mesa.so.0" || missing+=(libegl-mesa0)
{ ls /usr/lib/*/dri/swrast_dri.so /usr/lib/*/dri/*_dri.so >/dev/null 2>&1; } || missing+=(libgl1-mesa-dri)
have_lib "libgbm.so.1" || missing+=(libgbm1)
# meshoptimizer (GLB --compress meshopt) is built from source by pip: it needs a C++ compiler.
{ command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1; } || missing+=(g++)
# The README pipes `--json` output through jq; its quick start runs in the suite as written.
command -v jq >/dev/null 2>&1 || missing+=(jq)

if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
  echo "surfanim needs ${missing[*]} (headless OpenGL); install them with your package manager" >&2
  exit 1
fi
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
echo "installing system packages: ${missing[*]}"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"

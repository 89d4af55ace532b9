#!/usr/bin/env bash
# Rebuild src/jugglerl/viz/assets/three.bundle.min.js: the parts of three.js the HTML viewer uses
# (plus OrbitControls), bundled into one minified IIFE that defines the global THREE, so a viewer
# page can inline it and open offline. Needs node + npm (the npm registry); not part of CI or install.
#   bash scripts/vendor_three.sh            # then commit the two files under viz/assets/
set -euo pipefail
THREE_VERSION=0.187.0
ESBUILD_VERSION=0.28.2
root="$(cd "$(dirname "$0")/.." && pwd)"
assets="$root/src/jugglerl/viz/assets"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
npm init -y >/dev/null
npm install --no-audit --no-fund --silent "three@$THREE_VERSION" "esbuild@$ESBUILD_VERSION"
cat > entry.js <<'JS'
export {
  AmbientLight, BoxGeometry, BufferAttribute, BufferGeometry, CircleGeometry, Color, CylinderGeometry,
  DirectionalLight, DoubleSide, GridHelper, Group, Line, LineBasicMaterial, LineLoop, Mesh,
  MeshBasicMaterial, MeshStandardMaterial, PerspectiveCamera, PlaneGeometry, Points, PointsMaterial,
  Quaternion, RingGeometry, Scene, SphereGeometry, Vector3, WebGLRenderer, REVISION,
} from "three";
export { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";
JS
npx esbuild entry.js --bundle --minify --format=iife --global-name=THREE --legal-comments=inline \
  --target=es2020 \
  --banner:js="/*! three.js $THREE_VERSION | (c) 2010-2026 three.js authors | MIT licence: three.LICENSE.txt */" \
  --outfile="$assets/three.bundle.min.js"
cp node_modules/three/LICENSE "$assets/three.LICENSE.txt"
echo "three.js $THREE_VERSION (MIT), bundled with esbuild $ESBUILD_VERSION by scripts/vendor_three.sh" \
  > "$assets/three.VERSION.txt"
ls -l "$assets"

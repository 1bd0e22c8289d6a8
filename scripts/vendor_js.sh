#!/usr/bin/env bash
# Copies the viewer's JavaScript from npm packages, unchanged: three.js (the 3D player) and swagger-ui-dist (the
# API pages at /docs), so that nothing is fetched from a CDN and there is no build step.
#   bash scripts/vendor_js.sh [THREE_VERSION] [SWAGGER_UI_VERSION]
set -euo pipefail
THREE="${1:-0.188.0}"
SWAGGER="${2:-5.36.0}"
cd "$(dirname "$0")/.."
dest=src/trustmotion/serve/viewer/vendor
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && npm pack "three@$THREE" "swagger-ui-dist@$SWAGGER" >/dev/null)
mkdir -p "$work/three" "$work/swagger"
tar xzf "$work/three-$THREE.tgz" -C "$work/three"
tar xzf "$work/swagger-ui-dist-$SWAGGER.tgz" -C "$work/swagger"
cp "$work/three/package/build/three.module.js" "$work/three/package/build/three.core.js" \
   "$work/three/package/examples/jsm/controls/OrbitControls.js" "$dest/"
cp "$work/three/package/LICENSE" "$dest/THREE_LICENSE"
cp "$work/swagger/package/swagger-ui-bundle.js" "$work/swagger/package/swagger-ui-bundle.js.LICENSE.txt" \
   "$work/swagger/package/swagger-ui.css" "$dest/"
cp "$work/swagger/package/LICENSE" "$dest/SWAGGER_UI_LICENSE"
cp "$work/swagger/package/NOTICE" "$dest/SWAGGER_UI_NOTICE"
echo "three@$THREE and swagger-ui-dist@$SWAGGER copied into $dest"

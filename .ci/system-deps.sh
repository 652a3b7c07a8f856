#!/usr/bin/env bash
# System libraries MuJoCo needs for offscreen (EGL) rendering. Installs them only if missing and only as root.
set -u
need=0
for lib in libEGL.so.1 libGL.so.1 libOSMesa.so; do
  ldconfig -p 2>/dev/null | grep -q "$lib" || need=1
done
[ "$need" = 0 ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "installing EGL/Mesa libraries for MuJoCo rendering" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
      libegl1 libgl1 libgles2 libosmesa6 >/dev/null) || echo "warning: could not install EGL/Mesa libraries; MuJoCo rendering may fail" >&2
else
  echo "warning: EGL/Mesa libraries missing and not root; MuJoCo rendering may fail" >&2
fi
exit 0

#!/usr/bin/env bash
# System libraries MuJoCo needs for offscreen (EGL) rendering, and the virtual X server (Xvfb) the teleop tests
# open their windows on (tests/teleop/test_x11.py; skipped without it). Installs what is missing, only as root.
set -u
pkgs=()
for lib in libEGL.so.1 libGL.so.1 libOSMesa.so; do
  ldconfig -p 2>/dev/null | grep -q "$lib" || { pkgs+=(libegl1 libgl1 libgles2 libosmesa6); break; }
done
command -v Xvfb >/dev/null 2>&1 || pkgs+=(xvfb)
[ "${#pkgs[@]}" = 0 ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "installing ${pkgs[*]} (MuJoCo rendering, the teleop window tests)" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${pkgs[@]}" >/dev/null) \
    || echo "warning: could not install ${pkgs[*]}; MuJoCo rendering may fail, the X11 teleop tests skip" >&2
else
  echo "warning: ${pkgs[*]} missing and not root; MuJoCo rendering may fail, the X11 teleop tests skip" >&2
fi
exit 0

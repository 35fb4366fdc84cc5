#!/usr/bin/env bash
# Installs what this project needs beyond the Rust toolchain. Idempotent.
#   scripts/setup.sh          system packages for the tests (Mesa's Vulkan CPU driver for the wgpu test,
#                             Chromium and ChromeDriver for the editor's browser test),
#                             rustfmt and clippy, and the default text encoder's weights
#                             (scripts/fetch_models.sh)
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1; then
  need_apt+=(mesa-vulkan-drivers)
fi
if [ ${#need_apt[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null 2>&1; then
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    echo "setup: installing ${need_apt[*]}" >&2
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}" >/dev/null
  else
    echo "setup: please install Mesa's Vulkan drivers (lavapipe) for the wgpu test: ${need_apt[*]}" >&2
    exit 1
  fi
fi

# the editor's browser test drives Debian's Chromium through ChromeDriver; where it cannot be
# installed the test says so and skips
if ! command -v chromedriver >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  echo "setup: installing chromium chromium-driver" >&2
  { $SUDO apt-get update -qq &&
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends chromium chromium-driver >/dev/null; } ||
    echo "setup: Chromium could not be installed; the browser test will skip" >&2
fi

# the formatter and the linter the test command runs
for tool in fmt clippy; do
  if ! cargo "$tool" --version >/dev/null 2>&1; then
    component=$([ "$tool" = fmt ] && echo rustfmt || echo clippy)
    echo "setup: installing the $component component" >&2
    rustup component add "$component"
  fi
done

scripts/fetch_models.sh

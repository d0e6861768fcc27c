#!/usr/bin/env bash
# System packages for the ManiSkill (SAPIEN) trajectory generator on a CPU-only Debian 12 host.
#
# SAPIEN 3 needs a Vulkan device even for state observations. Debian 12's own Mesa 22 lavapipe
# (software Vulkan) is rejected by SAPIEN (it lacks descriptorBindingPartiallyBound); Mesa 25 from
# bookworm-backports works. This script adds bookworm-backports, installs Mesa's Vulkan drivers and
# the Vulkan loader from it, and checks that a Vulkan device is visible.
#
# Idempotent: safe to run again on a machine where it already ran. Run as root.
set -euo pipefail

if [[ "$(id -u)" -ne 0 ]]; then
    echo "install-system.sh: must run as root (apt-get)" >&2
    exit 1
fi

# shellcheck disable=SC1091
. /etc/os-release
if [[ "${ID:-}" != "debian" || "${VERSION_CODENAME:-}" != "bookworm" ]]; then
    echo "install-system.sh: expected Debian 12 (bookworm), found ${PRETTY_NAME:-unknown}" >&2
    exit 1
fi

export DEBIAN_FRONTEND=noninteractive

backports_list=/etc/apt/sources.list.d/bookworm-backports.sources
if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
    tmp_list="$(mktemp "${backports_list}.XXXXXX")"
    cat >"${tmp_list}" <<'EOF'
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
    chmod 0644 "${tmp_list}"
    mv -f "${tmp_list}" "${backports_list}"
fi

apt-get update
apt-get install -y --no-install-recommends -t bookworm-backports \
    mesa-vulkan-drivers libvulkan1 vulkan-tools

mesa_version="$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers)"
mesa_major="${mesa_version%%.*}"
mesa_major="${mesa_major##*:}"
if (( mesa_major < 25 )); then
    echo "install-system.sh: mesa-vulkan-drivers ${mesa_version} installed; SAPIEN needs Mesa >= 25" >&2
    exit 1
fi

if ! vulkaninfo --summary >/tmp/vulkaninfo-summary.txt 2>&1; then
    cat /tmp/vulkaninfo-summary.txt >&2
    echo "install-system.sh: vulkaninfo found no usable Vulkan device" >&2
    exit 1
fi
grep -E "deviceName|driverInfo|apiVersion" /tmp/vulkaninfo-summary.txt || true
echo "install-system.sh: mesa-vulkan-drivers ${mesa_version} ready"

#!/usr/bin/env bash
# Install the on-chair set and its config on the chair's computer (run there
# as root). The board's .deb (tools/board/build) does the same; this is the
# path by hand. Usage: install.sh DIR_WITH_BINARIES   (for example target/board/bin)
set -euo pipefail
src=${1:?folder with chair-supervisor, chair-io, chair-estimator, chair-controller, chair-logger, chair-viewer}
here=$(cd "$(dirname "$0")/../.." && pwd)
install -d /opt/chair/bin
for b in chair-supervisor chair-io chair-estimator chair-controller chair-logger chair-viewer; do
    install -m 0755 "$src/$b" /opt/chair/bin/
done
"$here/config/deploy/stage-config" /
install -m 0644 "$here/config/deploy/chair.sysusers" /usr/lib/sysusers.d/chair.conf
systemd-sysusers /usr/lib/sysusers.d/chair.conf
install -m 0644 "$here/config/deploy/chair.service" /etc/systemd/system/chair.service
install -m 0644 "$here/config/deploy/80-can0.network" /etc/systemd/network/80-can0.network
systemctl daemon-reload
echo "installed; start with: systemctl enable --now systemd-networkd chair.service"

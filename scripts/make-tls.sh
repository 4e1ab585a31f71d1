#!/usr/bin/env bash
# Make TLS files for a Brooks router: a certificate authority and a router certificate signed
# by it, with the router's host names and IP addresses as subjectAltName (docs/deployment.md).
#
#   bash scripts/make-tls.sh DIR [NAME_OR_IP ...]     (default names: localhost 127.0.0.1)
#
# Writes into DIR (made mode 0700):
#   ca.pem      the CA certificate: give it to every client (transport/link/tls/root_ca_certificate)
#   ca.key      the CA's private key (0600): keep it; a second run reuses the CA
#   router.pem  the router's certificate   (brooks router-config --tls-certificate)
#   router.key  the router's private key, 0600 (brooks router-config --tls-key)
# A client checks that the name or address it connects to (tls/NAME:7447) is one of the names.
# DAYS (default 825) sets how long the router certificate lasts; the CA lasts 10 years.
set -euo pipefail
if [ $# -lt 1 ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
    sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'
    [ $# -ge 1 ] && exit 0
    exit 2
fi
command -v openssl >/dev/null || { echo "make-tls: openssl not found (apt-get install openssl)" >&2; exit 1; }
DIR="$1"
shift
NAMES=("$@")
[ ${#NAMES[@]} -gt 0 ] || NAMES=(localhost 127.0.0.1)
DAYS="${DAYS:-825}"

SAN=""
for n in "${NAMES[@]}"; do
    if [[ "$n" =~ ^[0-9.]+$ || "$n" == *:* ]]; then
        SAN="$SAN,IP:$n"
    else
        SAN="$SAN,DNS:$n"
    fi
done
SAN="${SAN#,}"

umask 077
mkdir -p "$DIR"
chmod 700 "$DIR"
cd "$DIR"

if [ ! -f ca.key ] || [ ! -f ca.pem ]; then
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out ca.key 2>/dev/null
    openssl req -x509 -new -key ca.key -sha256 -days 3650 -subj "/CN=Brooks CA" \
        -addext "basicConstraints=critical,CA:TRUE" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" -out ca.pem
    echo "make-tls: new CA in $PWD/ca.pem" >&2
fi
openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out router.key 2>/dev/null
openssl req -new -key router.key -subj "/CN=${NAMES[0]}" -out router.csr
printf '%s\n' "basicConstraints=critical,CA:FALSE" \
    "keyUsage=critical,digitalSignature,keyEncipherment" \
    "extendedKeyUsage=serverAuth,clientAuth" "subjectAltName=$SAN" >router.ext
openssl x509 -req -in router.csr -CA ca.pem -CAkey ca.key -CAcreateserial -sha256 \
    -days "$DAYS" -extfile router.ext -out router.pem 2>/dev/null
rm -f router.csr router.ext ca.srl
chmod 600 ca.key router.key
chmod 644 ca.pem router.pem
openssl verify -CAfile ca.pem router.pem >/dev/null
echo "make-tls: router certificate for $SAN in $PWD/router.pem (key router.key)" >&2

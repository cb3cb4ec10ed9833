/* Ethernet II / IPv4 / UDP framing. Outgoing: IPv4 without options, DF set, TTL 64,
   identification 0 (an atomic datagram, RFC 6864 4.1), the header checksum of RFC 791, the
   UDP checksum 0 (none, which IPv4 allows: RFC 768). Incoming: a frame is taken only if it
   is IPv4 to the gateway's address, unfragmented, with a correct header checksum (and a
   correct UDP checksum when it has one), UDP to the gateway's port from the peer's; the
   payload length is the UDP header's, never the buffer's (which may hold padding and FCS). */
#include "udp.h"
#include "emac.h"
#include <string.h>

static struct udp_endpoint me, peer;
static uint8_t *pending;

void udp_init(const struct udp_endpoint *self, const struct udp_endpoint *other)
{
    me = *self;
    peer = *other;
}

static uint16_t be16(const uint8_t *p)
{
    return (uint16_t)(p[0] << 8 | p[1]);
}

static void put16(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v >> 8);
    p[1] = (uint8_t)v;
}

/* the one's-complement sum of RFC 1071, folded */
static uint32_t sum16(const uint8_t *p, uint32_t n, uint32_t sum)
{
    for (; n > 1; n -= 2, p += 2)
        sum += be16(p);
    if (n)
        sum += (uint32_t)p[0] << 8;
    while (sum >> 16)
        sum = (sum & 0xFFFFu) + (sum >> 16);
    return sum;
}

uint8_t *udp_payload_buffer(uint32_t *capacity)
{
    pending = emac_tx_buffer();
    *capacity = EMAC_FRAME_MAX - UDP_HEADERS;
    return pending ? pending + UDP_HEADERS : 0;
}

void udp_send(uint32_t size)
{
    uint8_t *f = pending, *ip = f + 14, *udp = f + 34;
    memcpy(f, peer.mac, 6);
    memcpy(f + 6, me.mac, 6);
    put16(f + 12, 0x0800);
    ip[0] = 0x45;                                        /* version 4, 5 words */
    ip[1] = 0;
    put16(ip + 2, 20u + 8u + size);
    put16(ip + 4, 0);
    put16(ip + 6, 0x4000);                               /* DF */
    ip[8] = 64;
    ip[9] = 17;
    put16(ip + 10, 0);
    memcpy(ip + 12, me.ip, 4);
    memcpy(ip + 16, peer.ip, 4);
    put16(ip + 10, ~sum16(ip, 20, 0) & 0xFFFFu);
    put16(udp, me.port);
    put16(udp + 2, peer.port);
    put16(udp + 4, 8u + size);
    put16(udp + 6, 0);
    emac_tx_send(UDP_HEADERS + size);
}

const uint8_t *udp_payload_of(const uint8_t *f, uint32_t size, uint32_t *length)
{
    if (size < UDP_HEADERS || be16(f + 12) != 0x0800)
        return 0;
    const uint8_t *ip = f + 14;
    uint32_t header = (ip[0] & 0xFu) * 4u, total = be16(ip + 2);
    if (ip[0] >> 4 != 4 || header < 20 || total < header + 8u || 14u + total > size)
        return 0;
    if ((be16(ip + 6) & 0x3FFFu) != 0 || ip[9] != 17 || sum16(ip, header, 0) != 0xFFFFu)
        return 0;                                        /* a fragment, not UDP, or a bad checksum */
    if (memcmp(ip + 12, peer.ip, 4) != 0 || memcmp(ip + 16, me.ip, 4) != 0)
        return 0;
    const uint8_t *udp = ip + header;
    uint32_t udp_len = be16(udp + 4);
    if (be16(udp) != peer.port || be16(udp + 2) != me.port || udp_len < 8u || udp_len > total - header)
        return 0;
    if (be16(udp + 6) != 0) {                            /* a checksum over the pseudo-header too */
        uint32_t sum = sum16(ip + 12, 8, 17u + udp_len);
        if (sum16(udp, udp_len, sum) != 0xFFFFu)
            return 0;
    }
    *length = udp_len - 8u;
    return udp + 8;
}

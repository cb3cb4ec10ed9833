/* Link messages as UDP/IPv4 datagrams in Ethernet II frames (RFC 768, RFC 791, IEEE 802.3
   framing), between the gateway and its one link peer. */
#ifndef UDP_H
#define UDP_H
#include <stdint.h>

struct udp_endpoint {
    uint8_t mac[6];
    uint8_t ip[4];
    uint16_t port;
};

#define UDP_HEADERS 42u                   /* Ethernet II 14 + IPv4 20 + UDP 8 */

void udp_init(const struct udp_endpoint *self, const struct udp_endpoint *peer);
/* where the next datagram's payload goes (`capacity` bytes), or 0 when no transmit buffer is free */
uint8_t *udp_payload_buffer(uint32_t *capacity);
/* sends the datagram whose payload udp_payload_buffer gave, `size` bytes of it */
void udp_send(uint32_t size);
/* the payload of a frame that is a datagram from the peer to the gateway's port (its
   length from the UDP header), or 0 */
const uint8_t *udp_payload_of(const uint8_t *frame, uint32_t size, uint32_t *length);

#endif

/* Application image header, at slot start + 0x200 (after the vector table).
 * The boot stub accepts a slot only if the header is intact and the vector
 * table points into the slot and into RAM. */
#ifndef TGT_IMAGE_HEADER_H
#define TGT_IMAGE_HEADER_H

#include <stdint.h>

#define TGT_IMAGE_MAGIC       0x57464453u   /* "SDFW" little-endian */
#define TGT_IMAGE_HDR_OFFSET  0x200u
#define TGT_SLOT_A            0x08020000u
#define TGT_SLOT_B            0x08080000u
#define TGT_SLOT_SIZE         (384u * 1024u)
#define TGT_BCTL_ADDR         0x08010000u   /* boot control sector */
#define TGT_BCTL_PREFER_B     0x42424242u   /* first word: boot slot B first */
#define TGT_RAM_START         0x20000000u
#define TGT_RAM_END           0x20020000u

/* Start of the slot this image is linked for (linker script symbol): the
 * same objects link into slot A or B. */
extern const uint32_t tgt_slot_origin[];
#define TGT_RUN_SLOT ((uint32_t)(uintptr_t)tgt_slot_origin)

typedef struct tgt_image_header {
    uint32_t magic;          /* TGT_IMAGE_MAGIC */
    uint32_t hdr_version;    /* 1 */
    uint32_t slot_origin;    /* address the image is linked for */
    uint32_t image_end;      /* first address after the image */
    char     version[16];    /* firmware version string, NUL-terminated */
} tgt_image_header_t;

#endif
